"""Residuals of a saved plan, recomputed from its arrays (never copied from the solver)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from planner.constraints import edge_clearance_points, edge_gap
from planner.dynamics import GRAVITY, Dynamics
from planner.nlp import row_scales
from planner.transcription import Transcription, get_transcription
from planner.terrain import split_forces
from planner.trajectory import FLAT_JSON, Trajectory

TOLERANCES = {
    "max_dynamics_defect": 1e-6,          # scaled units: force rows / (m g), torque rows / (m g L)
    "max_integration_defect": 1e-6,       # rad or m
    "max_complementarity": 1e-4,          # m N per unit body weight: height x normal force / (m g)
    "min_contact_height": -1e-6,          # m (a lower bound)
    "min_body_height": -1e-6,             # m: lowest joint or base centre of mass (with edge_clearance,
                                          # or limb point above the stairs' edge envelope)
    "max_friction_cone_violation": 1e-6,  # (|F_t| - mu F_z) / (m g)
    "max_limit_violation": 1e-6,          # relative to each limit
    "max_stick_slip": 1e-4,               # body weights x m/s: cone slack x slip speed of a loaded foot
}


@dataclass(frozen=True)
class Residuals:
    max_dynamics_defect: float
    max_integration_defect: float
    max_complementarity: float
    min_contact_height: float
    min_body_height: float
    max_friction_cone_violation: float
    max_limit_violation: float
    max_slip_inside_cone: float       # m/s: tangential speed of a loaded contact (> 5% body weight)
                                      # whose force is inside the friction cone (sticking must not slip)
    max_stick_slip: float             # bw m/s: max of (inner mu F_z - |F_t|) / (m g) x slip speed over the
                                      # loaded contacts: the planner's relaxed rule (cone slack) x
                                      # (slip) <= eps, checked like z F_z, so the allowance does not
                                      # depend on the robot's size
    sliding_events: int               # loaded contact steps with the force on the cone boundary (Coulomb sliding)
    max_friction_power: float         # W / (m g): F_t . v_t > 0 means friction pushes along the slip
    max_hover_friction: float = 0.0   # bw m: height x friction force / (m g) at node k+1, what z F_z <= eps
                                      # does not bound: a foot eps / F_z up leaning on up to mu F_z sideways

    def within_tolerance(self) -> dict[str, bool]:
        out = {}
        for k, tol in TOLERANCES.items():
            v = getattr(self, k)
            out[k] = bool(v >= tol) if k.startswith("min_") else bool(v <= tol)
        return out

    def ok(self) -> bool:
        return all(self.within_tolerance().values())

    def to_dict(self) -> dict:
        return {k: (int(v) if k == "sliding_events" else float(v)) for k, v in asdict(self).items()}


def layout_columns(traj: Trajectory, dyn: Dynamics) -> np.ndarray:
    """Column indices into traj.q of the dynamics layout's coordinates."""
    names = list(traj.q_names)
    try:
        return np.array([names.index(n) for n in dyn.layout.q_names])
    except ValueError as e:
        raise ValueError(f"trajectory does not fit these dynamics: {e}") from None


