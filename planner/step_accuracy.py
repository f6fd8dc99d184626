"""Continuous-time accuracy of a plan, step by step.

For each interval k the continuous dynamics ``qdd = forward(q, qd, tau_k, F_k)`` are integrated from
the plan's own state at node k (q_k, qd_k) for the step's duration h_k = t[k+1] - t[k], with that
step's joint torques ``tau_k`` and world contact forces ``F_k`` (applied at the contact points through
the contact Jacobian) held constant, by classical RK4 in n equal substeps (h_k / n <= ``substep``).
The end state is compared with node k+1: a plan whose discrete equations are an accurate
transcription lands on its own next node; one that is not (e.g. backward Euler at 20 ms, which drops
a falling body by an extra g h^2 / 2 per step) does not.

One CasADi SX function integrates a whole step (an RK4 substep, ``mapaccum`` over the substeps),
expanded, and ``map`` evaluates all intervals at once: a 150-step plan takes a fraction of a second.
Joints a sagittal plan holds still are not coordinates of its dynamics, so they stay at their value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.dynamics import Dynamics, base_rotation
from planner.trajectory import Trajectory

TARGET_MEDIAN = 1e-3     # rad: median joint error per step the transcription should reach (issue 11)
TARGET_P90 = 1e-2        # rad: its 90th percentile
STEP_ORDER = 4           # a step's error is taken to fall at least as fast as h^STEP_ORDER (radau3: ~h^5-6)
METHOD_STEP = 0.02       # s: the method's nominal step, for bodies of length scale METHOD_LENGTH and up
METHOD_LENGTH = 0.4      # m


def nominal_step(length: float) -> float:
    """The nominal step (s) for a body of length scale ``length`` (m): the method's 20 ms from 0.4 m up,
    shorter as sqrt(length / 0.4 m) below (a body's motions quicken as sqrt(g / L): its limbs swing, and
    its torques accelerate them, faster), rounded down to 0.5 ms. At 20 ms a 0.1 m creature's plans missed
    their own next node by 0.1 rad at the 90th percentile; at 10 ms by 2e-4 (bench/NOTES.md, 13th session)."""
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"length scale must be a positive number of metres, got {length!r}")
    h = METHOD_STEP * min(1.0, math.sqrt(length / METHOD_LENGTH))
    return max(5e-4, math.floor(h / 5e-4 + 1e-9) * 5e-4)


def fast_springs(dyn: Dynamics, stiffness: dict[str, float], q: np.ndarray, hm: float) -> list[tuple[str, float]]:
    """(joint, omega rad/s) of each joint spring that swings faster than a step of ``hm`` s follows: omega
    = sqrt(k / M_jj), k its stiffness (``stiffness`` by joint name) and M_jj the joint's own inertia at the
    pose ``q`` (the dynamics' coordinates), with omega hm > 1. The h^STEP_ORDER rule of ``finer_step``
    does not hold there: the walker of the tests with 20 N m/rad ankles on light feet missed the target by
    the same 1.1e-3 rad median at 20 and 17.5 ms (bench/NOTES.md, twenty-third session)."""
    lay = dyn.layout
    M = np.array(dyn.mass_matrix(q))
    out = []
    for i, n in enumerate(lay.q_names[lay.n_base:], start=lay.n_base):
        k = stiffness.get(n, 0.0)
        omega = math.sqrt(k / M[i, i]) if k > 0 and M[i, i] > 0 else 0.0
        if omega * hm > 1.0:
            out.append((n, omega))
    return out


def finer_step(median: float, p90: float, hm: float, nodes: int, *, order: float = STEP_ORDER,
               safety: float = 0.9) -> tuple[float, int] | None:
    """The master step ``hm`` (s) and node count that should bring a plan's per-step joint error
    (``median``, ``p90``, rad) within TARGET_MEDIAN / TARGET_P90, keeping the horizon nodes x hm: the
    error taken to scale as h^order, with a safety factor; None when it already meets the target. hm
    is rounded down to 0.5 ms (at least 0.5 ms)."""
    worst = max(median / TARGET_MEDIAN, p90 / TARGET_P90)
    if not math.isfinite(worst) or worst <= 1.0:
        return None
    h = hm * safety * worst ** (-1.0 / order)
    h = max(5e-4, math.floor(h / 5e-4) * 5e-4)
    return h, int(math.ceil(nodes * hm / h - 1e-9))


def _stats(a: np.ndarray, t: np.ndarray) -> dict:
    if not len(a):
        return {"median": 0.0, "p90": 0.0, "max": 0.0, "worst_step": -1, "worst_t_s": 0.0}
    i = int(np.argmax(a))
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "max": float(a[i]),
            "worst_step": i, "worst_t_s": float(t[i])}


@dataclass(frozen=True, eq=False)
class StepAccuracy:
    """Per-step error of the plan against continuous-time integration (arrays of N, one per step).

    ``joint_error`` rad (m for sliders): max |q_sim - q_{k+1}| over the plan's moving joints;
    ``joint_rate_error`` rad/s (m/s) the same for the rates; ``base_pos_error`` m: distance between the
    integrated and planned base origins; ``base_angle_error`` rad: rotation angle between the integrated
    and planned base orientations. ``worst_joint`` names the joint of each step's ``joint_error``.
    """

    substep: float               # s, the longest RK4 substep used (h_k / n_substeps <= requested substep)
    n_substeps: int              # RK4 substeps per plan step
    t: np.ndarray                # (N,) s, start time of each step
    h: np.ndarray                # (N,) s, step durations
    joint_error: np.ndarray
    joint_rate_error: np.ndarray
    base_pos_error: np.ndarray
    base_angle_error: np.ndarray
    worst_joint: tuple[str, ...]
    wall_s: float

    @property
    def median(self) -> float:
        return float(np.median(self.joint_error)) if len(self.joint_error) else 0.0

    @property
    def p90(self) -> float:
        return float(np.percentile(self.joint_error, 90)) if len(self.joint_error) else 0.0

    @property
    def worst(self) -> float:
        return float(self.joint_error.max()) if len(self.joint_error) else 0.0

    @property
    def meets_target(self) -> bool:
        """Joint error median <= TARGET_MEDIAN and 90th percentile <= TARGET_P90 (rad)."""
        return self.median <= TARGET_MEDIAN and self.p90 <= TARGET_P90

    def summary(self) -> dict:
        j = _stats(self.joint_error, self.t)
        if j["worst_step"] >= 0:
            j["worst_joint"] = self.worst_joint[j["worst_step"]]
        return {"substep_s": float(self.substep), "n_substeps": int(self.n_substeps),
                "joint_error_rad": j, "joint_rate_error_rad_per_s": _stats(self.joint_rate_error, self.t),
                "base_pos_error_m": _stats(self.base_pos_error, self.t),
                "base_angle_error_rad": _stats(self.base_angle_error, self.t),
                "target": {"median_rad": TARGET_MEDIAN, "p90_rad": TARGET_P90},
                "meets_target": bool(self.meets_target), "wall_s": float(self.wall_s)}

    def to_dict(self, per_step: bool = True) -> dict:
        """Strict-JSON data: the summary and (``per_step``) the per-step arrays as lists."""
        d = self.summary()
        if per_step:
            d["per_step"] = {"t_s": [float(x) for x in self.t], "h_s": [float(x) for x in self.h],
                             "joint_error_rad": [float(x) for x in self.joint_error],
                             "joint_rate_error_rad_per_s": [float(x) for x in self.joint_rate_error],
                             "base_pos_error_m": [float(x) for x in self.base_pos_error],
                             "base_angle_error_rad": [float(x) for x in self.base_angle_error],
                             "worst_joint": list(self.worst_joint)}
        return d


def step_function(dyn: Dynamics, n_substeps: int) -> ca.Function:
    """``step(x, tau, F, h) -> x_end``: n_substeps of RK4 of the continuous dynamics over a step of h s
    from x = [q; qd] with tau (nj) and F (3, nc) held (an SX RK4 substep, ``mapaccum`` over n)."""
    lay = dyn.layout
    nq, nj, nc = lay.nq, lay.nj, len(dyn.contact_names)
    q, v = ca.SX.sym("q", nq), ca.SX.sym("qd", nq)
    tau, F, dt = ca.SX.sym("tau", nj), ca.SX.sym("F", 3, nc), ca.SX.sym("dt")
    # qdd = M^-1 (S tau + J^T F - h - D qd): minus the residual at zero acceleration
    # (an SX LDL^T solve of the symmetric positive definite M: a third of the operations of QR)
    D, LT, p = ca.ldl(dyn.mass_matrix(q))
    acc = ca.Function("acc", [q, v, tau, F],
                      [ca.ldl_solve(-dyn.id_residual(q, v, ca.SX.zeros(nq), tau, F), D, LT, p)])
    k1q, k1v = v, acc(q, v, tau, F)
    k2q, k2v = v + dt / 2 * k1v, acc(q + dt / 2 * k1q, v + dt / 2 * k1v, tau, F)
    k3q, k3v = v + dt / 2 * k2v, acc(q + dt / 2 * k2q, v + dt / 2 * k2v, tau, F)
    k4q, k4v = v + dt * k3v, acc(q + dt * k3q, v + dt * k3v, tau, F)
    x1 = ca.vertcat(q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))
    sub = ca.Function("rk4", [ca.vertcat(q, v), tau, F, dt], [x1]).expand()
    # MX around the mapped SX substep, so that the n substeps are one call node, not n inlined copies
    x, tau, F, h = ca.MX.sym("x", 2 * nq), ca.MX.sym("tau", nj), ca.MX.sym("F", 3, nc), ca.MX.sym("h")
    n = int(n_substeps)
    out = sub.mapaccum(n)(x, ca.repmat(tau, 1, n), ca.repmat(F, 1, n), ca.repmat(h / n, 1, n))
    return ca.Function("step", [x, tau, F, h], [out[:, -1]], ["x", "tau", "F", "h"], ["x_end"])


def _columns(traj: Trajectory, dyn: Dynamics) -> tuple[np.ndarray, np.ndarray]:
    """Columns of traj.q and of traj.tau of the dynamics layout's coordinates and joints."""
    if traj.mode != dyn.layout.mode:
        raise ValueError(f"the plan is in {traj.mode} mode, the dynamics in {dyn.layout.mode}")
    if tuple(traj.contact_names) != tuple(dyn.contact_names):
        raise ValueError(f"the plan's contacts {traj.contact_names} differ from the dynamics' {dyn.contact_names}")
    names, tn = list(traj.q_names), list(traj.tau_names)
    try:
        return (np.array([names.index(n) for n in dyn.layout.q_names], dtype=int),
                np.array([tn.index(n) for n in dyn.layout.joint_names], dtype=int))
    except ValueError as e:
        raise ValueError(f"trajectory does not fit these dynamics: {e}") from None


def integrate_steps(traj: Trajectory, dyn: Dynamics, substep: float = 5e-4,
                    threads: int = 2) -> tuple[np.ndarray, np.ndarray, int]:
    """(q_end, qd_end) each (N, nq) in the dynamics layout order, and the substeps per step, of the
    continuous dynamics integrated over every step from its start node (see the module docstring)."""
    if not substep > 0:
        raise ValueError(f"substep must be > 0 s, not {substep}")
    cols, jcols = _columns(traj, dyn)
    N, nq = traj.n_intervals, dyn.layout.nq
    h = np.diff(traj.t)
    n_sub = max(1, int(math.ceil(float(h.max()) / substep - 1e-9)))
    step = step_function(dyn, n_sub)
    x0 = np.concatenate([traj.q[:-1, cols], traj.qd[:-1, cols]], axis=1).T          # 2nq x N
    tau = traj.tau[:, jcols].T                                                      # nj x N
    F = np.concatenate(list(traj.contact_force.transpose(0, 2, 1)), axis=1) if N else np.zeros((3, 0))
    mapped = step.map(N, "thread", max(1, int(threads))) if threads > 1 else step.map(N)
    xe = np.array(mapped(x0, tau, F, h[None, :])).reshape(2 * nq, N).T
    return xe[:, :nq], xe[:, nq:], n_sub


def step_errors(traj: Trajectory, dyn: Dynamics, substep: float = 5e-4, threads: int = 2) -> StepAccuracy:
    """Per-step continuous-time error of ``traj`` under ``dyn`` (``get_dynamics(morph, traj.mode)``);
    RK4 substeps of at most ``substep`` s; ``threads`` for CasADi's map (1: serial)."""
    import time

    t0 = time.perf_counter()
    cols, _ = _columns(traj, dyn)
    lay = dyn.layout
    qe, ve, n_sub = integrate_steps(traj, dyn, substep, threads)
    qp, vp = traj.q[1:, cols], traj.qd[1:, cols]
    nb = lay.n_base
    dq, dv = np.abs(qe[:, nb:] - qp[:, nb:]), np.abs(ve[:, nb:] - vp[:, nb:])
    N = traj.n_intervals
    if lay.nj:
        jerr, verr = dq.max(axis=1), dv.max(axis=1)
        worst = tuple(lay.joint_names[i] for i in dq.argmax(axis=1))
    else:
        jerr, verr, worst = np.zeros(N), np.zeros(N), ("",) * N
    pos = [0, 1, 2] if lay.mode == "3d" else [0, 1]
    perr = np.linalg.norm(qe[:, pos] - qp[:, pos], axis=1)
    if lay.mode == "3d":
        aerr = np.array([_angle(base_rotation(a, lay), base_rotation(b, lay)) for a, b in zip(qe, qp)])
    else:
        aerr = np.abs(qe[:, 2] - qp[:, 2])
    h = np.diff(traj.t)
    return StepAccuracy(substep=float((h / n_sub).max()), n_substeps=n_sub, t=traj.t[:-1].copy(), h=h,
                        joint_error=jerr, joint_rate_error=verr, base_pos_error=perr, base_angle_error=aerr,
                        worst_joint=worst, wall_s=time.perf_counter() - t0)


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Rotation angle (rad) of Ra^T Rb, accurate for small angles."""
    R = Ra.T @ Rb
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(math.atan2(s, 0.5 * (np.trace(R) - 1.0)))
