"""planner.held_joints: torques of the joints a sagittal plan holds still, by full 3D inverse dynamics."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from plan_support import make_traj, quad
from planner.dynamics import GRAVITY, get_dynamics
from planner.held_joints import held_torques

ABD = ("lf_abd", "rf_abd", "lh_abd", "rh_abd")


def _moving_plan(m, rng, N=8, mirror=True, forces=None):
    """A sagittal plan of ``m`` with random in-plane motion (not a solution of anything); with
    ``mirror`` each right leg copies its left leg (angles, rates) so the body is left-right symmetric."""
    dyn = get_dynamics(m, "sagittal")
    lay = dyn.layout
    q = rng.uniform(-0.4, 0.4, (N + 1, lay.nq))
    qd = rng.uniform(-2, 2, (N + 1, lay.nq))
    q[:, 1] = 0.5
    tau = rng.uniform(-3, 3, (N, lay.nj))
    if mirror:
        for end in ("hip", "knee"):
            for a, b in (("lf", "rf"), ("lh", "rh")):
                ia, ib = lay.q_names.index(f"{a}_{end}"), lay.q_names.index(f"{b}_{end}")
                q[:, ib], qd[:, ib] = q[:, ia], qd[:, ia]
                tau[:, ib - lay.n_base] = tau[:, ia - lay.n_base]
    if forces is None:
        forces = np.zeros((N, 4, 3))
        forces[:, :, 0] = rng.uniform(-5, 5, (N, 4))
        forces[:, :, 2] = rng.uniform(0, 30, (N, 4))
        if mirror:
            forces[:, 1], forces[:, 3] = forces[:, 0], forces[:, 2]
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.03, N))])
    return make_traj(m, "sagittal", t, q, qd, tau, forces)


@pytest.mark.parametrize("integrator", ["backward", "midpoint", "forward"])
def test_symmetric_quad_needs_no_abduction_torque_and_no_out_of_plane_wrench(integrator):
    m = quad()
    traj = _moving_plan(m, np.random.default_rng(0))
    assert set(ABD) == {n for n, a in zip(traj.tau_names, traj.joint_active) if not a}
    res = held_torques(traj, m, integrator)
    assert res.names == ABD and res.torque.shape == (traj.n_intervals, 4)
    assert np.abs(res.torque).max() < 1e-9
    assert max(res.peak_base_wrench) < 1e-9
    assert res.max_in_plane_residual > 1.0          # a random plan: its in-plane equations do not hold
    assert res.over_limit == []


def test_in_plane_rows_repeat_the_sagittal_dynamics_residual():
    """The mapping into 3d: its in-plane rows equal the sagittal model's own residual, step by step."""
    m = quad()
    traj = _moving_plan(m, np.random.default_rng(1), mirror=False)
    dyn = get_dynamics(m, "sagittal")
    cols = [traj.q_names.index(n) for n in dyn.layout.q_names]
    jc = [traj.tau_names.index(n) for n in dyn.layout.joint_names]
    h = np.diff(traj.t)
    for integ in ("backward", "forward", "midpoint"):
        worst = 0.0
        for k in range(traj.n_intervals):
            j = {"backward": [k + 1], "forward": [k], "midpoint": [k, k + 1]}[integ]
            r = dyn.id_residual(traj.q[j][:, cols].mean(0), traj.qd[j][:, cols].mean(0),
                                (traj.qd[k + 1, cols] - traj.qd[k, cols]) / h[k], traj.tau[k, jc],
                                traj.contact_force[k].T)
            worst = max(worst, float(np.abs(np.array(r)).max()))
        assert held_torques(traj, m, integ).max_in_plane_residual == pytest.approx(worst, rel=1e-9)


