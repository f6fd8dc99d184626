"""A feedback law with every plan: finite-horizon discrete LQR on the plan's own transcription.

Each interval k of a plan is a discrete map x_k+1 = Phi_k(x_k, u_k) defined implicitly by the same
rows the planner solved (``planner.transcription``: integration and the dynamics at every stage), with
the interval's contacts as the plan has them: a contact loaded in the plan (normal force above
``LOADED`` body weights) ends the step with its planned velocity (zero when it sticks), as in
velocity-level time stepping (an inelastic contact: an error in its position persists, one in its
velocity is absorbed), and its force becomes an unknown; the others keep their planned (zero) force.
A contact is pinned from its second loaded step on: at touch-down a foot a millimetre late in the
real world carries no force yet, and a law that counted on it would swing the leg instead.
The implicit function theorem on G(z; x_k, u_k) = 0, z = (x_k+1, stage accelerations, contact
forces), gives A_k = dx_k+1/dx_k and B_k = dx_k+1/du_k exactly from CasADi's Jacobians; a backward
Riccati recursion gives the gains (for a loopable cycle, iterated over periods until periodic).

Weights are relative to the character: positions in units of ``pos_scale`` L (translation) or
``angle_scale`` rad, rates in those units per sqrt(L / g), torques by their limits (``r_weight``).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.dynamics import GRAVITY, Dynamics
from planner.gains import Gains
from planner.loads import normal_forces
from planner.residuals import layout_columns
from planner.trajectory import Trajectory
from planner.transcription import Transcription, get_transcription

LOADED = 0.02          # body weights: a contact carrying more than this is pinned in the linearisation
SETTLED = True         # ... from its second loaded step on: at touch-down the law must not count on it


@dataclass(frozen=True)
class LQRWeights:
    """State and torque weights of the LQR, relative to the character (m, L, torque limits)."""

    pos_scale: float = 0.05        # translation error that costs as much as ...
    angle_scale: float = 0.05      # ... this angle error (rad) and ...
    rate_scale: float = 0.5        # ... these rates, in the position units per sqrt(L/g)
    base_x_weight: float = 0.3     # the forward position matters less than posture (at 0.1 the slower sprints'
                                   # replays lagged 7-12% behind; bench/NOTES.md, twelfth session)
    r_weight: float = 1.0          # torque weight: (tau / tau_max)^2 against a unit state cost
    foot_scale: float = 0.01       # contact-point height error (in L) that costs as much as a unit above:
                                   # where a foot is decides when it touches the ground
    terminal: float = 10.0         # terminal state weight, in stage weights (reach tasks)
    contact_compliance: float = 0.1  # sqrt(g L) of end velocity per body weight of force off the plan
    periods: int = 4               # loopable cycles: backward passes over the period


@dataclass(frozen=True, eq=False)
class Linearisation:
    """A_k (N, nx, nx), B_k (N, nx, nu) of the plan's discrete steps and how well G = 0 held there."""

    A: np.ndarray
    B: np.ndarray
    max_residual: float            # largest |G| at the plan (scaled rows): the plan really is a step


