"""verify says when it is not checking what the user thinks: another model, a changed model, a plan
without its report, a plan that was interrupted or did not converge (real MuJoCo replays of the shared
small Finger Runner plan)."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from gaitforge import cli, exitcodes
from planner.trajectory import Trajectory
from sim_playback.replay import mass_mismatch, model_mismatch
from urdf_io import load_character

pytestmark = pytest.mark.mujoco
pytest.importorskip("mujoco")


def copy_plan(plan_dir: Path, dest: Path) -> Path:
    dest.mkdir()
    for f in plan_dir.iterdir():
        if f.is_file():
            shutil.copy(f, dest / f.name)
    return dest


def edited_character(traj: Trajectory, dest: Path, *, contacts: int | None = None, heavier: bool = False) -> Path:
    """A copy of the plan's character file (and its URDF) with fewer contacts or a heavier base."""
    src = Path(traj.character)
    text = src.read_text()
    urdf = re.search(r'urdf\s*=\s*"([^"]+)"', text).group(1)
    u = (src.parent / urdf).read_text()
    if heavier:
        u = re.sub(r'<mass value="([0-9.e+-]+)"', lambda m: f'<mass value="{2 * float(m.group(1))}"', u, count=1)
    (dest / "model.urdf").write_text(u)
    text = text.replace(f'"{urdf}"', '"model.urdf"')
    if contacts is not None:
        blocks = text.split("[[contacts]]")
        text = blocks[0] + "".join("[[contacts]]" + b for b in blocks[1:1 + contacts])
        tail = blocks[-1].split("\n[", 1)
        if len(blocks) - 1 > contacts and len(tail) == 2:
            text += "\n[" + tail[1]
    out = dest / "edited.toml"
    out.write_text(text)
    return out


def test_another_model_is_one_line_bad_input(plan_dir, tmp_path, capsys):
    traj = Trajectory.load(plan_dir / "trajectory.npz")
    other = edited_character(traj, tmp_path, contacts=1)
    m = load_character(other)
    assert "contacts" in model_mismatch(traj, m) and model_mismatch(traj, load_character(traj.character)) == ""
    assert cli.main(["verify", str(plan_dir), "--character", str(other)]) == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not the model this plan was made for" in err


def test_a_changed_model_fails_its_own_check_without_step_advice(plan_dir, tmp_path, capsys):
    traj = Trajectory.load(plan_dir / "trajectory.npz")
    heavy = edited_character(traj, tmp_path, heavier=True)
    assert "total mass" in mass_mismatch(traj, load_character(heavy))
    out = tmp_path / "v.json"
    assert cli.main(["verify", str(plan_dir), "--character", str(heavy), "--json", str(out)]) == exitcodes.VERIFY_FAILED
    d = json.loads(out.read_text())
    checks = {c["name"]: c for c in d["checks"]}
    assert "model" in d["failed"] and "changed since the plan" in checks["model"]["detail"]
    assert "replan with a finer step" not in checks["steps"]["detail"]
    capsys.readouterr()


def test_without_report_the_transcription_is_found_and_said(plan_dir, tmp_path, capsys):
    bare = copy_plan(plan_dir, tmp_path / "bare")
    (bare / "report.json").unlink()
    out = tmp_path / "v.json"
    cli.main(["verify", str(bare), "--json", str(out)])
    d = json.loads(out.read_text())
    checks = {c["name"]: c for c in d["checks"]}
    assert checks["plan"]["gate"] is False and "no report.json" in checks["plan"]["detail"]
    assert "radau3" in checks["plan"]["detail"]              # the planner's default, found from the arrays
    assert checks["residuals"]["ok"], checks["residuals"]["detail"]
    capsys.readouterr()


@pytest.mark.parametrize("edit, words", [({"interrupted": True, "status": "User_Requested_Stop"}, "interrupted"),
                                         ({"converged": False, "within_tolerance": {"max_complementarity": False}},
                                          "did not converge (residuals over tolerance: max_complementarity")])
def test_an_unfinished_plan_does_not_verify(plan_dir, tmp_path, capsys, edit, words):
    d = copy_plan(plan_dir, tmp_path / "p")
    rep = json.loads((d / "report.json").read_text())
    (d / "report.json").write_text(json.dumps(rep | edit))
    out = tmp_path / "v.json"
    assert cli.main(["verify", str(d), "--json", str(out)]) == exitcodes.VERIFY_FAILED
    v = json.loads(out.read_text())
    assert v["failed"] == ["plan"] and words in {c["name"]: c for c in v["checks"]}["plan"]["detail"]
    capsys.readouterr()


def test_schedule_takes_the_plan_folder_and_verify_json_a_file(plan_dir, tmp_path, capsys):
    assert cli.main(["schedule", str(plan_dir), "--out", str(tmp_path / "s.csv")]) == exitcodes.OK
    assert (tmp_path / "s.csv").read_text().startswith("t,")
    assert cli.main(["verify", str(plan_dir), "--json", str(tmp_path)]) == exitcodes.BAD_INPUT
    assert "is a folder" in capsys.readouterr().err


def test_the_contact_time_constant_said_is_the_one_mujoco_uses():
    """MuJoCo raises a solref time constant below twice its step to that (its safety rule): a ball dropped
    on a plane with 2 or 3 ms at a 2 ms step moves as with 4 ms, not as with 6 ms; verify says 4 ms."""
    import mujoco
    import numpy as np

    from sim_playback.replay import ReplaySettings

    def drop(tc: float) -> np.ndarray:
        xml = (f'<mujoco><option timestep="0.002"/><worldbody><geom type="plane" size="1 1 .1" solref="{tc} 1"/>'
               f'<body pos="0 0 0.05"><freejoint/><geom type="sphere" size="0.02" mass="1" solref="{tc} 1"/>'
               '</body></worldbody></mujoco>')
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        z = []
        for _ in range(200):
            mujoco.mj_step(m, d)
            z.append(d.qpos[2])
        return np.array(z)

    assert np.array_equal(drop(0.002), drop(0.004)) and np.array_equal(drop(0.003), drop(0.004))
    assert not np.array_equal(drop(0.006), drop(0.004))
    assert ReplaySettings(dt=0.002, contact_timeconst=0.002).timeconst_used == 0.004
    assert ReplaySettings().timeconst_used == ReplaySettings().contact_timeconst
