"""planner.step_accuracy: continuous-time error of each step of a plan."""
from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from plan_support import hopper, integrated_plan, make_traj, tiny_hopper
from planner.dynamics import GRAVITY, get_dynamics
from planner.step_accuracy import StepAccuracy, step_errors
from urdf_io import load_character

DATA = Path(__file__).parent / "data"


def _exact_hopper(n=8, seed=0):
    """A hopper plan in flight, every node the fine integration of the one before, with random torques
    and contact forces (so that J^T F matters) and variable steps."""
    m = hopper()
    lay = get_dynamics(m, "sagittal").layout
    rng = np.random.default_rng(seed)
    h = rng.uniform(0.01, 0.03, n)
    tau = rng.uniform(-2, 2, (n, lay.nj))
    F = np.zeros((n, 1, 3))
    F[:, 0, 0], F[:, 0, 2] = rng.uniform(-5, 5, n), rng.uniform(0, 20, n)
    q0 = np.array([0.0, 0.5, 0.1, 0.3, 0.6])
    qd0 = np.array([1.0, 0.5, -1.0, 2.0, -3.0])
    return m, integrated_plan(m, "sagittal", q0, qd0, h, tau, F)


def test_a_plan_that_is_the_integration_of_its_dynamics_has_no_step_error():
    m, traj = _exact_hopper()
    acc = step_errors(traj, get_dynamics(m, "sagittal"))
    assert isinstance(acc, StepAccuracy) and len(acc.joint_error) == traj.n_intervals
    assert np.abs(traj.q[1:, 3:] - traj.q[:-1, 3:]).max() > 0.02        # the joints do move
    assert acc.worst < 1e-7 and acc.base_pos_error.max() < 1e-8 and acc.base_angle_error.max() < 1e-8   # RK4: ~h^4
    assert acc.joint_rate_error.max() < 1e-6
    assert acc.substep <= 5e-4 and acc.meets_target


def test_the_contact_forces_and_torques_are_applied():
    """The same plan with the forces or the torques dropped no longer matches its own integration."""
    m, traj = _exact_hopper()
    dyn = get_dynamics(m, "sagittal")
    no_f = step_errors(replace(traj, contact_force=np.zeros_like(traj.contact_force)), dyn)
    no_tau = step_errors(replace(traj, tau=np.zeros_like(traj.tau)), dyn)
    assert no_f.base_pos_error.max() > 1e-4 and no_f.worst > 1e-3
    assert no_tau.worst > 1e-3


def test_backward_euler_free_fall_is_off_by_g_h2_over_2_per_step():
    """A body falling freely (no torque, no force, no rotation) planned by backward Euler:
    q[k+1] = q[k] + h qd[k+1], qd[k+1] = qd[k] - g h. Exact integration drops it g h^2 / 2 less."""
    m = hopper()
    lay = get_dynamics(m, "sagittal").layout
    h = np.array([0.005, 0.01, 0.02, 0.03, 0.02])
    N = len(h)
    q, qd = np.zeros((N + 1, lay.nq)), np.zeros((N + 1, lay.nq))
    q[0] = [0.0, 1.0, 0.1, 0.3, 0.6]
    qd[0] = [0.5, 2.0, 0.0, 0.0, 0.0]
    for k in range(N):
        qd[k + 1] = qd[k] + h[k] * np.array([0.0, -GRAVITY, 0.0, 0.0, 0.0])
        q[k + 1] = q[k] + h[k] * qd[k + 1]
    traj = make_traj(m, "sagittal", np.concatenate([[0], np.cumsum(h)]), q, qd, np.zeros((N, lay.nj)),
                     np.zeros((N, 1, 3)))
    acc = step_errors(traj, get_dynamics(m, "sagittal"))
    assert np.allclose(acc.base_pos_error, GRAVITY * h**2 / 2, rtol=1e-7, atol=1e-12)
    assert acc.worst < 1e-10 and acc.base_angle_error.max() < 1e-10 and acc.joint_rate_error.max() < 1e-9
    # the test's own integration is converged: a four times finer substep gives the same errors
    fine = step_errors(traj, get_dynamics(m, "sagittal"), substep=1.25e-4)
    assert fine.n_substeps > acc.n_substeps and np.allclose(fine.base_pos_error, acc.base_pos_error, rtol=1e-9)


def test_substep_convergence_on_a_moving_plan():
    """Errors of a (deliberately wrong) moving plan change by less than 1e-7 rad between 1 ms and 0.25 ms."""
    m, traj = _exact_hopper(seed=2)
    bad = replace(traj, tau=traj.tau * 1.5)
    dyn = get_dynamics(m, "sagittal")
    a, b = step_errors(bad, dyn, substep=1e-3), step_errors(bad, dyn, substep=2.5e-4)
    assert a.worst > 1e-3
    assert np.abs(a.joint_error - b.joint_error).max() < 1e-7