def _symbolic_step(dyn: Dynamics, trans: Transcription, nc: int, mode: str, mg: float, length: float,
                   row_scale: np.ndarray, compliance: float):
    """The implicit step G(z, x_k, u, p) as a CasADi Function with its Jacobians, for a pinned-contact mask."""
    lay = dyn.layout
    nq, nj = lay.nq, lay.nj
    ne = trans.n_extra(nq)
    d = 3 if mode == "3d" else 2
    acc = GRAVITY / length
    qk, vk, qk1, vk1 = (ca.SX.sym(n, nq) for n in ("qk", "vk", "qk1", "vk1"))
    e = ca.SX.sym("e", ne)
    lam = ca.SX.sym("lam", d, nc)              # forces of pinned contacts, body weights
    tau = ca.SX.sym("tau", nj)
    Fp = ca.SX.sym("Fp", 3, nc)                # planned force of every contact, N
    pin = ca.SX.sym("pin", nc)                 # 1: pinned, 0: planned force kept
    vt = ca.SX.sym("vt", 3, nc)                # planned velocity of each contact point at node k+1
    lam0 = ca.SX.sym("lam0", d, nc)            # planned force of the pinned contacts, body weights
    h = ca.SX.sym("dt")
    if mode == "3d":
        Fl = lam * mg
    else:
        Fl = ca.vertcat(lam[0, :], ca.DM.zeros(1, nc), lam[1, :]) * mg
    F = Fl * ca.repmat(pin.T, 3, 1) + Fp * ca.repmat(1 - pin.T, 3, 1)
    inv = ca.DM(1.0 / row_scale)
    rows = [trans.integration(qk, vk, qk1, vk1, e, h, acc), trans.internal(qk, vk, e, h, acc)]
    rows += [inv * dyn.id_residual(st.q, st.v, st.a, tau, F) for st in trans.stages(qk, vk, qk1, vk1, e, h, acc)]
    # velocity-level contact (Stewart-Trinkle time stepping): a loaded contact ends the step moving as
    # planned; an error in its position persists rather than being undone within one step. The pin is
    # compliant: a force off the plan's by 1 body weight lets the contact's end velocity differ by
    # ``compliance`` sqrt(g L), a damper ground. Rigid pins on two feet at once left directions that
    # are nearly uncontrollable, where the Riccati recursion asked for gains of 2000 N m per unit.
    dv = (dyn.contact_vel(qk1, vk1) - vt) / np.sqrt(GRAVITY * length)
    pin_rows = (dv if mode == "3d" else ca.vertcat(dv[0, :], dv[2, :])) + compliance * (lam - lam0)
    # unpinned contacts: their multiplier rows read lam = 0, so the system stays square
    rows.append(ca.vec(pin_rows * ca.repmat(pin.T, d, 1) + lam * ca.repmat(1 - pin.T, d, 1)))
    G = ca.vertcat(*rows)
    z = ca.vertcat(qk1, vk1, e, ca.vec(lam))
    x = ca.vertcat(qk, vk)
    p = ca.vertcat(ca.vec(Fp), pin, ca.vec(vt), ca.vec(lam0), h)
    return ca.Function("lin", [z, x, tau, p], [G, ca.jacobian(G, z), ca.jacobian(G, x), ca.jacobian(G, tau)]), ne, d


def pinned_contacts(traj: Trajectory) -> np.ndarray:
    """(N, nc) bool: the contacts the linearisation of each step pins (see the module docstring)."""
    loaded = normal_forces(traj) / (traj.mass * GRAVITY) > LOADED
    pins = loaded.copy()
    if SETTLED:
        pins[1:] &= loaded[:-1]
    return pins


def linearise(traj: Trajectory, dyn: Dynamics, integrator: str, length: float,
              compliance: float = LQRWeights.contact_compliance) -> Linearisation:
    """A_k, B_k of every step of ``traj`` under its own transcription (see the module docstring)."""
    from planner.nlp import row_scales
    from planner.residuals import stage_accelerations

    lay = dyn.layout
    trans = get_transcription(integrator)
    nq, nj, nc = lay.nq, lay.nj, len(traj.contact_names)
    mg = traj.mass * GRAVITY
    row_scale = row_scales(lay, dyn.sliders, mg, length)
    fun, ne, d = _symbolic_step(dyn, trans, nc, traj.mode, mg, length, row_scale, compliance)
    cols = layout_columns(traj, dyn)
    q, qd = traj.q[:, cols], traj.qd[:, cols]
    jc = [list(traj.tau_names).index(n) for n in lay.joint_names]
    tau = traj.tau[:, jc]
    N = traj.n_intervals
    dt = np.diff(traj.t)
    Fw = np.transpose(traj.contact_force, (0, 2, 1))          # N x 3 x nc
    E = stage_accelerations(dyn, trans, q, qd, tau, Fw, dt, length)   # ne x N
    nx = 2 * nq
    A = np.zeros((N, nx, nx))
    B = np.zeros((N, nx, nj))
    worst = 0.0
    pins = pinned_contacts(traj)
    for k in range(N):
        Fz = Fw[k, 2, :] / mg
        pin = pins[k].astype(float)
        lam = np.zeros((d, nc))
        lam[0] = Fw[k, 0] / mg
        if traj.mode == "3d":
            lam[1] = Fw[k, 1] / mg
        lam[-1] = Fz
        lam *= pin
        vt = np.array(dyn.contact_vel(q[k + 1], qd[k + 1]))
        p = np.concatenate([Fw[k].T.ravel(), pin, vt.T.ravel(), lam.T.ravel(), [dt[k]]])
        z = np.concatenate([q[k + 1], qd[k + 1], E[:, k], lam.T.ravel()])
        G, Gz, Gx, Gu = (np.array(a) for a in fun(z, np.concatenate([q[k], qd[k]]), tau[k], p))
        worst = max(worst, float(np.abs(G).max()))
        sol = np.linalg.lstsq(Gz, -np.hstack([Gx, Gu]), rcond=None)[0]
        A[k], B[k] = sol[:nx, :nx], sol[:nx, nx:]
    return Linearisation(A=A, B=B, max_residual=worst)


