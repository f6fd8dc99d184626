"""The base height band for a body's size (planner.nlp.nominal_band, planner.plan.body_band): a
character file without ``height_band`` gets half its length scale, at most the method's 0.4 m."""
from __future__ import annotations

import numpy as np
import pytest

from plan_support import hopper, tiny_hopper
from planner.nlp import METHOD_BAND, build_nlp, characteristic_length, initial_pose, nominal_band
from planner.plan import body_band
from urdf_io import load_character, write_character




def test_nominal_band_is_half_the_length_scale_up_to_the_methods():
    assert nominal_band(0.1) == pytest.approx(0.05)
    assert nominal_band(0.6) == pytest.approx(0.3)
    assert nominal_band(0.8) == METHOD_BAND == 0.4
    assert nominal_band(1.92) == 0.4        # the Giraffe's size: the method's band


def test_a_character_without_a_band_gets_one_for_its_size(tmp_path):
    """From the command line and in the NLP's bounds; --height-band and a file's height_band win; the writer
    leaves an unset band out; the bundled characters keep their 0.4 m (servo_quad its 0.08 m)."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from planner.dynamics import get_dynamics

    m = tiny_hopper()
    assert m.planning.height_band is None
    toml = write_character(m, tmp_path / "h", "tiny")
    assert "height_band" not in toml.read_text()
    m = load_character(toml)
    assert m.planning.height_band is None
    dyn = get_dynamics(m, "sagittal")
    L = characteristic_length(m, dyn, initial_pose(m, dyn))
    assert L < 0.15 and body_band(m) == pytest.approx(0.5 * L)
    ap = build_parser()
    s = settings_from_args(m, ap.parse_args(["plan", str(toml), "--nodes", "10", "--distance", "0.1"]))
    assert s.height_band == pytest.approx(0.5 * L)
    nlp = build_nlp(m, dyn, s)
    iz = dyn.layout.q_names.index("base_z")
    lb, ub = nlp.vars.view(nlp.lbw, "q")[1:, iz], nlp.vars.view(nlp.ubw, "q")[1:, iz]     # node 0 is the start
    z0 = nlp.q_init[iz]
    assert np.allclose(lb, z0 - 0.5 * L) and np.allclose(ub, z0 + 0.5 * L)   # the body stays clear of the ground
    assert settings_from_args(m, ap.parse_args(["plan", str(toml), "--height-band", "0.3"])).height_band == 0.3
    toml.write_text(toml.read_text().replace("[planning]", "[planning]\nheight_band = 0.02", 1))
    m2 = load_character(toml)
    assert m2.planning.height_band == 0.02 and settings_from_args(m2, ap.parse_args(["plan", str(toml)])).height_band == 0.02
    assert body_band(hopper()) == pytest.approx(0.5 * characteristic_length(hopper(), get_dynamics(hopper(), "sagittal"),
                                                                            initial_pose(hopper(), get_dynamics(hopper(), "sagittal"))))
    for name, band in (("finger_runner", 0.4), ("canine", 0.4), ("humanoid", 0.4), ("giraffe", 0.4), ("servo_quad", 0.08)):
        assert load_character(name).planning.height_band == band


def test_gaitforge_plan_says_when_the_band_is_the_bodys(tmp_path, capsys, monkeypatch):
    """The note on stderr, only when the band was not given; the plan itself is not needed to check it."""
    import gaitforge.cmd_plan as cmd_plan
    from gaitforge.cli import main

    toml = write_character(tiny_hopper(), tmp_path / "h", "tiny")

    class Stop(Exception):
        pass

    def stop(*a, **k):
        raise Stop

    monkeypatch.setattr(cmd_plan, "plan_to_step_target", stop)
    monkeypatch.setattr(cmd_plan, "plan", stop)
    for extra, shown in (([], True), (["--height-band", "0.04"], False)):
        with pytest.raises(Stop):
            main(["plan", str(toml), "--nodes", "10", "--distance", "0.1", "--out", str(tmp_path / "p")] + extra)
        err = capsys.readouterr().err
        assert ("base height within +-" in err and "for a body this size" in err) == shown


def test_a_design_sweep_takes_the_base_characters_band(tmp_path):
    """gaitforge sweep on a character file without height_band: every design gets the base's band for its size."""
    from gaitforge.sweep.design import base_settings
    from gaitforge.sweep.spec import load_spec

    toml = write_character(tiny_hopper(), tmp_path / "h", "tiny")
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'character = "{toml}"\n[plan]\ndistance = 0.1\nnodes = 10\n'
                    '[[vary]]\nname = "legs"\nkind = "scale_length"\nlinks = ["thigh", "shin"]\nvalues = [0.9, 1.1]\n')
    m = load_character(toml)
    assert base_settings(load_spec(spec), m).height_band == pytest.approx(body_band(m))
    assert base_settings(load_spec(spec), load_character("finger_runner")).height_band == 0.4
