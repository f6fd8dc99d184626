"""The random-creature sweep (bench/sweep.py) resumes: creatures already in its results are kept, not re-planned."""
from __future__ import annotations

import json

import bench.common
import bench.sweep as sweep


def _row(name, converged=True, verified=False):
    row = {"creature": name, "legs": 2, "segments": 2, "mass_kg": 1.0, "leg_m": 0.3, "distance_m": 1.0,
           "converged": converged, "iterations": 10, "solve_s": 1.0}
    row.update({"verified": verified, "verify_cause": "" if verified else "distance"} if converged
               else {"cause": "residual: max_stick_slip"})
    return row


def test_sweep_resume_keeps_done_creatures_in_the_random_stream_order(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep, "RESULTS", tmp_path)
    monkeypatch.setattr(bench.common, "RESULTS", tmp_path)
    done = [_row("creature01", verified=True), _row("creature00", converged=False)]
    (tmp_path / "resumed.json").write_text(json.dumps(done))
    rows = sweep.main(["--count", "2", "--resume", "--name", "resumed"])
    # creature00 and 01 are drawn in order and both kept: nothing is planned again
    assert [r["creature"] for r in rows] == ["creature00", "creature01"]
    assert rows[0]["converged"] is False and rows[1]["verified"] is True
    md = (tmp_path / "resumed.md").read_text()
    assert "Converged: 1/2" in md and "Verified in MuJoCo under each plan's feedback law (of the converged): 1/1" in md
    assert "partial" not in md
    assert json.loads((tmp_path / "resumed.json").read_text()) == rows


def test_sweep_run_calls_back_only_for_new_rows():
    calls = []
    rows = sweep.run(count=1, verify=False, done={"creature00": _row("creature00")}, on_row=calls.append)
    assert rows == [_row("creature00")] and calls == []


def test_sweep_plans_only_the_chosen_creatures_and_parses_its_levers():
    """--only picks creatures of the stream by index (the others are drawn, not planned); --set takes
    PlanSettings fields as Python literals and refuses a field that is not one."""
    import pytest

    assert sweep._indices("0,3-5,9") == {0, 3, 4, 5, 9} and sweep._indices(None) is None
    assert sweep._overrides(["landed_end=True", "integrator=backward", "mu=1"]) == {
        "landed_end": True, "integrator": "backward", "mu": 1}
    with pytest.raises(SystemExit, match="no_such_field"):
        sweep._overrides(["no_such_field=1"])
    calls = []
    rows = sweep.run(count=3, verify=False, only={1}, done={"creature01": _row("creature01")}, on_row=calls.append)
    assert rows == [_row("creature01")] and calls == []


def test_reverify_replays_kept_plans_under_each_control(plan_dir, tmp_path, monkeypatch):
    """bench.reverify: a folder as bench.sweep --keep writes it (NAME/NAME.toml, NAME/plan/) replayed
    under two controls, one row each, the table written; a folder without plans is refused by name."""
    import shutil

    import pytest

    pytest.importorskip("mujoco")
    import bench.reverify as reverify
    from planner.trajectory import Trajectory
    from urdf_io import load_character, write_character

    monkeypatch.setattr(bench.common, "RESULTS", tmp_path / "results")
    keep = tmp_path / "keep"
    m = load_character(Trajectory.load(plan_dir / "trajectory.npz").character)
    write_character(m, keep / "runner", "runner")
    shutil.copytree(plan_dir, keep / "runner" / "plan")
    rows = reverify.main([str(keep), "--control", "feedback", "--control", "open-loop", "--name", "kept"])
    assert [(r["plan"], r["control"]) for r in rows] == [("runner", "feedback"), ("runner", "open-loop")]
    assert rows[0]["verified"] is True and 90 <= rows[0]["replay_pct"] <= 110
    assert "perturbed" not in rows[0]
    md = (tmp_path / "results" / "kept.md").read_text()
    assert "feedback: 1/1 verify" in md and "| runner | open-loop |" in md
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match="no NAME/NAME.toml"):
        reverify.main([str(tmp_path / "empty")])
