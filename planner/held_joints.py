"""Torques the joints a sagittal plan holds still really need, by full 3D inverse dynamics.

A sagittal plan moves only the joints whose axis is parallel to the world y axis; the others (hip
abduction, yaw, oblique joints, sliders) are held at their initial value and their torque is not
reported (0 in ``traj.tau``). Here the plan is mapped into the ``3d`` layout of ``planner.dynamics``
(base_y = 0, roll = yaw = 0, held joints at their value with zero rate and acceleration; the
sagittal base_x, base_z, base_pitch and the planned joints as planned) and, per step k,

    r = ID(q, qd, qdd) + D qd - S tau_k - sum_c J_c^T F_c,k      (``Dynamics.id_residual``, 3d)

is evaluated with qdd = (qd[k+1] - qd[k]) / h_k, the step's planned torques tau_k and its world
contact forces F_k (y component 0). The state (q, qd) is taken where the plan's transcription
evaluates its dynamics (as ``planner.nlp`` and ``planner.residuals`` do): node k for ``forward``,
node k+1 for ``backward`` and ``trapezoidal`` (whose dynamics rows are backward Euler's; only its
position update is trapezoidal), the mean of nodes k and k+1 for ``midpoint``, and every stage of a
collocation (its stage states and accelerations solved from the plan; per step the largest value
over the stages is kept). Then

- a held joint's entry of r is the torque (N m; N for a slider) it must exert to stay still;
- the base rows base_y (N, along world y), base_roll and base_yaw (N m: moments about the base
  origin, about the base x axis after pitch and about world z) are the out-of-plane wrench the
  sagittal model silently assumes is zero: what the character would need from nowhere to stay in
  its plane;
- the in-plane rows (base_x, base_z, base_pitch, planned joints) repeat the plan's own dynamics
  equations: their largest value (N or N m) is reported as a check of the mapping (the plan's
  unscaled dynamics defect; ~0 for a converged plan evaluated with its own integrator).

A 3d plan maps onto itself; it has no held joints.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.dynamics import Dynamics, get_dynamics
from planner.trajectory import Trajectory
from urdf_io.morphology import Morphology

OUT_OF_PLANE = ("base_y", "base_roll", "base_yaw")


PASSIVE_HOLD_TOL = 1e-6   # N m: a held passive joint that needs more than this cannot stay still


@dataclass(frozen=True)
class HeldJoint:
    name: str
    value: float                 # rad (m), where it is held
    peak_abs_torque: float       # N m (N for a slider)
    peak_t: float                # s, time of the dynamics point of the peak step
    effort_limit: float | None   # N m, None when the joint has no finite limit; 0 for a passive joint
    peak_ratio: float | None     # peak / limit (None without a positive limit)

    @property
    def over_limit(self) -> bool:
        if self.effort_limit == 0.0:            # passive: no actuator holds it, only its spring (in the torque)
            return self.peak_abs_torque > PASSIVE_HOLD_TOL
        return self.peak_ratio is not None and self.peak_ratio > 1.0


@dataclass(frozen=True, eq=False)
class HeldTorques:
    """Per step k (N rows): ``t`` s where the dynamics are evaluated, ``torque`` (N, n_held) N m in
    ``joints`` order, ``base_wrench`` (N, 3): base_y force N, base_roll and base_yaw moments N m."""

    integrator: str
    t: np.ndarray
    joints: tuple[HeldJoint, ...]
    torque: np.ndarray
    base_wrench: np.ndarray
    max_in_plane_residual: float   # N or N m, largest in-plane row: a check of the mapping

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def over_limit(self) -> list[str]:
        return [j.name for j in self.joints if j.over_limit]

    @property
    def peak_base_wrench(self) -> tuple[float, float, float]:
        """Largest |base_y force| N, |roll moment| N m, |yaw moment| N m."""
        if not len(self.base_wrench):
            return (0.0, 0.0, 0.0)
        return tuple(float(x) for x in np.abs(self.base_wrench).max(axis=0))

    def to_dict(self) -> dict:
        """Strict-JSON data (a missing effort limit and its ratio as null)."""
        fy, mx, mz = self.peak_base_wrench
        return {
            "integrator": self.integrator,
            "joints": {j.name: {"held_at": float(j.value), "peak_abs_torque_Nm": float(j.peak_abs_torque),
                                "peak_t_s": float(j.peak_t),
                                "effort_limit_Nm": None if j.effort_limit is None else float(j.effort_limit),
                                "peak_ratio": None if j.peak_ratio is None else float(j.peak_ratio),
                                "over_limit": bool(j.over_limit)} for j in self.joints},
            "over_limit": self.over_limit,
            "peak_out_of_plane_base": {"force_y_N": fy, "moment_roll_Nm": mx, "moment_yaw_Nm": mz},
            "max_in_plane_residual": float(self.max_in_plane_residual),
        }


def _points(traj: Trajectory, integrator: str, morph: Morphology) -> list[tuple[np.ndarray, ...]]:
    """Per dynamics point of the transcription: (q, qd, qdd) (N, nq_traj) and its time (N,).

    The Euler family has one point per step, with qdd = (qd[k+1] - qd[k]) / h; a collocation has one
    per stage, with the stage states and accelerations solved from the plan (planner.residuals)."""
    from planner.transcription import get_transcription

    q, qd, t = traj.q, traj.qd, traj.t
    h = np.diff(t)
    acc = (qd[1:] - qd[:-1]) / h[:, None]
    trans = get_transcription(integrator)
    if integrator == "forward":
        return [(q[:-1], qd[:-1], acc, t[:-1])]
    if integrator in ("backward", "trapezoidal"):
        return [(q[1:], qd[1:], acc, t[1:])]
    if not trans.n_extra(1):
        return [(0.5 * (q[:-1] + q[1:]), 0.5 * (qd[:-1] + qd[1:]), acc, 0.5 * (t[:-1] + t[1:]))]
    from planner.residuals import layout_columns, stage_states

    dyn = get_dynamics(morph, traj.mode)
    cols = layout_columns(traj, dyn)
    jc = [list(traj.tau_names).index(n) for n in dyn.layout.joint_names]
    L = max(0.05, float(traj.base_pos[0, 2]))
    out = []
    for Q, V, A, c in stage_states(dyn, trans, q[:, cols], qd[:, cols], traj.tau[:, jc],
                                   np.transpose(traj.contact_force, (0, 2, 1)), h, L):
        full = [np.tile(q[0], (len(h), 1)), np.zeros((len(h), q.shape[1])), np.zeros((len(h), q.shape[1]))]
        for arr, src in zip(full, (Q, V, A)):
            arr[:, cols] = src
        out.append((*full, t[:-1] + c * h))
    return out


def held_torques(traj: Trajectory, morph: Morphology, integrator: str = "backward", *,
                 dyn3d: Dynamics | None = None, limits: dict[str, float] | None = None) -> HeldTorques:
    """Torques of ``traj``'s held joints and its out-of-plane base wrench (see the module docstring).

    ``integrator``: the plan's (report.json settings.integrator); ``dyn3d``: ``get_dynamics(morph, '3d')``
    if already built; ``limits``: effort limits (N m) by joint name overriding ``traj.joint_effort_max``
    (e.g. a servo's stall torque)."""
    dyn = dyn3d if dyn3d is not None else get_dynamics(morph, "3d")
    lay = dyn.layout
    if lay.mode != "3d":
        raise ValueError("held_torques needs the 3d dynamics (get_dynamics(morph, '3d'))")
    if tuple(traj.contact_names) != tuple(dyn.contact_names):
        raise ValueError(f"the plan's contacts {traj.contact_names} differ from the character's {dyn.contact_names}")
    names = list(traj.q_names)
    missing = [n for n in lay.joint_names if n not in names]
    if missing:
        raise ValueError(f"the plan lacks joints {', '.join(missing)} of this character")
    N = traj.n_intervals
    cols = [names.index(n) if n in names else -1 for n in lay.q_names]

    def to3d(a):
        out = np.zeros((len(a), lay.nq))
        for i, c in enumerate(cols):
            if c >= 0:
                out[:, i] = a[:, c]
        return out

    tn = list(traj.tau_names)
    tau = traj.tau[:, [tn.index(n) for n in lay.joint_names]]
    F = np.concatenate(list(traj.contact_force.transpose(0, 2, 1)), axis=1)     # 3 x (N nc)
    r, tp = None, None
    for qp, vp, acc, tq in _points(traj, integrator, morph):
        rs = np.array(dyn.id_residual.map(N)(to3d(qp).T, to3d(vp).T, to3d(acc).T, tau.T, F)).reshape(lay.nq, N).T
        if r is None:
            r, tp = rs, tq
        else:                 # several stages per step: keep, per step and row, the largest in magnitude
            pick = np.abs(rs) > np.abs(r)
            r = np.where(pick, rs, r)
    active = dict(zip(traj.tau_names, traj.joint_active))
    held = [n for n in lay.joint_names if not active[n]] if traj.mode == "sagittal" else []
    base_rows = [lay.q_names.index(n) for n in OUT_OF_PLANE]
    in_plane = [i for i, n in enumerate(lay.q_names) if n not in OUT_OF_PLANE and n not in held]
    lim = dict(zip(traj.tau_names, traj.joint_effort_max))
    lim.update(limits or {})
    joints, torque = [], np.zeros((N, len(held)))
    for j, n in enumerate(held):
        torque[:, j] = r[:, lay.q_names.index(n)]
        k = int(np.argmax(np.abs(torque[:, j])))
        peak = float(abs(torque[k, j]))
        e = float(lim[n])
        ok = math.isfinite(e) and e > 0
        joints.append(HeldJoint(name=n, value=float(traj.q[0, names.index(n)]), peak_abs_torque=peak,
                                peak_t=float(tp[k]), effort_limit=e if ok or e == 0 else None,
                                peak_ratio=peak / e if ok else None))
    return HeldTorques(integrator=integrator, t=tp.copy(), joints=tuple(joints), torque=torque,
                       base_wrench=r[:, base_rows].copy(),
                       max_in_plane_residual=float(np.abs(r[:, in_plane]).max()) if N else 0.0)
