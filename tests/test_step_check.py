"""sim_playback.step_check: the per-step test in MuJoCo agrees with planner.step_accuracy."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from plan_support import hopper, integrated_plan, make_traj
from planner.dynamics import get_dynamics
from planner.step_accuracy import step_errors
from urdf_io import load_character

pytest.importorskip("mujoco")
from sim_playback.step_check import step_check  # noqa: E402

pytestmark = pytest.mark.mujoco
DATA = Path(__file__).parent / "data"


def _agree(a, b, tol=1e-6):
    for f in ("joint_error", "joint_rate_error", "base_pos_error", "base_angle_error"):
        x, y = getattr(a, f), getattr(b, f)
        assert np.abs(x - y).max() <= tol * max(1.0, np.abs(x).max()), f


def test_an_exact_plan_has_no_error_in_mujoco_and_a_wrong_one_the_same_error():
    m = hopper()
    lay = get_dynamics(m, "sagittal").layout
    rng = np.random.default_rng(0)
    n = 5
    F = np.zeros((n, 1, 3))
    F[:, 0] = [2.0, 0.0, 12.0]
    traj = integrated_plan(m, "sagittal", [0.0, 0.5, 0.1, 0.3, 0.6], [1.0, 0.5, -1.0, 2.0, -3.0],
                           rng.uniform(0.01, 0.03, n), rng.uniform(-2, 2, (n, lay.nj)), F)
    ok = step_check(traj, m)
    assert ok.worst < 1e-7 and ok.base_pos_error.max() < 1e-8 and ok.base_angle_error.max() < 1e-8
    bad = replace(traj, tau=1.5 * traj.tau, contact_force=0.5 * traj.contact_force)
    a, b = step_errors(bad, get_dynamics(m, "sagittal")), step_check(bad, m)
    assert b.worst > 1e-3
    _agree(a, b)


@pytest.mark.parametrize("mode", ["3d", "sagittal"])
def test_quad3d_agrees_with_casadi_in_3d_and_with_held_joints(mode):
    """Random states, torques and forces on every foot; sagittal mode welds the hip roll joints
    (held at a non-zero value here), 3d rotates the base about all three axes."""
    m = load_character(DATA / "quad3d.toml")
    if mode == "sagittal":
        m = replace(m, initial_joints=tuple((dict(m.initial_joints) | {"LF_hip_roll": 0.2}).items()))
    dyn = get_dynamics(m, mode)
    lay = dyn.layout
    rng = np.random.default_rng(4)
    N = 6
    q = rng.uniform(-0.3, 0.3, (N + 1, lay.nq))
    q[:, lay.q_names.index("base_z")] = 0.6
    traj = make_traj(m, mode, np.linspace(0, 0.12, N + 1), q, rng.uniform(-1, 1, (N + 1, lay.nq)),
                     rng.uniform(-3, 3, (N, lay.nj)), rng.uniform(-10, 30, (N, 4, 3)))
    a, b = step_errors(traj, dyn), step_check(traj, m)
    assert a.worst > 1e-2
    _agree(a, b)
    assert a.worst_joint == b.worst_joint


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory):
    from planner.plan import plan
    from planner.settings import PlanSettings

    out = tmp_path_factory.mktemp("fr_step")
    # backward Euler: its steps are off continuous time by 1e-3-1e-1 rad, far above the two engines'
    # round-off, so the comparison means something (the default radau3's are ~1e-7)
    res = plan(load_character("finger_runner"), PlanSettings(nodes=30, distance=0.5, integrator="backward"), out,
               quiet=True)
    assert res.converged
    return out


def test_a_real_plan_same_summary_in_both_engines(small_plan):
    from planner.trajectory import Trajectory

    traj = Trajectory.load(small_plan / "trajectory.npz")
    m = load_character("finger_runner")
    a, b = step_errors(traj, get_dynamics(m, "sagittal")), step_check(traj, m)
    sa, sb = a.summary(), b.summary()
    for key in ("median", "p90", "max"):
        x, y = sa["joint_error_rad"][key], sb["joint_error_rad"][key]
        assert x > 1e-6 and abs(x - y) <= 0.02 * x, key          # "a few percent": in fact ~1e-12
    assert sa["joint_error_rad"]["worst_step"] == sb["joint_error_rad"]["worst_step"]
    json.dumps(b.to_dict(), allow_nan=False)


def test_verify_names_a_finer_step_only_when_the_steps_miss_and_the_plan_step_is_known():
    from types import SimpleNamespace

    from sim_playback.replay import _finer_step_hint

    coarse = SimpleNamespace(median=1.3e-3, p90=3.0e-2)
    report = {"settings": {"hm": 0.02, "nodes": 60}}
    assert "--hm 0.0135 --nodes 89" in _finer_step_hint(coarse, report)
    assert _finer_step_hint(SimpleNamespace(median=1e-5, p90=1e-4), report) == ""
    assert _finer_step_hint(coarse, None) == "" and _finer_step_hint(coarse, {"settings": {}}) == ""