def compute_residuals(traj: Trajectory, dyn: Dynamics, *, integrator: str, mu: float, length: float,
                      friction_directions: int = 10, edges: bool = False) -> Residuals:
    """Residuals of ``traj`` under ``dyn``; ``length`` is the plan's scale L (report.json: scales.length).
    ``edges``: the plan was made with ``edge_clearance``, so its limb points over stair edges count in
    ``min_body_height``."""
    lay = dyn.layout
    cols = layout_columns(traj, dyn)
    q, qd = traj.q[:, cols], traj.qd[:, cols]
    jcols = [list(traj.tau_names).index(n) for n in lay.joint_names]
    tau = traj.tau[:, jcols]
    mg = traj.mass * GRAVITY
    row_scale = row_scales(lay, dyn.sliders, mg, length)
    N = traj.n_intervals
    dt = np.diff(traj.t)
    dyn_def, int_def = step_defects(dyn, get_transcription(integrator), q, qd, tau,
                                    np.transpose(traj.contact_force, (0, 2, 1)), dt, row_scale, length)
    nc = len(traj.contact_names)
    comp = cone = slide = power = stick_slip = hover = 0.0
    events = 0
    hmin = np.inf
    if nc:
        terrain = traj.terrain_model()
        # heights above the terrain; forces split along its normal and tangent plane under each contact
        # at node k+1, as the planner's rows (flat: z, F_z and the x-y parts exactly)
        if terrain.is_flat:
            z = traj.contact_pos[:, :, 2]
        else:
            z = traj.contact_pos[:, :, 2] - terrain.heights_np(traj.contact_pos[:, :, 0], traj.contact_pos[:, :, 1])
        hmin = float(z.min())
        P1 = traj.contact_pos[1:]
        Fz, Ftv = split_forces(terrain, traj.mode, traj.contact_force, P1)
        comp = float(np.max(np.maximum(z[1:], 0) * np.maximum(Fz, 0)) / mg)
        Ft = np.linalg.norm(Ftv, axis=2) if not terrain.is_flat else np.linalg.norm(traj.contact_force[:, :, :2], axis=2)
        hover = float(np.max(np.maximum(z[1:], 0) * Ft) / mg)
        cone = float(max(0.0, np.max(Ft - mu * Fz)) / mg)
        cone = max(cone, float(max(0.0, -Fz.min())) / mg)
        vel = np.diff(traj.contact_pos, axis=0) / dt[:, None, None]  # N x nc x 3: slip over each step
        if terrain.is_flat:
            vt = np.linalg.norm(vel[:, :, :2], axis=2)
        else:
            _, vtv = split_forces(terrain, traj.mode, vel, P1)        # the slip in the tangent plane
            vt = np.linalg.norm(vtv, axis=2)
        loaded = Fz > 0.05 * mg
        # the polygonal cone's boundary lies as low as cos(pi/K) mu F_z between its K corners
        inner = 1.0 if traj.mode == "sagittal" else float(np.cos(np.pi / max(friction_directions, 3)))
        sticking = loaded & (Ft < 0.95 * inner * mu * Fz)
        slide = float(vt[sticking].max()) if sticking.any() else 0.0
        slack = np.maximum(inner * mu * Fz - Ft, 0.0) / mg
        stick_slip = float((slack * vt)[loaded].max()) if loaded.any() else 0.0
        events = int(np.sum(loaded & ~sticking & (vt > 1e-3)))
        power = float(max(0.0, np.max(np.sum(traj.contact_force[:, :, :2] * vel[:, :, :2], axis=2) if terrain.is_flat
                                      else np.sum(Ftv * vel, axis=2))) / mg)
    lim = 0.0
    jq, jqd = traj.joint_q(), traj.joint_qd()
    for i in range(len(traj.tau_names)):
        lo, hi = traj.joint_lower[i], traj.joint_upper[i]
        span = max(1.0, abs(hi - lo)) if np.isfinite(hi - lo) else 1.0
        if np.isfinite(lo):
            lim = max(lim, float((lo - jq[:, i]).max()) / span)
        if np.isfinite(hi):
            lim = max(lim, float((jq[:, i] - hi).max()) / span)
        vm = traj.joint_vel_max[i]
        if np.isfinite(vm) and vm > 0:
            lim = max(lim, float((np.abs(jqd[:, i]) - vm).max()) / vm)
        em = traj.joint_effort_max[i]
        if np.isfinite(em) and em > 0:
            lim = max(lim, float((np.abs(traj.tau[:, i]) - em).max()) / em)
        elif traj.joint_passive[i] and len(traj.tau):        # a passive joint: any torque (N m) is over its limit
            lim = max(lim, float(np.abs(traj.tau[:, i]).max()))
    return Residuals(max_dynamics_defect=dyn_def, max_integration_defect=int_def, max_complementarity=comp,
                     min_contact_height=hmin, min_body_height=_min_body_height(traj, dyn, q, edges),
                     max_friction_cone_violation=cone, max_limit_violation=max(lim, 0.0),
                     max_slip_inside_cone=slide, max_stick_slip=stick_slip, sliding_events=events,
                     max_friction_power=power, max_hover_friction=hover)


def _min_body_height(traj: Trajectory, dyn: Dynamics, q: np.ndarray, edges: bool = False) -> float:
    """Lowest height (m) of a joint or the base's centre of mass above the plan's terrain over the nodes,
    and with ``edges`` on stairs how far the points along the limbs clear the edges (``edge_gap``
    without the planner's margin: a limb through a stair's corner is not physical)."""
    low = min(float(_gap(traj, np.array(dyn.clearance_points(qq))).min()) for qq in q)
    if not edges or traj.terrain == FLAT_JSON:
        return low
    terrain = traj.terrain_model()
    per_node = [edge_clearance_points(dyn, terrain, qq) for qq in q[1:]]
    for i in range(len(per_node[0]) if per_node else 0):      # one evaluation per segment, all nodes at once
        env = per_node[0][i][1]
        p = np.hstack([np.array(pts[i][0]) for pts in per_node])
        low = min(low, float(np.min(np.asarray(edge_gap(p, terrain, env, margin=0.0)))))
    return low


def _gap(traj: Trajectory, p: np.ndarray) -> np.ndarray:
    """Heights of points p (3, n) above the plan's terrain (flat: p[2])."""
    return p[2] if traj.terrain == FLAT_JSON else traj.terrain_model().gap(p)


