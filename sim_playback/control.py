"""The control laws of a MuJoCo replay and the physics step they need.

Each law writes joint torques (N m) into ``qfrc_applied`` before every physics step, on the plan's
active joints only (held joints are welded in the model):

- ``feedback``: the plan's own law (``planner.gains.Gains``, the gains.npz contract):
  u = sat(u_ref[k] + K[k] (x - x_ref(t))), the state x read from MuJoCo's qpos / qvel by the law's
  ``x_names`` (a coordinate of the plan: its position; ``NAME.vel``: its rate). The torque is the one
  ``Gains.control`` computes.
- ``pd``: the planned torque of the current step plus Kp (q_ref - q) + Kd (qd_ref - qd) on every
  active joint, with (q_ref, qd_ref) the plan's state linear between nodes: the feedback law's
  reference, so ``pd`` is exactly the feedback law with K = [-Kp, -Kd] on the joints.
- ``open-loop``: the planned torques only.
- ``wbc``: a contact-aware QP that tracks the plan with the contacts that really touch
  (``sim_playback.wbc``; needs no gains.npz).

Every law saturates at each joint's effort limit (times ``effort_scale``; none when ``clip`` is off).
"""
from __future__ import annotations

import math

import numpy as np

from planner.gains import Gains
from planner.trajectory import Trajectory
from sim_playback.errors import ControlModeError, GainsMismatchError

CONTROLS = ("feedback", "pd", "open-loop", "wbc")
MIN_DT = 2e-5        # s, the stable step never goes below this
DT_SAFETY = 0.25     # fraction of the explicit-stepping stability limit used
DT_NODES = 60        # at most this many of the plan's nodes are sampled for the stable step


def interval(traj: Trajectory, t: float) -> tuple[int, float]:
    """(k, s): the plan's step k with t_k <= t < t_k+1 (clamped to the plan) and the share s in [0, 1]
    of it done at ``t`` s; the plan's state is linear between nodes k and k+1 in s."""
    k = int(np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, traj.n_intervals - 1))
    return k, float(np.clip((t - traj.t[k]) / (traj.t[k + 1] - traj.t[k]), 0.0, 1.0))


def full_mass_matrix(mujoco, model, data, out: np.ndarray) -> np.ndarray:
    """MuJoCo's dense mass matrix of ``data`` (after mj_forward) into ``out`` (nv, nv)."""
    try:
        mujoco.mj_fullM(model, data, out)              # MuJoCo >= 3.3: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)           # older: (m, dst, qM)
    return out


def resolve_control(control: str | None, gains: Gains | None) -> str:
    """The control mode to use: ``control``, or ``feedback`` when a law is given and ``pd`` otherwise."""
    if control is None:
        return "feedback" if gains is not None else "pd"
    if control not in CONTROLS:
        raise ControlModeError(f"control {control!r}: use one of {', '.join(CONTROLS)}")
    if control == "feedback" and gains is None:
        raise ControlModeError("control 'feedback' needs the plan's feedback law (gains.npz)")
    return control