def test_a_corrupted_node_is_flagged_at_its_step():
    m, traj = _exact_hopper()
    q = traj.q.copy()
    q[6, traj.q_names.index("knee")] += 0.05
    acc = step_errors(replace(traj, q=q), get_dynamics(m, "sagittal"))
    s = acc.summary()["joint_error_rad"]
    assert s["worst_step"] == 5 and s["worst_joint"] == "knee"
    assert abs(acc.joint_error[5] - 0.05) < 1e-6
    others = np.delete(acc.joint_error, [5, 6])            # step 6 starts from the corrupted node
    assert others.max() < 1e-7 and acc.median < 1e-8 and not acc.meets_target   # p90 catches it


def test_3d_exact_plan_and_a_rotated_node():
    m = load_character(DATA / "quad3d.toml")
    lay = get_dynamics(m, "3d").layout
    rng = np.random.default_rng(1)
    n = 4
    q0 = np.zeros(lay.nq)
    q0[2], q0[3:6] = 0.6, [0.1, -0.2, 0.3]
    qd0 = rng.uniform(-1, 1, lay.nq)
    F = np.zeros((n, len(m.contacts), 3))
    F[:, 0] = [3.0, -2.0, 15.0]
    traj = integrated_plan(m, "3d", q0, qd0, np.full(n, 0.02), rng.uniform(-1, 1, (n, lay.nj)), F, n_ref=60)
    dyn = get_dynamics(m, "3d")
    acc = step_errors(traj, dyn)
    assert acc.worst < 1e-8 and acc.base_angle_error.max() < 1e-8 and acc.base_pos_error.max() < 1e-8
    q = traj.q.copy()
    q[2, traj.q_names.index("base_roll")] += 0.01
    bad = step_errors(replace(traj, q=q), dyn)
    assert abs(bad.base_angle_error[1] - 0.01) < 1e-6 and bad.base_pos_error[1] < 1e-8


def test_to_dict_is_strict_json_and_the_mode_must_match():
    m, traj = _exact_hopper(n=3)
    d = step_errors(traj, get_dynamics(m, "sagittal")).to_dict()
    back = json.loads(json.dumps(d, allow_nan=False))
    assert len(back["per_step"]["joint_error_rad"]) == 3 and back["joint_error_rad"]["max"] < 1e-8
    assert set(back["joint_error_rad"]) >= {"median", "p90", "max", "worst_step"}
    with pytest.raises(ValueError, match="mode"):
        step_errors(traj, get_dynamics(m, "3d"))
    with pytest.raises(ValueError, match="contacts"):
        step_errors(replace(traj, contact_names=("toe",)), get_dynamics(m, "sagittal"))


def test_a_150_step_plan_takes_well_under_a_second_or_two():
    m = load_character("canine")
    dyn = get_dynamics(m, "sagittal")
    lay = dyn.layout
    rng = np.random.default_rng(0)
    N = 150
    q = np.zeros((N + 1, lay.nq)) + rng.uniform(-0.2, 0.2, (N + 1, lay.nq))
    q[:, 1] = 0.6
    traj = make_traj(m, "sagittal", np.linspace(0, 3.0, N + 1), q, rng.uniform(-1, 1, (N + 1, lay.nq)),
                     rng.uniform(-5, 5, (N, lay.nj)), rng.uniform(0, 30, (N, len(m.contacts), 3)))
    t0 = time.perf_counter()
    acc = step_errors(traj, dyn)
    assert time.perf_counter() - t0 < 3.0          # ~0.25 s alone on one core; margin for a shared machine
    assert acc.n_substeps == 40 and np.all(np.isfinite(acc.joint_error))


def test_finer_step_keeps_the_horizon_and_shrinks_with_the_error():
    from planner.step_accuracy import TARGET_P90, finer_step

    assert finer_step(1e-4, 5e-3, 0.02, 60) is None                  # within the target: nothing to suggest
    h, n = finer_step(1.3e-3, 3.0e-2, 0.02, 60)                      # the 0.09 kg sweep creature's figures
    assert h < 0.02 and abs(h / 5e-4 - round(h / 5e-4)) < 1e-9      # whole half-milliseconds
    assert n * h >= 60 * 0.02 - 1e-12 and (n - 1) * h < 60 * 0.02    # the horizon kept, no node more than needed
    # under the h^4 model the suggested step brings the worse of the two ratios under 1 (with margin)
    assert 3.0e-2 * (h / 0.02) ** 4 <= 0.9 * TARGET_P90
    h2, _ = finer_step(1.3e-3, 3.0e-1, 0.02, 60)
    assert h2 < h                                                    # a larger error asks for a finer step
    assert finer_step(1.0, 10.0, 0.001, 10)[0] == 5e-4               # never below half a millisecond