def _step_symbols(dyn: Dynamics, trans: Transcription, nq: int, nj: int, nc: int, row_scale: np.ndarray,
                  length: float):
    """(e, p, dynamics rows, integration rows): one interval's rows with parameters
    p = (q_k, v_k, q_k+1, v_k+1, tau, F flat, dt)."""
    import casadi as ca

    qk, vk, qk1, vk1 = (ca.SX.sym(n, nq) for n in ("qk", "vk", "qk1", "vk1"))
    e, tt, ff, h = ca.SX.sym("e", trans.n_extra(nq)), ca.SX.sym("tau", nj), ca.SX.sym("F", 3, nc), ca.SX.sym("dt")
    acc = 9.81 / length
    inv = ca.DM(1.0 / row_scale)
    dyn_rows = ca.vertcat(*[inv * dyn.id_residual(st.q, st.v, st.a, tt, ff)
                            for st in trans.stages(qk, vk, qk1, vk1, e, h, acc)])
    integ = trans.integration(qk, vk, qk1, vk1, e, h, acc)
    return e, ca.vertcat(qk, vk, qk1, vk1, tt, ca.vec(ff), h), dyn_rows, trans.internal(qk, vk, e, h, acc), integ


def _params(q, qd, tau, F, dt) -> np.ndarray:
    N = len(dt)
    Fflat = F.transpose(0, 2, 1).reshape(N, -1) if F.shape[2] else np.zeros((N, 0))
    return np.column_stack([q[:-1], qd[:-1], q[1:], qd[1:], tau, Fflat, dt]).T


def stage_accelerations(dyn: Dynamics, trans: Transcription, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                        F: np.ndarray, dt: np.ndarray, length: float) -> np.ndarray:
    """(n_extra, N) the transcription's extra variables of every interval, solved (Newton) from the stage
    dynamics given node k, the interval's torque and its force (F (N, 3, nc) world N)."""
    import casadi as ca

    nq, N = q.shape[1], len(dt)
    ne = trans.n_extra(nq)
    if not ne:
        return np.zeros((0, N))
    mg = 1.0  # the rows are zero at the root whatever their scale
    e, p, dyn_rows, internal, _ = _step_symbols(dyn, trans, nq, tau.shape[1], F.shape[2], np.ones(nq) * mg, length)
    rf = ca.rootfinder("stage_acc", "newton", ca.Function("stage_dynamics", [e, p], [ca.vertcat(internal, dyn_rows)]),
                       {"abstol": 1e-10, "max_iter": 50, "error_on_fail": False})
    acc = 9.81 / length
    E0 = np.column_stack([trans.extra_guess(q[k], qd[k], q[k + 1], qd[k + 1], dt[k], acc) for k in range(N)])
    return np.array(rf.map(N)(E0, _params(q, qd, tau, F, dt)))


def stage_states(dyn: Dynamics, trans: Transcription, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                 F: np.ndarray, dt: np.ndarray, length: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Per stage of the transcription: (Q, V, A) each (N, nq) where its dynamics hold, and the stage's
    place c in the interval (0..1), with the stage accelerations solved as ``stage_accelerations``."""
    import casadi as ca

    nq, N = q.shape[1], len(dt)
    qk, vk, qk1, vk1 = (ca.SX.sym(n, nq) for n in ("qk", "vk", "qk1", "vk1"))
    e, h = ca.SX.sym("e", trans.n_extra(nq)), ca.SX.sym("dt")
    st = trans.stages(qk, vk, qk1, vk1, e, h, 9.81 / length)
    f = ca.Function("stages", [e, qk, vk, qk1, vk1, h], [ca.vertcat(s.q, s.v, s.a) for s in st]).map(N)
    E = stage_accelerations(dyn, trans, q, qd, tau, F, dt, length)
    outs = f(E, q[:-1].T, qd[:-1].T, q[1:].T, qd[1:].T, dt[None, :])
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    res = []
    for s, o in zip(st, outs):
        o = np.array(o)
        res.append((o[:nq].T, o[nq:2 * nq].T, o[2 * nq:].T, s.c))
    return res


def step_defects(dyn: Dynamics, trans: Transcription, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                 F: np.ndarray, dt: np.ndarray, row_scale: np.ndarray, length: float) -> tuple[float, float]:
    """(max scaled dynamics defect, max integration defect) of the nodes under ``trans``.

    q, qd (N+1, nq); tau (N, nj); F (N, 3, nc) world N; dt (N,). The Euler family has no hidden
    variables: both rows are evaluated at the nodes. A collocation's stage accelerations are not in the
    saved plan: they are solved from the stage dynamics (Newton) given node k, its torque and force,
    so its dynamics hold exactly and the integration rows measure the plan: position rows in m or
    rad, rate rows times the step (the position a rate's defect makes over the step), so that both
    meet the one tolerance."""
    import casadi as ca

    nq, N = q.shape[1], len(dt)
    e, p, dyn_rows, internal, integ = _step_symbols(dyn, trans, nq, tau.shape[1], F.shape[2], row_scale, length)
    E = stage_accelerations(dyn, trans, q, qd, tau, F, dt, length)
    D, I = ca.Function("rows", [e, p], [dyn_rows, ca.vertcat(integ, internal)]).map(N)(E, _params(q, qd, tau, F, dt))
    I = np.abs(np.array(I))
    I[trans.rate_rows(nq)] *= dt          # a rate's defect as the position it makes over the step
    return float(np.abs(np.array(D)).max()), float(I.max())