class _Law:
    """What every law shares: the active joints' columns of q and their MuJoCo addresses."""

    name = ""

    def __init__(self, traj: Trajectory, qpos_idx: np.ndarray, dof_idx: np.ndarray):
        nb, nj = traj.n_base, len(traj.tau_names)
        self.traj = traj
        self.jcols = np.array([nb + i for i in range(nj) if traj.joint_active[i]], dtype=int)
        self.jq_adr, self.jv_adr = qpos_idx[self.jcols], dof_idx[self.jcols]

    def dof_gains(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """(P, D), each (n, nv, nv): torque on dof i per unit position (P) or rate (D) of dof j, one
        matrix per interval (or one for all), with the sign of a restoring gain."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget any state kept between calls (a replay restarted from another state)."""

    def describe(self) -> str:
        raise NotImplementedError


class JointPD(_Law):
    """``pd`` (kp, kd > 0) or ``open-loop`` (kp = kd = 0); gains in N m/rad and N m s/rad."""

    def __init__(self, traj: Trajectory, qpos_idx: np.ndarray, dof_idx: np.ndarray, kp: float, kd: float, *,
                 effort_scale: float = 1.0, torque_scale: float = 1.0, clip: bool = True):
        super().__init__(traj, qpos_idx, dof_idx)
        self.name = "pd" if (kp > 0 or kd > 0) else "open-loop"
        eff = traj.joint_effort_max[self.jcols - traj.n_base]
        limited = np.isfinite(eff) & (eff > 0) & clip
        passive = traj.joint_passive[self.jcols - traj.n_base]
        self.eff = np.where(passive, 0.0, np.where(limited, eff * effort_scale, np.inf))   # passive: no torque
        self.kp, self.kd = float(kp), float(kd)
        self.tau_plan = traj.tau[:, self.jcols - traj.n_base] * torque_scale

    def apply(self, data) -> None:
        traj = self.traj
        k, s = interval(traj, data.time)
        c = self.jcols
        qr = traj.q[k, c] + s * (traj.q[k + 1, c] - traj.q[k, c])
        qdr = traj.qd[k, c] + s * (traj.qd[k + 1, c] - traj.qd[k, c])
        u = self.tau_plan[k] + self.kp * (qr - data.qpos[self.jq_adr]) + self.kd * (qdr - data.qvel[self.jv_adr])
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[self.jv_adr] = np.clip(u, -self.eff, self.eff)

    def dof_gains(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        P, D = np.zeros((1, nv, nv)), np.zeros((1, nv, nv))
        P[0, self.jv_adr, self.jv_adr] = self.kp
        D[0, self.jv_adr, self.jv_adr] = self.kd
        return P, D

    def describe(self) -> str:
        if self.name == "open-loop":
            return "planned torques only"
        return f"joint PD, Kp {self.kp:.3g} N m/rad, Kd {self.kd:.3g} N m s/rad"


class FeedbackLaw(_Law):
    """The plan's feedback law ``gains`` (checked against the plan: node times, state names, joints)."""

    name = "feedback"

    def __init__(self, gains: Gains, traj: Trajectory, qpos_idx: np.ndarray, dof_idx: np.ndarray, *,
                 effort_scale: float = 1.0, torque_scale: float = 1.0, clip: bool = True):
        super().__init__(traj, qpos_idx, dof_idx)
        T = float(traj.t[-1])
        if len(gains.t) != len(traj.t) or not np.allclose(gains.t, traj.t, rtol=0, atol=1e-9 * max(1.0, T)):
            if len(gains.t) != len(traj.t):
                raise GainsMismatchError(f"gains: its {len(gains.t)} node times are not the plan's {len(traj.t)}")
            off = float(np.max(np.abs(gains.t - traj.t)))
            raise GainsMismatchError(f"gains: its node times differ from the plan's by up to {off:.3g} s (a law "
                                     "of another plan)")
        active = [traj.q_names[c] for c in self.jcols]
        driven = [n for c, n in zip(self.jcols, active) if not traj.joint_passive[c - traj.n_base]]
        if sorted(gains.u_names) != sorted(driven) or len(set(gains.u_names)) != len(gains.u_names):
            raise GainsMismatchError(f"gains: actuate {', '.join(gains.u_names) or 'nothing'}, the plan's active "
                                     f"driven joints are {', '.join(driven) or 'none'}")
        col = {n: i for i, n in enumerate(traj.q_names)}
        self.x_const = np.zeros(len(gains.x_names))      # held coordinates: their welded value, rate 0
        pos, vel = [], []                                # (x index, MuJoCo address, plan column)
        for j, n in enumerate(gains.x_names):
            rate = n.endswith(".vel")
            c = col.get(n[:-4] if rate else n)
            if c is None:
                raise GainsMismatchError(f"gains: state {n!r} is neither a coordinate of the plan nor NAME.vel of one")
            adr = (dof_idx if rate else qpos_idx)[c]
            if adr < 0:
                self.x_const[j] = 0.0 if rate else float(traj.q[0, c])
            else:
                (vel if rate else pos).append((j, int(adr), int(dof_idx[c])))
        self.x_pos = np.array([p[0] for p in pos], dtype=int)
        self.qpos_adr = np.array([p[1] for p in pos], dtype=int)
        self.x_vel = np.array([v[0] for v in vel], dtype=int)
        self.qvel_adr = np.array([v[1] for v in vel], dtype=int)
        self._x_dof = {p[0]: p[2] for p in pos}, {v[0]: v[2] for v in vel}
        jv = dict(zip(active, self.jv_adr))
        self.u_dof = np.array([jv[n] for n in gains.u_names], dtype=int)
        u_max = gains.u_max * effort_scale if clip else np.full(len(gains.u_names), np.inf)
        self.gains = Gains(gains.t, gains.x_names, gains.x_ref, gains.u_names, gains.u_ref * torque_scale,
                           gains.K, u_max)

    def state(self, data) -> np.ndarray:
        """The law's measured state x (nx,) from MuJoCo's qpos / qvel."""
        x = self.x_const.copy()
        x[self.x_pos] = data.qpos[self.qpos_adr]
        x[self.x_vel] = data.qvel[self.qvel_adr]
        return x

    def apply(self, data) -> None:
        u = self.gains.control(float(data.time), self.state(data))
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[self.u_dof] = u

    def dof_gains(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        K = self.gains.K
        out = []
        for x_dof in self._x_dof:
            G = np.zeros((len(K), nv, nv))
            for j, d in x_dof.items():
                G[:, self.u_dof, d] -= K[:, :, j]
            out.append(G)
        return out[0], out[1]

    def describe(self) -> str:
        g = self.gains
        joints = set(g.u_names)
        pos = [j for j, n in enumerate(g.x_names) if n in joints]
        vel = [j for j, n in enumerate(g.x_names) if n.endswith(".vel") and n[:-4] in joints]
        jp = float(np.abs(g.K[:, :, pos]).max(initial=0.0))
        jd = float(np.abs(g.K[:, :, vel]).max(initial=0.0))
        return (f"feedback law of gains.npz, {g.n_intervals} intervals, largest joint gains "
                f"{jp:.3g} N m/rad, {jd:.3g} N m s/rad")


def stable_dt(mujoco, model, qpos_nodes: np.ndarray, law: _Law, dt: float) -> float:
    """The physics step ``dt`` s, shortened where ``law`` would make explicit stepping unstable.

    MuJoCo steps applied forces explicitly: a law of stiffness P and damping D (torque per unit dof
    position and rate) needs dt < 2 / rho(M^-1 D) and dt < 2 / sqrt(rho(M^-1 P)), rho the spectral
    radius; for a joint PD this is dt < 2 I / Kd and dt < 2 sqrt(I / Kp) with I the joint's effective
    inertia. Gains that follow the whole character (m g L) or a stiff feedback law can need a far shorter
    step than the default on a light distal segment. Evaluated with M at (up to ``DT_NODES`` of) the
    plan's nodes ``qpos_nodes`` (n, nq) and the law's gains of the interval that starts there; uses
    ``DT_SAFETY`` of the limits, never less than ``MIN_DT``."""
    P, D = law.dof_gains(model.nv)
    if not (np.any(P) or np.any(D)):
        return dt
    data = mujoco.MjData(model)
    M = np.zeros((model.nv, model.nv))
    rho_p = rho_v = 0.0
    nodes = np.unique(np.linspace(0, len(qpos_nodes) - 1, min(DT_NODES, len(qpos_nodes))).round().astype(int))
    for k in nodes:
        data.qpos[:] = qpos_nodes[k]
        mujoco.mj_forward(model, data)
        full_mass_matrix(mujoco, model, data, M)
        try:
            Minv = np.linalg.inv(M)
        except np.linalg.LinAlgError:
            continue
        g = min(int(k), len(P) - 1)
        rho_p = max(rho_p, float(np.abs(np.linalg.eigvals(Minv @ P[g])).max()))
        rho_v = max(rho_v, float(np.abs(np.linalg.eigvals(Minv @ D[g])).max()))
    limits = [dt]
    if rho_v > 0 and math.isfinite(rho_v):
        limits.append(DT_SAFETY * 2.0 / rho_v)
    if rho_p > 0 and math.isfinite(rho_p):
        limits.append(DT_SAFETY * 2.0 / math.sqrt(rho_p))
    return max(MIN_DT, min(limits))