def lqr_gains(traj: Trajectory, dyn: Dynamics, integrator: str, length: float,
              weights: LQRWeights = LQRWeights()) -> tuple[Gains, Linearisation]:
    """The plan's feedback law (``planner.gains.Gains``) and the linearisation it came from."""
    lin = linearise(traj, dyn, integrator, length, weights.contact_compliance)
    lay = dyn.layout
    nq = lay.nq
    cols = layout_columns(traj, dyn)
    # the law drives the joints that have an actuator: a passive joint (effort limit 0) is left out of u
    tn = list(traj.tau_names)
    drive = [i for i, n in enumerate(lay.joint_names) if not traj.joint_passive[tn.index(n)]]
    jc = [tn.index(lay.joint_names[i]) for i in drive]
    tau_max = np.where(np.isfinite(traj.joint_effort_max[jc]) & (traj.joint_effort_max[jc] > 0),
                       traj.joint_effort_max[jc], np.abs(traj.tau[:, jc]).max(axis=0) + 1.0)
    qw = np.zeros(nq)
    tscale = np.sqrt(length / GRAVITY)
    for i, n in enumerate(lay.q_names):
        translation = n in ("base_x", "base_y", "base_z") or n in dyn.sliders
        qw[i] = 1.0 / ((weights.pos_scale * length) if translation else weights.angle_scale) ** 2
        if n == "base_x":
            qw[i] *= weights.base_x_weight
    vw = qw * tscale ** 2 / weights.rate_scale ** 2
    Q = np.diag(np.concatenate([qw, vw]))
    R = np.diag(weights.r_weight / tau_max ** 2)
    N = traj.n_intervals
    dt = np.diff(traj.t)
    T = float(traj.t[-1])
    # contact heights: Q_k += J_z^T J_z / (foot_scale L)^2 at node k (J_z the rows of the contacts' z)
    nc = len(traj.contact_names)
    Qn = np.repeat(Q[None], N + 1, axis=0)
    if nc and weights.foot_scale:
        q = traj.q[:, cols]
        for k in range(N + 1):
            Jz = np.array(dyn.contact_jac(q[k]))[2::3, :]
            Qn[k, :nq, :nq] += Jz.T @ Jz / (weights.foot_scale * length) ** 2
    K = np.zeros((N, len(drive), 2 * nq))
    passes = weights.periods if traj.task == "cycle" else 1
    P = Qn[N] * weights.terminal if traj.task != "cycle" else Qn[N]
    for _ in range(passes):
        for k in range(N - 1, -1, -1):
            Ak, Bk = lin.A[k], lin.B[k][:, drive]
            w = dt[k] / T * N          # stage weights in units of the mean step
            S = R * w + Bk.T @ P @ Bk
            Kk = -np.linalg.solve(S, Bk.T @ P @ Ak)
            P = Qn[k] * w + Ak.T @ P @ (Ak + Bk @ Kk)
            P = 0.5 * (P + P.T)
            K[k] = Kk
    x_names = tuple(lay.q_names) + tuple(f"{n}.vel" for n in lay.q_names)
    g = Gains(t=traj.t.copy(), x_names=x_names,
              x_ref=np.hstack([traj.q[:, cols], traj.qd[:, cols]]), u_names=tuple(lay.joint_names[i] for i in drive),
              u_ref=traj.tau[:, jc].copy(), K=K,
              u_max=np.where(np.isfinite(traj.joint_effort_max[jc]), traj.joint_effort_max[jc], np.inf))
    return g.validate(), lin


def period_multiplier(gains: Gains, lin: Linearisation, dyn: Dynamics) -> float:
    """A cycle's largest closed-loop Floquet multiplier under its law in the plan's own linearisation:
    |eig| of the product over the period of (A_k + B_k K_k). Below 1 the law pulls a small error back
    each period in the plan's model (the four characters' cycles: 0.5-0.8); a replay that drifts off
    anyway (the Canine's by its fifth period) parts from the model, not from the law's design."""
    drive = [list(dyn.layout.joint_names).index(n) for n in gains.u_names]
    M = np.eye(lin.A.shape[1])
    for k in range(gains.n_intervals):
        M = (lin.A[k] + lin.B[k][:, drive] @ gains.K[k]) @ M
    return float(np.max(np.abs(np.linalg.eigvals(M))))
