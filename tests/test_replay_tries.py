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


def test_a_replay_that_could_not_run_ranks_below_one_that_fell():
    seed = dict(seed_stride=0.3, seed_amplitude=1.0, status="x", iterations=1, wall_s=1.0, interrupted=False)
    broken = TryOutcome(**seed, converged=True, verifies=False, error="ReplayModelError: no")
    fell = TryOutcome(**seed, converged=True, verifies=False, failed=("fall",), distance_pct=99.0, fell_at_s=1.0)
    short = TryOutcome(**seed, converged=True, verifies=False, failed=("distance",), distance_pct=80.0)
    stalled = TryOutcome(**seed, converged=False)
    ok = TryOutcome(**seed, converged=True, verifies=True, distance_pct=97.0)
    assert ok.rank() > short.rank() > fell.rank() > broken.rank() > stalled.rank()
    assert TryOutcome.from_dict(fell.to_dict()) == fell and "fell at 1.00 s" in fell.replay_text()


def test_a_design_sweeps_keys_stay_as_they_were_with_the_seed_at_its_defaults():
    """The seed settings are newer than the sweeps' keys: at their defaults they are not hashed, so a design
    sweep resumed after the upgrade finds its designs; another seed is another design."""
    import hashlib

    from gaitforge.sweep.design import design_key
    from urdf_io import variants

    m, s = load_character("finger_runner"), PlanSettings()
    old = {k: v for k, v in s.to_dict().items() if k not in ("seed_stride", "seed_amplitude")}
    text = json.dumps({"morphology": variants.content_key(m), "settings": old, "verify": True}, sort_keys=True,
                      default=repr)
    assert design_key(m, s, True) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert design_key(m, s.with_(seed_stride=0.22), True) != design_key(m, s, True)


@pytest.mark.mujoco
def test_a_later_try_that_verifies_replaces_the_first_plan_in_its_folder(tmp_path):
    """The first plan's check is made to fail (its replay runs for real); the second try's real check
    decides: it verifies, so its files (plan, law, report) replace the first's in the folder."""
    m = load_character("finger_runner")
    calls = []

    def first_fails(d):
        c = check_plan(d)
        calls.append(c)
        return c | {"verifies": False} if len(calls) == 1 else c

    r = plan_until_it_replays(m, SMALL, tmp_path, planner=plan, tries=3, check=first_fails, quiet=True,
                              log=lambda _: None)
    rep = json.loads((tmp_path / "report.json").read_text())
    assert len(rep["replay_tries"]) == 2 and rep["replay_kept"] == 1 and rep["replay_tries"][1]["verifies"]
    assert rep["settings"]["seed_stride"] == SEED_STRIDES[0] and r.out_dir == tmp_path
    assert np.allclose(Trajectory.load(tmp_path / "trajectory.npz").q, r.trajectory.q)
    from planner.gains import Gains

    assert np.allclose(Gains.load(tmp_path / "gains.npz").K, r.gains.K)
    assert cli.main(["verify", str(tmp_path)]) == exitcodes.OK


@pytest.mark.mujoco
def test_a_plan_that_verifies_is_kept_after_one_try(tmp_path):
    m = load_character("finger_runner")
    r = plan_until_it_replays(m, SMALL, tmp_path, planner=plan, tries=3, quiet=True, log=lambda _: None)
    rep = json.loads((tmp_path / "report.json").read_text())
    assert r.converged and len(rep["replay_tries"]) == 1 and rep["replay_kept"] == 0
    t = rep["replay_tries"][0]
    assert t["verifies"] is True and t["seed_stride"] == SMALL.seed_stride and 90 <= t["replay_distance_pct"] <= 110
    assert cli.main(["verify", str(tmp_path)]) == exitcodes.OK          # what verify says of the files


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
    assert len({(t["iterations"], round(t["replay_distance_pct"], 6)) for t in tries}) == 2   # two other plans
    k = max(range(2), key=lambda i: (tries[i]["fell_at_s"] is None, -abs(100.0 - tries[i]["replay_distance_pct"])))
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
    """Ctrl-C (the stop event) while the second try plans: the first plan stays in place, its report
    says the tries were interrupted and records the second as interrupted. Ctrl-C during the first
    plan's replay: no second try."""
    import threading

    m = load_character("finger_runner")
    for when in ("second plan", "first replay"):
        stop, calls, out = threading.Event(), [], tmp_path / when.replace(" ", "_")

        def planner(m, s, where, **kw):
            calls.append(s.seed_stride)
            if len(calls) == 2 and when == "second plan":
                stop.set()                  # as Ctrl-C would, as the second plan starts
            return plan(m, s, where, **kw)

        def check(d):
            c = check_plan(d)
            if when == "first replay":
                stop.set()
            return c | {"verifies": False}

        r = plan_until_it_replays(m, SMALL, out, planner=planner, tries=3, check=check, quiet=True, stop=stop,
                                  log=lambda _: None)
        rep = json.loads((out / "report.json").read_text())
        assert rep["replay_tries_interrupted"] is True and rep["replay_kept"] == 0, when
        assert [t["interrupted"] for t in rep["replay_tries"]] == ([False, True] if when == "second plan" else [False])
        assert len(calls) == (2 if when == "second plan" else 1)
        assert rep["settings"]["seed_stride"] == SMALL.seed_stride and r.converged
        assert np.allclose(Trajectory.load(out / "trajectory.npz").q, r.trajectory.q)