def test_nominal_step_is_the_methods_for_big_bodies_and_shrinks_as_the_root_of_size():
    from planner.step_accuracy import METHOD_STEP, nominal_step

    assert nominal_step(0.4) == nominal_step(1.9) == METHOD_STEP == 0.02
    assert nominal_step(0.1) == pytest.approx(0.01)            # 0.02 sqrt(1/4)
    assert nominal_step(0.09) == pytest.approx(0.009)          # 0.0095, rounded down to 0.5 ms
    assert nominal_step(0.025) == pytest.approx(0.005)
    assert nominal_step(1e-9) == 5e-4                            # never below 0.5 ms
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="length scale"):
            nominal_step(bad)


def test_a_character_without_a_step_gets_one_for_its_size(tmp_path):
    """A hopper a quarter the test hopper's size plans at ~10 ms from the command line (the test hopper
    at the method's 20 ms); a step in its file, or --hm, wins; the writer leaves an unset step out."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from planner.plan import body_step
    from urdf_io import load_character, write_character

    assert body_step(hopper()) == 0.02
    m = tiny_hopper()
    assert m.planning.hm is None
    toml = write_character(m, tmp_path / "h", "tiny")
    assert "hm =" not in toml.read_text()
    m = load_character(toml)
    assert m.planning.hm is None
    h = body_step(m)
    assert 0.005 < h < 0.02            # its base stands less than 0.4 m above its foot
    ap = build_parser()
    assert settings_from_args(m, ap.parse_args(["plan", str(toml)])).hm == h
    assert settings_from_args(m, ap.parse_args(["plan", str(toml), "--hm", "0.02"])).hm == 0.02
    toml.write_text(toml.read_text().replace("[planning]", "[planning]\nhm = 0.015", 1))
    m2 = load_character(toml)
    assert m2.planning.hm == 0.015 and settings_from_args(m2, ap.parse_args(["plan", str(toml)])).hm == 0.015
    assert load_character("finger_runner").planning.hm == 0.02        # the bundled files keep the method's step


def test_a_plan_whose_steps_miss_the_target_is_planned_again_at_a_finer_step(tmp_path):
    """A real solve: the tiny hopper at 30 ms misses the 1e-2 rad target (p90 ~3e-2); the second plan,
    over the same horizon at the step finer_step gives and warm-started from the first, meets it, and
    its files replace the first's."""
    from planner.plan import plan_to_step_target
    from planner.settings import PlanSettings
    from planner.step_accuracy import TARGET_P90
    from planner.trajectory import Trajectory

    r = plan_to_step_target(tiny_hopper(), PlanSettings(nodes=24, hm=0.03, distance=0.2), tmp_path, quiet=True)
    first = r.report.get("step_refined_from")
    assert first is not None, "the 30 ms plan met the step target: nothing to refine (the test needs a coarser step)"
    assert (first["hm"], first["nodes"]) == (0.03, 24) and first["joint_error_rad"]["p90"] > TARGET_P90
    assert r.converged and r.report["step_accuracy"]["meets_target"]
    hm, n = r.report["settings"]["hm"], r.report["settings"]["requested_nodes"]
    assert hm < 0.03 and n > 24 and n * hm == pytest.approx(24 * 0.03, rel=0.05)     # the same horizon
    saved = json.loads((tmp_path / "report.json").read_text())
    assert saved["step_refined_from"]["nodes"] == 24 and saved["settings"]["hm"] == hm
    assert len(Trajectory.load(tmp_path / "trajectory.npz").t) == n + 1 and (tmp_path / "gains.npz").exists()
    assert not list(tmp_path.glob("*.part"))


def test_gaitforge_plan_says_when_it_planned_again_at_a_finer_step(tmp_path, monkeypatch, capsys):
    """The command line's path: a body whose own step (patched to 30 ms here) is too coarse is planned
    again, and the summary names the first plan's step and error; with --hm the user's step is kept."""
    import gaitforge.cmd_plan as cmd_plan
    from gaitforge.cli import main
    from urdf_io import write_character

    toml = write_character(tiny_hopper(), tmp_path / "c", "tiny")
    monkeypatch.setattr(cmd_plan, "body_step", lambda *a, **k: 0.03)
    rc = main(["plan", str(toml), "--nodes", "24", "--distance", "0.2", "--tries", "1", "--quiet",
               "--out", str(tmp_path / "p")])
    out = capsys.readouterr().out
    assert rc == 0 and "planned again at a finer step: the first plan, 24 nodes of 30 ms" in out
    assert "within the 1e-3 / 1e-2 rad target" in out and "replan with --hm" not in out
    assert json.loads((tmp_path / "p" / "report.json").read_text())["step_refined_from"]["hm"] == 0.03
    rc = main(["plan", str(toml), "--nodes", "24", "--distance", "0.2", "--hm", "0.03", "--tries", "1", "--quiet",
               "--out", str(tmp_path / "q")])
    out = capsys.readouterr().out
    assert "planned again" not in out and "replan with --hm" in out
    assert "step_refined_from" not in json.loads((tmp_path / "q" / "report.json").read_text())