def test_one_sided_load_shows_as_roll_and_yaw_moments():
    """Only the left feet carry F_z (and push forward F_x): the base needs a roll moment of
    sum F_z y and a yaw moment of -sum F_x y (y = +0.1 m) that the sagittal model never sees,
    while the held abduction joints carry the leg's share (still zero: the feet lie in their plane)."""
    m = quad()
    N = 4
    F = np.zeros((N, 4, 3))
    F[:, 0] = [3.0, 0.0, 20.0]
    F[:, 2] = [1.0, 0.0, 10.0]
    traj = _moving_plan(m, np.random.default_rng(2), N=N, forces=F)
    still = replace(traj, qd=np.zeros_like(traj.qd), q=np.repeat(traj.q[:1], N + 1, axis=0))
    res = held_torques(still, m)
    # gravity and all inertial terms are left-right symmetric; only the contact forces are not
    assert np.allclose(res.base_wrench[:, 0], 0.0, atol=1e-9)
    pitch = still.q[0, 2]
    # roll axis is the base x axis after pitch: (cos p, 0, -sin p); yaw about world z.
    # The moment of a force F at p_c about the base origin is (p_c - o) x F; residual = -that.
    o = still.base_pos[0]
    mom = sum(np.cross(still.contact_pos[0, c] - o, F[0, c]) for c in range(4))
    xr = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    assert res.base_wrench[0, 1] == pytest.approx(-mom @ xr, rel=1e-9)
    assert res.base_wrench[0, 2] == pytest.approx(-mom[2], rel=1e-9)
    assert abs(res.base_wrench[0, 1]) > 1.0 and abs(res.base_wrench[0, 2]) > 0.2
    assert np.abs(res.torque).max() < 1e-9


@pytest.mark.parametrize("abd,pitch", [(0.0, 0.0), (0.0, 0.3), (0.2, 0.3)])
def test_an_offset_mass_needs_m_g_r(abd, pitch):
    """A 1 kg pack 5 cm out to the side (+y) of the left front abduction joint (axis x), the body still,
    no contact force, pitched by ``pitch``: the joint holds sum m_i g y_i cos(pitch), y_i the lateral
    offset of each mass it carries. Abducted by ``abd``, the pack is at y = r cos(abd) and the leg
    (whose hip and knee then leave the plane and are held at their initial 0.3 and -0.6 rad) swings
    out by sin(abd) times the depth of each segment's centre of mass."""
    mp, r = 1.0, 0.05
    m = quad(payload=mp, payload_offset=r)
    m = replace(m, initial_joints=tuple((dict(m.initial_joints) | {"lf_abd": abd}).items()))
    lay = get_dynamics(m, "sagittal").layout
    q = np.zeros((3, lay.nq))
    q[:, 1], q[:, 2] = 0.5, pitch
    q[:, lay.n_base:] = [dict(m.initial_joints).get(n, 0.0) for n in lay.joint_names]
    traj = make_traj(m, "sagittal", [0.0, 0.02, 0.04], q, np.zeros_like(q), np.zeros((2, lay.nj)),
                     np.zeros((2, 4, 3)))
    res = held_torques(traj, m)
    tau = dict(zip(res.names, res.torque[0]))
    c3 = math.cos(0.3)
    depth = 0.05 * 0.01 + 0.3 * (0.02 + 0.1 * c3) + 0.2 * (0.02 + 0.2 * c3 + 0.1 * c3)   # kg m below the axis
    leg = depth * math.sin(abd) if abd else 0.0      # at abd = 0 the leg moves in the plane (hip, knee planned)
    assert ("lf_hip" in res.names) == (abd != 0)
    expect = GRAVITY * math.cos(pitch) * (mp * r * math.cos(abd) + leg)
    assert tau["lf_abd"] == pytest.approx(expect, rel=1e-9)
    assert abs(tau["rf_abd"]) < 1e-9 and abs(tau["lh_abd"]) < 1e-9
    j = res.joints[res.names.index("lf_abd")]
    assert j.name == "lf_abd" and j.value == pytest.approx(abd) and j.effort_limit == 5.0
    assert j.peak_ratio == pytest.approx(j.peak_abs_torque / 5.0) and not j.over_limit
    # a weaker servo: over its limit, and the report says so
    weak = held_torques(traj, m, limits={"lf_abd": 0.1})
    assert weak.over_limit == ["lf_abd"]
    d = json.loads(json.dumps(weak.to_dict(), allow_nan=False))
    assert d["over_limit"] == ["lf_abd"] and d["joints"]["lf_abd"]["peak_ratio"] > 1.0
    # a passive abduction joint (no actuator, effort limit 0) cannot hold the pack: over its limit, said
    # as a limit of 0; the unloaded right one needs nothing and holds
    passive = held_torques(traj, m, limits={"lf_abd": 0.0, "rf_abd": 0.0})
    assert passive.over_limit == ["lf_abd"]
    d = json.loads(json.dumps(passive.to_dict(), allow_nan=False))
    assert d["joints"]["lf_abd"]["effort_limit_Nm"] == 0.0 and d["joints"]["lf_abd"]["over_limit"]
    assert d["joints"]["rf_abd"]["over_limit"] is False


