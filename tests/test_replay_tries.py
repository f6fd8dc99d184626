"""Plans checked in MuJoCo before they are kept (gaitforge/replay_tries.py, `gaitforge plan --tries`):
real solves of the Finger Runner's small reach, real replays."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from gaitforge import cli, exitcodes
from gaitforge.replay_tries import SEED_STRIDES, TryOutcome, check_plan, plan_until_it_replays, seed_variants
from planner.dynamics import get_dynamics
from planner.nlp import build_nlp
from planner.guess import gait_guess
from planner.plan import plan
from planner.settings import PlanSettings
from planner.trajectory import Trajectory
from urdf_io import load_character

SMALL = PlanSettings(nodes=40, hm=0.01, distance=0.4)


def test_the_seed_stride_changes_the_gait_seed_and_nothing_else():
    m = load_character("finger_runner")
    dyn = get_dynamics(m, "sagittal")
    a, b, c = (gait_guess(build_nlp(m, dyn, s), m) for s in (SMALL, SMALL.with_(seed_stride=0.22),
                                                               SMALL.with_(seed_amplitude=0.5)))
    assert not np.allclose(a["q"], b["q"]) and not np.allclose(a["q"], c["q"])
    assert np.allclose(a["q"][0], b["q"][0]) and np.allclose(a["h"], b["h"])   # the same start, the same steps
    with pytest.raises(Exception, match="--seed-stride 0.0"):
        SMALL.with_(seed_stride=0.0).validate()


def test_each_try_starts_from_another_seed():
    """A reach varies its stride frequency; a cycle its swing (a mirrored cycle's seed has a whole odd number
    of strides per period, so a nearby frequency would be the same seed); the settings' own seed first."""
    reach = seed_variants(SMALL, 3)
    assert reach[0] == (0.3, 1.0) and len(set(reach)) == 3 and {a for _, a in reach} == {1.0}
    cyc = seed_variants(PlanSettings(task="cycle", seed_amplitude=0.7), 3)
    assert cyc[0] == (0.3, 0.7) and len(set(cyc)) == 3 and {f for f, _ in cyc} == {0.3}
    assert len(seed_variants(SMALL, 99)) == 1 + len(SEED_STRIDES) and seed_variants(SMALL, 1) == [(0.3, 1.0)]


@pytest.mark.mujoco
def test_a_plan_that_verifies_is_kept_after_one_try(tmp_path):
    m = load_character("finger_runner")
    r = plan_until_it_replays(m, SMALL, tmp_path, planner=plan, tries=3, quiet=True, log=lambda _: None)
    rep = json.loads((tmp_path / "report.json").read_text())
    assert r.converged and len(rep["replay_tries"]) == 1 and rep["replay_kept"] == 0
    t = rep["replay_tries"][0]
    assert t["verifies"] is True and t["seed_stride"] == SMALL.seed_stride and 90 <= t["replay_distance_pct"] <= 110
    assert check_plan(tmp_path)["verifies"]          # what verify says of the files


@pytest.mark.mujoco
def test_a_plan_that_fails_its_check_is_planned_again_and_the_best_kept(tmp_path):
    """A check stricter than verify's (the real replay, and the distance within 0.01% of the plan's)
    fails every try: two plans from two seeds, the better by the replay kept, its files in place."""
    m = load_character("finger_runner")

    def strict(d):
        c = check_plan(d)
        return c | {"verifies": c["verifies"] and abs(c["distance_pct"] - 100.0) < 0.01}

    said = []
    r = plan_until_it_replays(m, SMALL, tmp_path, planner=plan, tries=2, check=strict, quiet=True, log=said.append)
    rep = json.loads((tmp_path / "report.json").read_text())
    tries = rep["replay_tries"]
    assert [t["seed_stride"] for t in tries] == [SMALL.seed_stride, SEED_STRIDES[0]]
    assert all(t["converged"] and t["verifies"] is False for t in tries)
    assert len({t["iterations"] for t in tries} | {round(t["replay_distance_pct"], 6) for t in tries}) > 1
    outcomes = [TryOutcome.from_dict(t) for t in tries]
    k = max(range(2), key=lambda i: outcomes[i].rank())
    assert rep["replay_kept"] == k and r.report["replay_kept"] == k
    assert rep["settings"]["seed_stride"] == tries[k]["seed_stride"]      # the kept plan's files, not the first's
    assert rep["iterations"] == tries[k]["iterations"]
    on_disk = Trajectory.load(tmp_path / "trajectory.npz")
    assert np.allclose(on_disk.q, r.trajectory.q)
    assert abs(check_plan(tmp_path)["distance_pct"] - tries[k]["replay_distance_pct"]) < 1e-6
    assert sum("planning again" in s for s in said) == 1 and f"kept try {k + 1} of 2" in said[-1]


@pytest.mark.mujoco
def test_plan_replays_its_plan_by_default_and_says_so(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "gaitforge", "plan", "finger_runner", "--distance", "0.4", "--nodes", "40",
                        "--hm", "0.01", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "replay in MuJoCo under its feedback law (as gaitforge verify): " in r.stdout and "; verifies" in r.stdout
    rep = json.loads((out / "report.json").read_text())
    assert len(rep["replay_tries"]) == 1 and rep["replay_tries"][0]["verifies"] is True


def test_tries_are_refused_where_no_seed_varies(tmp_path, plan_dir, capsys):
    for argv, why in ((["--tries", "2", "--warm-start", str(plan_dir / "trajectory.npz")], "--warm-start"),
                      (["--tries", "2", "--guess", "still"], "--guess still"),
                      (["--tries", "9"], "from 1 to 5")):
        code = cli.main(["plan", "finger_runner", "--distance", "0.4", "--nodes", "40", "--hm", "0.01",
                         "--out", str(tmp_path / "x"), *argv])
        err = capsys.readouterr().err
        assert code == exitcodes.BAD_INPUT and why in err, err
        assert not (tmp_path / "x").exists()


@pytest.mark.mujoco
def test_an_interrupted_later_try_keeps_the_best_plan_so_far(tmp_path):
    """Ctrl-C (the stop event) during the second try: the first plan stays in place, its report says
    the tries were interrupted, and the second try is recorded as interrupted."""
    import threading

    m = load_character("finger_runner")
    stop = threading.Event()

    def check_then_stop(d):
        c = check_plan(d)
        stop.set()                      # as Ctrl-C would, once the first plan is replayed
        return c | {"verifies": False}

    r = plan_until_it_replays(m, SMALL, tmp_path, planner=plan, tries=3, check=check_then_stop, quiet=True,
                              stop=stop, log=lambda _: None)
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["replay_tries_interrupted"] is True and rep["replay_kept"] == 0
    assert [t["interrupted"] for t in rep["replay_tries"]] == [False, True]
    assert rep["settings"]["seed_stride"] == SMALL.seed_stride and r.converged
    assert np.allclose(Trajectory.load(tmp_path / "trajectory.npz").q, r.trajectory.q)
