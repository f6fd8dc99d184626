"""Where the energy stage is asked for (planner.plan; PlanSettings.energy_stage): ``--energy`` /
``--no-energy`` on the command line, else the character file's ``[planning] energy``, else on (random
creatures replay far more often with it, bench/NOTES.md, nineteenth session). The bundled Finger
Runner, Humanoid, Giraffe and servo_quad files turn it off (their plans were measured better without
it); the Canine's keeps it (its 8 m reach passes every perturbation only with it)."""
from __future__ import annotations

import pytest

from gaitforge.cli import build_parser
from gaitforge.cmd_plan import settings_from_args
from urdf_io import characters_dir, load_character, write_character
from urdf_io.errors import CharacterFileError
from urdf_io.writer import character_toml


def _energy(m, *argv) -> bool:
    return settings_from_args(m, build_parser().parse_args(["plan", m.name, *argv])).energy_stage


@pytest.mark.parametrize("name, default", [("canine", True), ("finger_runner", False), ("humanoid", False),
                                           ("giraffe", False), ("servo_quad", False)])
def test_the_command_line_wins_over_the_character_files_energy(name, default):
    m = load_character(name)
    assert m.planning.energy is default
    assert _energy(m) is default
    assert _energy(m, "--energy") is True
    assert _energy(m, "--no-energy") is False


def test_energy_in_a_character_file_is_read_checked_and_written(tmp_path):
    src = characters_dir() / "finger_runner" / "finger_runner.toml"
    text = src.read_text().replace('urdf = "', f'urdf = "{src.parent}/', 1)
    assert "energy = false" in text
    toml = tmp_path / "fr.toml"
    toml.write_text(text.replace("energy = false", ""))           # a file that does not say: on
    m = load_character(toml)
    assert m.planning.energy is True and _energy(m) is True
    assert "energy" not in character_toml(m, "fr.urdf")
    runner = load_character("finger_runner")
    assert "energy = false" in character_toml(runner, "fr.urdf")
    assert load_character(write_character(runner, tmp_path / "copy", "fr2")).planning.energy is False
    toml.write_text(text.replace("energy = false", 'energy = "yes"'))
    with pytest.raises(CharacterFileError, match="planning.energy.*not true or false"):
        load_character(toml)


def test_a_design_sweep_takes_the_base_characters_energy_and_its_plan_table_wins(tmp_path):
    from gaitforge.sweep.design import base_settings
    from gaitforge.sweep.errors import SweepSpecError
    from gaitforge.sweep.spec import load_spec

    spec = tmp_path / "sweep.toml"
    spec.write_text('character = "canine"\n[plan]\ndistance = 0.5\nnodes = 10\n'
                    '[[vary]]\nname = "legs"\nkind = "scale_length"\nlinks = ["front_left_upper"]\nvalues = [0.9, 1.1]\n')
    assert base_settings(load_spec(spec), load_character("canine")).energy_stage is True
    spec.write_text(spec.read_text().replace("nodes = 10", "nodes = 10\nenergy = false"))
    assert base_settings(load_spec(spec), load_character("canine")).energy_stage is False
    spec.write_text(spec.read_text().replace("energy = false", "energy_stage = false"))
    assert base_settings(load_spec(spec), load_character("canine")).energy_stage is False
    spec.write_text(spec.read_text().replace("energy_stage = false", "energy = 1"))
    with pytest.raises(SweepSpecError, match="plan.energy.*not true or false"):
        load_spec(spec)


def test_the_energy_stage_stops_at_its_budget_and_the_plan_keeps_its_stage1_result(tmp_path, monkeypatch):
    """The stage has ENERGY_MAX_ITER iterations (the Finger Runner's 8 m ran 772 to a failed
    restoration); an iterate it stops at is not yet a plan, so the stage-1 result stays, and says so."""
    import planner.plan as P
    from planner.settings import PlanSettings

    monkeypatch.setattr(P, "ENERGY_MAX_ITER", 10)
    r = P.plan(load_character("finger_runner"), PlanSettings(nodes=20, distance=0.4, energy_stage=True), tmp_path,
               quiet=True)
    st = r.report["stages"][-1]
    assert st["stage"] == "energy" and st["iterations"] == 10 and st["status"] == "Maximum_Iterations_Exceeded"
    assert r.converged and "energy stage: Maximum_Iterations_Exceeded; stage-1 result kept" in r.status
    assert r.report["effort_energy"] == pytest.approx(st["stage1_energy"], rel=1e-9)