def test_no_limit_is_null_in_json_and_3d_plans_hold_nothing():
    m = quad()
    traj = _moving_plan(m, np.random.default_rng(3), N=3)
    inf = replace(traj, joint_effort_max=np.full(len(traj.tau_names), np.inf))
    d = json.loads(json.dumps(held_torques(inf, m).to_dict(), allow_nan=False))
    assert d["joints"]["lf_abd"]["effort_limit_Nm"] is None and d["joints"]["lf_abd"]["peak_ratio"] is None
    lay = get_dynamics(m, "3d").layout
    q = np.zeros((3, lay.nq))
    q[:, 2] = 0.5
    t3 = make_traj(m, "3d", [0, 0.02, 0.04], q, np.zeros_like(q), np.zeros((2, lay.nj)), np.zeros((2, 4, 3)))
    res = held_torques(t3, m)
    assert res.names == () and res.torque.shape == (2, 0) and res.over_limit == []


@pytest.fixture(scope="module")
def quad3d_sagittal_plan(tmp_path_factory):
    """A real sagittal plan (IPOPT, 20 nodes) of the test quadruped whose hip roll, neck yaw and oblique
    tail are held."""
    from pathlib import Path

    from planner.plan import plan
    from planner.settings import PlanSettings
    from urdf_io import load_character

    m = load_character(Path(__file__).parent / "data" / "quad3d.toml")
    out = tmp_path_factory.mktemp("quad3d_sag")
    res = plan(m, PlanSettings(mode="sagittal", nodes=20, distance=0.3, mu=0.8), out, quiet=True)
    assert res.converged
    from planner.trajectory import Trajectory

    return m, Trajectory.load(out / "trajectory.npz")


def test_a_real_sagittal_plan_its_own_equations_hold_and_the_held_joints_are_reported(quad3d_sagittal_plan):
    m, traj = quad3d_sagittal_plan
    from planner.settings import PlanSettings

    res = held_torques(traj, m, PlanSettings().integrator)
    mg = traj.mass * GRAVITY
    assert res.max_in_plane_residual < 1e-5 * mg              # the plan's own rows at every stage, ~0
    assert held_torques(traj, m, "forward").max_in_plane_residual > 1e-2 * mg   # evaluated elsewhere: not
    assert set(res.names) == {"LF_hip_roll", "RF_hip_roll", "LH_hip_roll", "RH_hip_roll", "neck_yaw", "tail_joint"}
    peak = {j.name: j.peak_abs_torque for j in res.joints}
    assert peak["LF_hip_roll"] < 1e-6                         # legs in their plane, feet below the hips
    assert peak["tail_joint"] > 1e-3                          # an oblique axis carries the tail's weight
    assert np.abs(traj.tau[:, traj.tau_names.index("tail_joint")]).max() == 0.0   # which the plan says is 0


def test_plan_flags_a_held_joint_over_its_limit(tmp_path, capsys):
    """`gaitforge plan` in sagittal mode reports what the joints it holds need, and warns when one of
    them needs more than its limit (here the oblique tail, given a 0.05 N m motor)."""
    import json
    import shutil
    from pathlib import Path

    from gaitforge.cli import main

    data = Path(__file__).parent / "data"
    shutil.copy(data / "quad3d.urdf", tmp_path / "quad3d.urdf")
    text = (data / "quad3d.toml").read_text().replace('plane = "3d"', 'plane = "sagittal"')
    (tmp_path / "quad.toml").write_text(text + "\n[joints.tail_joint]\neffort = 0.05\n")
    out = tmp_path / "plan"
    rc = main(["plan", str(tmp_path / "quad.toml"), "--nodes", "20", "--distance", "0.3", "--integrator", "backward",
               "--tries", "1", "--out", str(out), "--quiet"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    rep = json.loads((out / "report.json").read_text())
    held = rep["held_joints"]
    assert held["joints"]["tail_joint"]["peak_abs_torque_Nm"] > 0.05
    assert held["over_limit"] == ["tail_joint"] and rep["held_joints_within_limits"] is False
    assert "WARNING: holding tail_joint still needs more torque than its limit" in cap.err
    assert "held joints (out of the plane" in cap.out
