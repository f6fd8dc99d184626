"""The per-step test of ``planner.step_accuracy`` with MuJoCo's rigid-body dynamics instead of ours.

The model is ``sim_playback.replay.build_model``'s (same base joints, held joints welded, damping as
the planner's, no armature) with every constraint disabled (no ground contact, no joint limits). For
each step k the state is set to node k and integrated for h_k = t[k+1] - t[k] by classical RK4 in n
equal substeps (h_k / n <= ``substep``); at every RK4 stage MuJoCo computes the acceleration from
``qfrc_applied`` = the step's planned joint torques tau_k plus sum_c J_c^T F_c, with J_c from ``mj_jac``
at the world contact point (the contact sphere's centre, body-fixed) in that stage's state and F_c the
plan's world contact force of step k. Only the stepping (RK4) is ours, identical to
``planner.step_accuracy``'s; mass matrix, bias forces, damping and Jacobians are MuJoCo's. The base
pose is compared with MuJoCo's own kinematics (root body position and quaternion).

Python drives every stage: ~1-2 s for a 150-step plan at 0.5 ms substeps (the CasADi version is ~10x
faster); use it as the independent check, ``planner.step_accuracy`` for routine reports.
"""
from __future__ import annotations

import math
import time

import numpy as np

from planner.step_accuracy import StepAccuracy
from planner.trajectory import Trajectory
from sim_playback.errors import PhysicsEngineMissing
from sim_playback.replay import ReplaySettings, build_model, length_scale
from urdf_io.morphology import Morphology


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise PhysicsEngineMissing("the MuJoCo step check needs MuJoCo: pip install 'gaitforge[sim]'") from None
    return mujoco


def step_check(traj: Trajectory, morph: Morphology, substep: float = 5e-4, *,
               length: float | None = None) -> StepAccuracy:
    """Per-step continuous-time error of ``traj`` in MuJoCo (same result type and summary as
    ``planner.step_accuracy.step_errors``); ``length`` only sizes the (disabled) contact geoms."""
    mujoco = _mujoco()
    if not substep > 0:
        raise ValueError(f"substep must be > 0 s, not {substep}")
    t_wall = time.perf_counter()
    L = length if length is not None else length_scale(traj)
    mm = build_model(morph, traj, ReplaySettings(dt=substep), L)
    model = mm.model
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT) | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    data = mujoco.MjData(model)
    act = np.flatnonzero(mm.qpos_idx >= 0)
    qadr, vadr = mm.qpos_idx[act], mm.dof_idx[act]
    nb = traj.n_base
    jact = act[act >= nb]                         # traj q columns of the planned joints
    tau_adr = mm.dof_idx[jact]
    spheres = [int(g) for g in mm.sphere_ids]
    sbody = [int(model.geom_bodyid[g]) for g in spheres]
    root = int(mm.body_ids[0])
    jacp = np.zeros((3, model.nv))

    def accel(q, v, tau, F):
        data.qpos[qadr], data.qvel[vadr] = q, v
        mujoco.mj_fwdPosition(model, data)
        frc = np.zeros(model.nv)
        frc[tau_adr] = tau
        for c, (g, b) in enumerate(zip(spheres, sbody)):
            if F[c].any():
                mujoco.mj_jac(model, data, jacp, None, data.geom_xpos[g], b)
                frc += jacp.T @ F[c]
        data.qfrc_applied[:] = frc
        mujoco.mj_forwardSkip(model, data, int(mujoco.mjtStage.mjSTAGE_POS), 0)
        return data.qacc[vadr].copy()

    h = np.diff(traj.t)
    N = traj.n_intervals
    n_sub = max(1, int(math.ceil(float(h.max()) / substep - 1e-9)))
    jerr, verr, perr, aerr, worst = np.zeros(N), np.zeros(N), np.zeros(N), np.zeros(N), []
    jnames = [traj.q_names[i] for i in jact]
    for k in range(N):
        q, v = traj.q[k, act].copy(), traj.qd[k, act].copy()
        tau, F = traj.tau[k, jact - nb], traj.contact_force[k]
        dt = h[k] / n_sub
        for _ in range(n_sub):
            a1 = accel(q, v, tau, F)
            v2 = v + dt / 2 * a1
            a2 = accel(q + dt / 2 * v, v2, tau, F)
            v3 = v + dt / 2 * a2
            a3 = accel(q + dt / 2 * v2, v3, tau, F)
            v4 = v + dt * a3
            a4 = accel(q + dt * v3, v4, tau, F)
            q = q + dt / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        isj = act >= nb
        dq, dv = np.abs(q[isj] - traj.q[k + 1, jact]), np.abs(v[isj] - traj.qd[k + 1, jact])
        if len(jact):
            i = int(dq.argmax())
            jerr[k], verr[k] = dq[i], dv.max()
            worst.append(jnames[i])
        else:
            worst.append("")
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        perr[k] = float(np.linalg.norm(data.xpos[root] - traj.base_pos[k + 1]))
        aerr[k] = _quat_angle(data.xquat[root], traj.base_quat_wxyz[k + 1])
    return StepAccuracy(substep=float((h / n_sub).max()), n_substeps=n_sub, t=traj.t[:-1].copy(), h=h,
                        joint_error=jerr, joint_rate_error=verr, base_pos_error=perr, base_angle_error=aerr,
                        worst_joint=tuple(worst), wall_s=time.perf_counter() - t_wall)


def _quat_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle (rad) between unit quaternions (w, x, y, z), accurate for small angles."""
    w = float(np.dot(a, b))                                   # real part of conj(a) b
    v = a[0] * b[1:] - b[0] * a[1:] - np.cross(a[1:], b[1:])  # its vector part
    return 2.0 * math.atan2(float(np.linalg.norm(v)), abs(w))
