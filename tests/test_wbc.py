"""The contact-aware QP controller of replays (``--control wbc``), in real MuJoCo with DAQP.

One small converged Finger Runner plan per module (conftest's plan_dir).
"""
from __future__ import annotations

import numpy as np
import pytest

from gaitforge import cli
from planner.trajectory import Trajectory, load_report
from urdf_io import load_character

pytestmark = pytest.mark.mujoco
mujoco = pytest.importorskip("mujoco")

from sim_playback.replay import (PERTURBATIONS, ReplaySettings, build_model, length_scale,  # noqa: E402
                                 make_law, press_loaded_contacts, pressed_contacts, replay)
from sim_playback.wbc import ContactQP  # noqa: E402


@pytest.fixture(scope="module")
def case(plan_dir):
    path = plan_dir / "trajectory.npz"
    traj = Trajectory.load(path)
    return traj, load_character(traj.character), length_scale(traj, load_report(path))


def _law(traj, morph, L, settings=ReplaySettings(control="wbc")):
    mm = build_model(morph, traj, settings, L)
    law = make_law(traj, mm, settings, L, None, morph)
    assert isinstance(law, ContactQP)
    return mm, law


def _at_node(mm, traj, k, lift=0.0):
    data = mujoco.MjData(mm.model)
    act = mm.qpos_idx >= 0
    data.qpos[mm.qpos_idx[act]] = traj.q[k][act]
    data.qvel[mm.dof_idx[act]] = traj.qd[k][act]
    data.qpos[mm.qpos_idx[list(traj.q_names).index("base_z")]] += lift
    data.time = float(traj.t[k])
    mujoco.mj_forward(mm.model, data)
    return data


def test_wbc_replays_the_plan(case):
    traj, morph, L = case
    r = replay(traj, morph, ReplaySettings(control="wbc"), length=L)
    assert r.control == "wbc" and "contact-aware QP" in r.control_detail
    assert not r.fell and 0.9 <= r.distance_ratio <= 1.1, (r.fell_reason, r.distance_ratio)
    assert np.abs(r.joint_error).max() < 0.2


def test_in_the_air_it_counts_on_no_force_and_its_torques_give_its_accelerations(case):
    """A loaded node's state lifted 5 cm: nothing touches, every force of the QP is zero, and the
    nominal model under the QP's torques accelerates exactly as the QP computed (M a + b = S tau)."""
    traj, morph, L = case
    mm, law = _law(traj, morph, L)
    k = int(np.argmax(pressed_contacts(traj).any(axis=1)))
    data = _at_node(mm, traj, k, lift=0.05)
    assert not law.touching(data).any()
    tau = law.solve(data)
    a, tau_qp, f = law.last
    assert np.all(f == 0.0) and np.allclose(tau, tau_qp)
    d2 = mujoco.MjData(law.model)
    d2.qpos[:], d2.qvel[:] = data.qpos, data.qvel
    d2.qfrc_applied[law.jv_adr] = tau
    mujoco.mj_forward(law.model, d2)
    assert np.allclose(d2.qacc_smooth, a, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(a).max()))   # (no joint limits)


def test_a_touching_support_carries_the_body_within_its_cone(case):
    """At the first loaded node, pressed as a replay starts there, the contacts the plan loads touch;
    the QP pushes on them (normal forces near the plan's) inside the friction pyramid, and the
    dynamics balance with those forces."""
    traj, morph, L = case
    mm, law = _law(traj, morph, L)
    k = int(np.argmax(pressed_contacts(traj).any(axis=1)))
    data = _at_node(mm, traj, k)
    loaded = pressed_contacts(traj)[k]
    assert loaded.any()
    press_loaded_contacts(mujoco, mm.model, data, mm, traj, loaded, 4e-5)
    mujoco.mj_step1(mm.model, data)                    # collisions for the foot switch
    touch = law.touching(data)
    assert np.array_equal(touch & loaded, loaded)
    law.solve(data)
    a, tau, f = law.last
    fz = f[:, 2]
    assert np.all(fz >= -1e-9) and np.all(np.abs(f[:, 0]) <= law.mu * fz + 1e-6)
    planned = traj.contact_force[k, :, 2]
    assert abs(fz.sum() - planned.sum()) < 0.35 * traj.mass * 9.81
    M = np.zeros((law.nv, law.nv))
    d2 = law.data
    mujoco.mj_fullM(law.model, d2, M)
    J = np.zeros((3, law.nv))
    gen = M @ a + d2.qfrc_bias - d2.qfrc_passive
    gen[law.jv_adr] -= tau
    for i, g in enumerate(law.spheres):
        mujoco.mj_jac(law.model, d2, J, None, d2.geom_xpos[g], int(law.model.geom_bodyid[g]))
        gen -= J.T @ f[i]
    assert np.abs(gen).max() < 1e-6 * traj.mass * 9.81 * L


def test_it_is_not_told_the_model_error(case):
    traj, morph, L = case
    s = ReplaySettings(control="wbc", perturbation=PERTURBATIONS[0])      # every mass +10%
    mm, law = _law(traj, morph, L, s)
    plant = float(mm.model.body_subtreemass[1])
    nominal = float(law.model.body_subtreemass[1])
    assert abs(nominal - morph.total_mass) < 1e-9 * morph.total_mass
    assert abs(plant - 1.1 * morph.total_mass) < 1e-9 * morph.total_mass


def test_verify_with_wbc_on_the_command_line(plan_dir, capsys):
    rc = cli.main(["verify", str(plan_dir), "--control", "wbc"])
    out = capsys.readouterr().out
    assert "control: wbc" in out and "MuJoCo replay, wbc, checked" in out
    assert rc == 0 and "verified (wbc)" in out


@pytest.mark.parametrize("name,mode", [("quad3d", "3d"), ("arm3d", "sagittal")])
def test_in_3d_and_with_held_joints_its_torques_give_its_accelerations(name, mode):
    """A 3d base (yaw, pitch, roll hinges) and a sagittal plan's welded joints: a pose in the air with
    random rates, the QP's torques accelerate the nominal model as the QP computed, with no force;
    a replay under it runs."""
    from test_sim_playback import _moving

    morph, traj = _moving(name, mode)
    mm, law = _law(traj, morph, 0.5)
    data = _at_node(mm, traj, 0)
    assert not law.touching(data).any()
    tau = law.solve(data)
    a, _, f = law.last
    assert np.all(f == 0.0) and len(tau) == int(traj.joint_active.sum())
    d2 = mujoco.MjData(law.model)
    d2.qpos[:], d2.qvel[:] = data.qpos, data.qvel
    d2.qfrc_applied[law.jv_adr] = tau
    mujoco.mj_forward(law.model, d2)
    assert np.allclose(d2.qacc_smooth, a, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(a).max()))   # (no joint limits)
    rep = replay(traj, morph, ReplaySettings(control="wbc"), length=0.5)
    assert rep.control == "wbc" and np.all(np.isfinite(rep.base_pos))


@pytest.mark.parametrize("control", ["pd", "wbc"])
def test_a_character_without_contacts_replays(control):
    """No contact points at all (a body in the air): the replay runs under every control."""
    from dataclasses import replace

    from test_sim_playback import DATA, _synthetic

    from planner.dynamics import get_dynamics

    morph = replace(load_character(DATA / "quad3d.toml"), contacts=())
    lay = get_dynamics(morph, "3d").layout
    q = np.zeros(lay.nq)
    q[lay.q_names.index("base_z")] = 1.0
    traj = _synthetic(morph, "3d", q, str(DATA / "quad3d.toml"))
    rep = replay(traj, morph, ReplaySettings(control=control), length=0.5)
    assert rep.control == control and rep.contact_force.shape[1] == 0
    assert abs(rep.base_pos[-1, 2] - 1.0) < 1e-3          # 4 ms of free fall
