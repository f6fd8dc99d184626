"""The contact-implicit direct-collocation NLP: variables, bounds, cost and their assembly.

Decision variables (N intervals, N+1 nodes; scaled so IPOPT sees numbers of order one):

    q[k], qd[k]          k = 0..N     generalised coordinates and their rates
    u[k] = tau[k]/tau_max             joint torques, held over interval k
    fn[k, c] = F_z / (m g)            normal force of contact c in body weights, held over interval k
    beta[k, c, d] >= 0                friction along unit direction d of the polyhedral cone (body weights)
    gamma[k, c] >= 0                  sliding-speed slack (m/s)
    h[k] in [h_min, h_max]            step scale: the step is h[k] hm
    eps >= 0                          the complementarity relaxation, minimised
    acc[k]                            the transcription's extra variables (collocation: stage accelerations)

Each interval's rows are the families of ``planner.constraints`` (integration and dynamics by the
chosen transcription of ``planner.transcription``, contact, friction, clearance); they are derived once
on one interval's ~50-150 local variables and evaluated per interval (``NLP.derivatives``). The task
adds its rows (a cycle's periodicity) and bounds (reach: start at rest, end beyond the distance).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from planner.constraints import (INTERVAL_FAMILIES, IntervalSymbols, landed_end_rows, load_share_rows,
                                 loading_rate_rows, periodic_rows, standing_start_rows, symmetric_rows)
from planner.dynamics import GRAVITY, Dynamics
from planner.settings import PlanSettings
from planner.symmetry import coordinate_mirror
from planner.terrain import FLAT, Terrain
from planner.transcription import Transcription, get_transcription
from urdf_io.morphology import Morphology

VEL_CAP = 100.0   # rad/s or m/s bound used where a joint has no velocity limit
FN_CAP = 20.0     # body weights: the normal-force bound when no max_grf is set


def friction_directions(mode: str, k: int) -> np.ndarray:
    """(K, 2) unit tangential directions: +-x in sagittal mode, k evenly spaced in 3d."""
    if mode == "sagittal":
        return np.array([[1.0, 0.0], [-1.0, 0.0]])
    a = 2 * np.pi * np.arange(k) / k
    return np.column_stack([np.cos(a), np.sin(a)])


@dataclass(frozen=True)
class Scales:
    mg: float        # body weight, N
    length: float    # characteristic length, m (for rotational rows)
    tau_max: np.ndarray  # (nj,)


class Vars:
    """Index book-keeping of the flat decision vector."""

    def __init__(self):
        self.parts: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.n = 0

    def add(self, name: str, shape: tuple[int, ...]) -> None:
        self.parts[name] = (self.n, shape)
        self.n += int(np.prod(shape))

    def slice(self, name: str) -> slice:
        off, shape = self.parts[name]
        return slice(off, off + int(np.prod(shape)))

    def view(self, w, name: str):
        """Reshaped view (numpy) or an SX reshaped to the variable's 2D shape (row-major as numpy)."""
        off, shape = self.parts[name]
        size = int(np.prod(shape))
        if isinstance(w, np.ndarray):
            return w[off:off + size].reshape(shape)
        return w[off:off + size]

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        w = np.zeros(self.n)
        for name, (off, shape) in self.parts.items():
            w[off:off + int(np.prod(shape))] = np.asarray(values[name], dtype=float).reshape(-1)
        return w

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        return {name: self.view(np.asarray(w, dtype=float).ravel(), name).copy() for name in self.parts}


@dataclass
class NLP:
    """A built transcription: symbols, bounds and index maps, ready for ``nlpsol``."""

    settings: PlanSettings
    dyn: Dynamics
    scales: Scales
    vars: Vars
    w: ca.SX
    f: ca.SX
    g_task: ca.SX                  # the task's rows outside the intervals (a cycle's periodicity), on w
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    q_init: np.ndarray
    dirs: np.ndarray
    energy_expr: ca.SX
    groups: dict[str, list[int]]   # constraint rows of each kind (integration, dynamics, ...)
    interval: "Interval"           # one interval's rows and their derivatives; rows 0..n_interval_rows
    n_interval_rows: int
    transcription: Transcription

    @property
    def N(self) -> int:
        return self.settings.nodes

    @property
    def ng(self) -> int:
        """Number of constraint rows."""
        return self.n_interval_rows + int(self.g_task.shape[0])

    @cached_property
    def g(self) -> ca.SX:
        """Every constraint row as one unrolled SX on ``w`` (for checks; the solver uses ``problem``)."""
        it = self.interval
        return ca.vertcat(*[it.rows(self.w[it.index[k].tolist()]) for k in range(self.N)], self.g_task)

    def problem(self, f: ca.SX | None = None) -> dict[str, ca.MX]:
        """``{"x", "f", "g"}`` for ``nlpsol``: MX graphs that map the interval functions over the intervals
        (set-up in milliseconds; the unrolled SX ``g`` of ``self.g`` is kept for checks)."""
        X, g_of = self._constraint_functions[0], self._constraint_functions[1]
        f = self.f if f is None else f
        return {"x": X, "f": ca.Function("f", [self.w], [f])(X), "g": g_of(X)}

    def derivatives(self, f: ca.SX) -> dict[str, ca.Function]:
        """``grad_f``, ``jac_g`` and ``hess_lag`` for IPOPT, assembled from one interval's derivatives.

        Every interval has the same rows in its own variables, so their Jacobian and Hessian are
        derived once, symbolically, on ~50-150 variables, and mapped over the intervals (CasADi
        ``map``); the nonzeros are placed into the whole problem's sparsity by index, and the Hessian
        blocks of nodes that neighbouring intervals share are summed by one constant sparse matrix. The
        objective's derivatives are taken in the variables it depends on only. This replaces CasADi's
        differentiation and colouring of the whole unrolled graph (2-9 s per solver set-up) and the
        unrolled SX of every interval (2-5 s, bench/NOTES.md). Only the objective's part depends on ``f``.
        """
        X, _, jac_g, hess_g = self._constraint_functions
        n = self.vars.n
        dep = np.flatnonzero(np.array(ca.which_depends(f, self.w, 1, False), dtype=bool))
        sub = self.w[dep.tolist()] if len(dep) else ca.SX(0, 1)
        Hs = ca.triu(ca.hessian(f, sub)[0]) if len(dep) else ca.SX(0, 0)
        hr, hc = (np.array(a, dtype=np.int64) for a in Hs.sparsity().get_triplet())
        of = ca.Function("objective_parts", [self.w], [f, ca.gradient(f, sub) if len(dep) else ca.SX(0, 1),
                                                       Hs.nz[:] if Hs.nnz() else ca.SX(0, 1)])
        fv, gsub, hnz = of(X)
        grad = ca.MX(ca.Sparsity.triplet(n, 1, dep.tolist(), [0] * len(dep)), gsub) if len(dep) else ca.MX(n, 1)
        Hf = _assemble_mx(n, n, dep[hr], dep[hc], hnz)
        p = ca.MX.sym("p", 0)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.ng)
        return {
            "grad_f": ca.Function("grad_f", [X, p], [fv, ca.densify(grad)], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("jac_g", [X, p], jac_g(X), ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("hess_lag", [X, p, lam_f, lam_g], [hess_g(X, lam_g) + lam_f * Hf],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }

    @cached_property
    def _constraint_functions(self) -> tuple[ca.MX, ca.Function, ca.Function, ca.Function]:
        """(X, g(X), (g, jac_g)(X), triu hess of lam_g . g (X, lam_g)): MX Functions over the intervals'
        mapped SX functions, plus the task's rows (periodicity, loading rate) as SX."""
        n, N, it = self.vars.n, self.N, self.interval
        ng = self.ng
        nk = self.n_interval_rows // N
        nl = it.index.shape[1]
        X = ca.MX.sym("x", n)
        lam_g = ca.MX.sym("lam_g", ng)
        Wl = ca.reshape(X[it.index.ravel().tolist()], nl, N)          # column k: interval k's variables
        extra = self.g_task                                           # rows outside the intervals
        ne = int(extra.shape[0])
        g_int = ca.vec(it.rows.map(N)(Wl))
        # Jacobian: each interval owns its rows, so the blocks never overlap
        r, c = (np.array(a, dtype=np.int64) for a in it.jac_sparsity.get_triplet())
        R = (np.arange(N)[:, None] * nk + r[None, :]).ravel()
        C = it.index[:, c].ravel()
        nzs = [ca.vec(it.jac.map(N)(Wl))]
        lam_int = ca.reshape(lam_g[:self.n_interval_rows], nk, N)
        hr, hc = (np.array(a, dtype=np.int64) for a in it.hess_sparsity.get_triplet())
        HR = np.minimum(it.index[:, hr], it.index[:, hc]).ravel()
        HC = np.maximum(it.index[:, hr], it.index[:, hc]).ravel()
        hnzs = [ca.vec(it.hess.map(N)(Wl, lam_int))]
        g_all = g_int
        if ne:
            le = ca.SX.sym("le", ne)
            Je = ca.jacobian(extra, self.w)
            He = ca.triu(ca.hessian(ca.dot(le, extra), self.w)[0])
            er, ec = (np.array(a, dtype=np.int64) for a in Je.sparsity().get_triplet())
            xr, xc = (np.array(a, dtype=np.int64) for a in He.sparsity().get_triplet())
            ge, jnz = ca.Function("task_rows", [self.w], [extra, Je.nz[:] if Je.nnz() else ca.SX(0, 1)])(X)
            g_all = ca.vertcat(g_int, ge)
            R, C = np.concatenate([R, self.n_interval_rows + er]), np.concatenate([C, ec])
            nzs.append(jnz)
            if He.nnz():
                hnzs.append(ca.Function("task_hess", [self.w, le], [He.nz[:]])(X, lam_g[self.n_interval_rows:]))
                HR, HC = np.concatenate([HR, xr]), np.concatenate([HC, xc])
        J = _assemble_mx(ng, n, R, C, ca.vertcat(*nzs))
        H = _assemble_mx(n, n, HR, HC, ca.vertcat(*hnzs))
        return (X, ca.Function("g", [X], [g_all]), ca.Function("jac_g", [X], [g_all, J]),
                ca.Function("hess_g", [X, lam_g], [H]))


def _assemble_mx(nrow: int, ncol: int, r: np.ndarray, c: np.ndarray, nz: ca.MX) -> ca.MX:
    """Sparse nrow x ncol MX from triplets (r, c, nz); duplicate positions are summed."""
    if len(r) == 0:
        return ca.MX(nrow, ncol)
    key = c * nrow + r                                    # column-major order = CasADi's nonzero order
    uniq, inv = np.unique(key, return_inverse=True)
    sp = ca.Sparsity.triplet(nrow, ncol, (uniq % nrow).tolist(), (uniq // nrow).tolist())
    if len(uniq) == len(key):
        perm = np.empty(len(key), dtype=np.int64)
        perm[inv] = np.arange(len(key))
        return ca.MX(sp, nz[perm.tolist()])
    A = ca.DM(ca.Sparsity.triplet(len(uniq), len(key), inv.tolist(), list(range(len(key)))), 1.0)
    return ca.MX(sp, ca.mtimes(A, nz))


@dataclass(frozen=True)
class Interval:
    """One interval's constraint rows in its local variables (q, qd at both ends, u, fn, beta, gamma,
    h, eps) with their Jacobian and the upper triangle of their Hessian; ``index[k]`` maps the local
    variables of interval k into the flat decision vector."""
    rows: ca.Function
    jac: ca.Function      # the Jacobian's nonzeros (jac_sparsity's order)
    hess: ca.Function     # the upper-triangle Hessian's nonzeros (hess_sparsity's order)
    index: np.ndarray     # N x n_local, int
    jac_sparsity: ca.Sparsity
    hess_sparsity: ca.Sparsity


def _interval_index(V: "Vars", N: int, nq: int, nj: int, nc: int, K: int, n_extra: int) -> np.ndarray:
    off = {name: o for name, (o, _) in V.parts.items()}
    rows = []
    for k in range(N):
        rows.append(np.concatenate([
            off["q"] + k * nq + np.arange(nq), off["qd"] + k * nq + np.arange(nq),
            off["q"] + (k + 1) * nq + np.arange(nq), off["qd"] + (k + 1) * nq + np.arange(nq),
            off["u"] + k * nj + np.arange(nj), off["fn"] + k * nc + np.arange(nc),
            off["beta"] + k * nc * K + np.arange(nc * K), off["gamma"] + k * nc + np.arange(nc),
            [off["h"] + k], [off["eps"]], off["acc"] + k * n_extra + np.arange(n_extra)]))
    return np.array(rows, dtype=np.int64)


def row_scales(lay, sliders, mg: float, length: float) -> np.ndarray:
    """Scale of each dynamics row: force rows (base translation, sliders) m g, torque rows m g L."""
    return np.array([mg if (n in ("base_x", "base_y", "base_z") or n in sliders) else mg * length
                     for n in lay.q_names])


def characteristic_length(m: Morphology, dyn: Dynamics, q0: np.ndarray) -> float:
    """Base height above the lowest contact at the initial pose (at least 5 cm)."""
    P = np.array(dyn.contact_pos(q0))
    return max(0.05, float(q0[dyn.layout.q_names.index("base_z")] - P[2].min()) if P.size else 0.3)


METHOD_BAND = 0.4        # m: the method's base height band, for bodies of length scale 0.8 m and up
BAND_PER_LENGTH = 0.5    # a smaller body's band: this share of its length scale


def nominal_band(length: float) -> float:
    """The base height band (m, +- about the initial height) for a body of length scale ``length`` m:
    the method's 0.4 m, or half the length scale for a body whose base stands under 0.8 m above its feet.
    A fixed 0.4 m let a 9 cm creature's body reach the ground (its plans dived onto it at their ends and
    fell so in MuJoCo; bench/NOTES.md, fourteenth session)."""
    return min(METHOD_BAND, BAND_PER_LENGTH * float(length))


METHOD_GRF = 3.0         # body weights: the most one contact may take by default (a running biped's foot)
LIMBS_GRF = 5.0          # body weights: with more than two limbs, the caps of all of them together


def nominal_grf(limbs: int) -> float:
    """The peak normal force per contact (body weights) for a body whose contacts sit on ``limbs``
    bodies. On one or two a running body stands on one limb at a time, which takes the whole stance
    load: ``METHOD_GRF`` (a running human's foot peaks near 2.5 body weights). On more, stances
    overlap and share it: ``LIMBS_GRF`` between them (1.67 for three, 1.25 for four, 0.83 for six; a
    trotting dog's forefoot peaks near 1.1). At 3 body weights per foot every Canine 8 m reach fell
    within a second in MuJoCo; at 1.25 and 1.0 they run without a fall (bench/NOTES.md, seventeenth
    session)."""
    n = max(1, int(limbs))
    return METHOD_GRF if n <= 2 else LIMBS_GRF / n


def reach_length(s: PlanSettings) -> float:
    """How far a reach task goes in the plane, m (to its goal point, else its distance)."""
    return math.hypot(*s.goal) if s.goal is not None else s.distance


def min_duration(s: PlanSettings, length: float) -> float:
    """The shortest horizon, s, that keeps a reach's mean speed within ``max_froude`` (0 without it)."""
    if s.task != "reach" or s.max_froude is None:
        return 0.0
    return reach_length(s) / math.sqrt(s.max_froude * GRAVITY * length)


def step_band(s: PlanSettings, length: float) -> tuple[float, float]:
    """(lower, upper) bound of the step scale h (steps of h x hm seconds): the settings' band, its lower end
    raised where the speed limit needs a longer horizon (never above the upper end: precheck refuses that)."""
    lo = max(s.h_min, min_duration(s, length) / (s.nodes * s.hm))
    return min(lo, s.h_max), s.h_max


def initial_pose(m: Morphology, dyn: Dynamics, terrain: Terrain = FLAT) -> np.ndarray:
    """Initial q: the character file's joint angles and base pitch, the base at x = y = 0, lowered
    (or raised) so that the lowest contact point touches the ground (z = 0, or the terrain's surface
    under it) unless a base height is given (then it is above the terrain's height at x = y = 0)."""
    lay = dyn.layout
    q = np.zeros(lay.nq)
    q0j = dict(zip(m.joint_names, m.q0_joints()))
    for i, n in enumerate(lay.joint_names):
        q[lay.n_base + i] = q0j[n]
    q[lay.q_names.index("base_pitch")] = m.initial_base_pitch
    iz = lay.q_names.index("base_z")
    if m.initial_base_height is not None:
        q[iz] = m.initial_base_height + (0.0 if terrain.is_flat else float(terrain.heights_np(0.0, 0.0)))
    elif m.contacts:
        P = np.array(dyn.contact_pos(q))
        q[iz] = -float((P[2] if terrain.is_flat else terrain.gap(P)).min())
    return q


def _local_layout(nq: int, nj: int, nc: int, K: int, n_extra: int) -> list[tuple[str, int]]:
    return [("xa", 2 * nq), ("xb", 2 * nq), ("u", nj), ("fn", nc), ("beta", nc * K), ("gamma", nc), ("h", 1),
            ("eps", 1), ("acc", n_extra)]


def interval_symbols(m: Morphology, dyn: Dynamics, s: PlanSettings, sc: Scales, dirs: np.ndarray,
                     trans: Transcription, q_init: np.ndarray | None = None) -> tuple[ca.SX, IntervalSymbols]:
    """(loc, symbols): one interval's local variable vector and its named parts. ``q_init``: the start
    pose (default ``initial_pose``), whose base height above the terrain centres the band."""
    lay = dyn.layout
    nq, nj, nc, K = lay.nq, lay.nj, len(m.contacts), len(dirs)
    local = _local_layout(nq, nj, nc, K, trans.n_extra(nq))
    loc = ca.SX.sym("loc", sum(n for _, n in local))
    lv, o = {}, 0
    for name, n in local:
        lv[name] = loc[o:o + n]
        o += n
    q0 = q_init if q_init is not None else initial_pose(m, dyn, s.terrain)
    x = IntervalSymbols(
        qk=lv["xa"][:nq], vk=lv["xa"][nq:], qk1=lv["xb"][:nq], vk1=lv["xb"][nq:], u=lv["u"], fn=lv["fn"],
        beta=ca.reshape(lv["beta"], K, nc), gamma=lv["gamma"], h=lv["h"][0], eps=lv["eps"][0], extra=lv["acc"],
        settings=s, dyn=dyn, trans=trans, mg=sc.mg, length=sc.length, tau_max=sc.tau_max, dirs=dirs,
        inv_row=1.0 / row_scales(lay, dyn.sliders, sc.mg, sc.length), band=_terrain_band(lay, s, q0))
    return loc, x


def _terrain_band(lay, s: PlanSettings, q_init: np.ndarray) -> tuple[float, float]:
    """The base's height above the terrain (m) that ``band_rows`` keeps: the start's, +- height_band, and
    on stairs +- a rise more (the ground under the base jumps by a rise at each edge it passes over; a
    band narrower than half a rise would have no height on both sides of the edge)."""
    iq = {n: i for i, n in enumerate(lay.q_names)}
    p0 = np.array([[q_init[iq["base_x"]]], [q_init[iq["base_y"]] if "base_y" in iq else 0.0], [q_init[iq["base_z"]]]])
    rel0 = float(np.asarray(s.terrain.gap(p0)).ravel()[0])
    half = s.height_band + (abs(s.terrain.rise) if s.terrain.has_edges else 0.0)
    return rel0 - half, rel0 + half


def plan_scales(m: Morphology, dyn: Dynamics, q_init: np.ndarray) -> Scales:
    jmap = {j.name: j for j in m.joints}
    # a passive joint's torque is fixed at 0 (its u bounds); its scale is 1 N m so that u = tau
    tau_max = np.array([1.0 if jmap[n].passive else jmap[n].effort for n in dyn.layout.joint_names], dtype=float)
    return Scales(mg=m.total_mass * GRAVITY, length=characteristic_length(m, dyn, q_init), tau_max=tau_max)


def build_nlp(m: Morphology, dyn: Dynamics, s: PlanSettings) -> NLP:
    """The whole NLP: every interval's rows (``planner.constraints``), the task's rows, bounds, cost."""
    lay = dyn.layout
    N, nq, nj, nc = s.nodes, lay.nq, lay.nj, len(m.contacts)
    unknown = [n for n, _ in s.torque_speed if n not in m.joint_names]
    if unknown:
        from planner.errors import PlannerInputError
        raise PlannerInputError(f"torque-speed line for '{unknown[0]}', which is not a joint of {m.name}")
    trans = get_transcription(s.integrator)
    dirs = friction_directions(s.mode, s.friction_directions)
    K = len(dirs)
    q_init = initial_pose(m, dyn, s.terrain)
    sc = plan_scales(m, dyn, q_init)
    n_extra = trans.n_extra(nq)

    V = Vars()
    V.add("q", (N + 1, nq))
    V.add("qd", (N + 1, nq))
    V.add("u", (N, nj))
    V.add("fn", (N, nc))
    V.add("beta", (N, nc, K))
    V.add("gamma", (N, nc))
    V.add("h", (N,))
    V.add("eps", (1,))
    V.add("acc", (N, n_extra))
    w = ca.SX.sym("w", V.n)

    def mat(name):
        off, shape = V.parts[name]
        size = int(np.prod(shape))
        flat = w[off:off + size]
        rows = shape[0]
        cols = size // rows
        return ca.reshape(flat, cols, rows).T  # row-major rows x cols

    Q, QD, U, H = mat("q"), mat("qd"), mat("u"), w[V.slice("h")]
    tau_dm = ca.DM(sc.tau_max)

    # ---- one interval's rows, as a function of its own variables ---------------------------------
    loc, xs = interval_symbols(m, dyn, s, sc, dirs, trans, q_init)
    rows_k, lo_k, hi_k, group_k = [], [], [], []
    for family in INTERVAL_FAMILIES:
        for name, expr, lo, hi in family(xs):
            expr = ca.vec(expr)
            n = int(expr.shape[0])
            rows_k.append(expr)
            lo_k.append(np.full(n, lo, dtype=float))
            hi_k.append(np.full(n, hi, dtype=float))
            group_k.extend([name] * n)
    step = ca.vertcat(*rows_k)
    n_k = int(step.shape[0])
    lam_k = ca.SX.sym("lam", n_k)
    Jk = ca.jacobian(step, loc)
    Hk = ca.triu(ca.hessian(ca.dot(lam_k, step), loc)[0])
    interval = Interval(
        rows=ca.Function("interval_rows", [loc], [step]),
        jac=ca.Function("interval_jac", [loc], [Jk.nz[:]]),
        hess=ca.Function("interval_hess", [loc, lam_k], [Hk.nz[:]]),
        index=_interval_index(V, N, nq, nj, nc, K, n_extra), jac_sparsity=Jk.sparsity(), hess_sparsity=Hk.sparsity())

    g, lbg, ubg = [], [np.tile(np.concatenate(lo_k), N)], [np.tile(np.concatenate(hi_k), N)]
    groups: dict[str, list[int]] = {}
    for i, name in enumerate(group_k):
        groups.setdefault(name, []).extend(range(i, N * n_k, n_k))
    for name in groups:
        groups[name].sort()

    # ---- rows outside the intervals: the task's ----------------------------------------------------
    T = s.hm * ca.sum1(H)
    row = N * n_k
    if s.task == "cycle" and s.symmetric:
        task_rows = symmetric_rows(Q, QD, H, mat("fn"), T, lay.q_names, coordinate_mirror(m, lay), s.speed,
                                   s.terrain.grade)
    elif s.task == "cycle":
        task_rows = periodic_rows(Q, QD, T, lay.q_names, s.speed, s.turn_rate, s.terrain.grade)
    else:
        task_rows = []
    if s.max_loading_rate is not None and nc:
        task_rows += loading_rate_rows(mat("fn"), H, s.hm, s.max_loading_rate, cyclic=s.task == "cycle")
    if s.standing_start and s.task == "reach" and nc:
        task_rows += standing_start_rows(mat("fn"))
    if s.landed_end and s.task == "reach" and nc:
        task_rows += landed_end_rows(Q, QD, mat("fn"), lay.q_names, s.terrain)
    if s.load_share > 0 and nc:
        task_rows += load_share_rows(mat("fn"), H, s.load_share)
    if task_rows:
        for name, expr, lo, hi in task_rows:
            expr = ca.vec(expr)
            n = int(expr.shape[0])
            g.append(expr)
            lbg.append(np.full(n, lo, dtype=float))
            ubg.append(np.full(n, hi, dtype=float))
            groups.setdefault(name, []).extend(range(row, row + n))
            row += n

    # ---- cost ---------------------------------------------------------------------------------------
    energy = sum(ca.sumsqr(tau_dm * U[k, :].T) * H[k] * s.hm for k in range(N))
    reg = sum(ca.sumsqr(U[k, :]) for k in range(N)) / N
    smooth = sum(ca.sumsqr(U[k + 1, :] - U[k, :]) for k in range(N - 1)) / N if s.smooth_weight else 0
    # loads spread over time and feet: the mean square normal force (body weights^2). Carrying the body
    # weight on average, it is least when stances are long and forces even, as in animals' walks and
    # trots, instead of brief hops at the force limit
    FNm = mat("fn")
    grf = sum(ca.sumsqr(FNm[k, :]) for k in range(N)) / N if (s.grf_weight and nc) else 0
    eps = w[V.slice("eps")][0]
    f = s.eps_weight * eps + s.reg_weight * reg + s.smooth_weight * smooth + s.grf_weight * grf

    lb, ub = variable_bounds(m, dyn, s, V, q_init, sc.length)
    return NLP(settings=s, dyn=dyn, scales=sc, vars=V, w=w, f=f, g_task=ca.vertcat(*g) if g else ca.SX(0, 1),
               lbw=V.pack(lb), ubw=V.pack(ub), lbg=np.concatenate(lbg), ubg=np.concatenate(ubg), q_init=q_init,
               dirs=dirs, energy_expr=energy, groups=groups, interval=interval, n_interval_rows=N * n_k,
               transcription=trans)


def variable_bounds(m: Morphology, dyn: Dynamics, s: PlanSettings, V: Vars, q_init: np.ndarray, length: float):
    """(lower, upper) per variable: joint position and rate limits, the base's height band and pitch
    range, torque within ``effort_fraction`` of its limit, normal force up to ``max_grf`` body weights, the step-scale band,
    and the task's fixed ends."""
    lay = dyn.layout
    N = s.nodes
    jmap = {j.name: j for j in m.joints}
    lb = {n: np.full(shape, -np.inf) for n, (_, shape) in V.parts.items()}
    ub = {n: np.full(shape, np.inf) for n, (_, shape) in V.parts.items()}
    for i, n in enumerate(lay.joint_names):
        jt = jmap[n]
        lo = jt.lower if math.isfinite(jt.lower) else -4 * math.pi
        hi = jt.upper if math.isfinite(jt.upper) else 4 * math.pi
        lb["q"][:, lay.n_base + i], ub["q"][:, lay.n_base + i] = lo, hi
        vmax = jt.velocity if math.isfinite(jt.velocity) else VEL_CAP
        lb["qd"][:, lay.n_base + i], ub["qd"][:, lay.n_base + i] = -vmax, vmax
    iq = {n: i for i, n in enumerate(lay.q_names)}
    z0 = q_init[iq["base_z"]]
    lb["q"][:, iq["base_z"]] = z0 - s.height_band
    ub["q"][:, iq["base_z"]] = z0 + s.height_band
    if not s.terrain.is_flat:   # the band rides on the terrain: widened by its rise and fall along the route
        x_hi = (s.distance if s.task == "reach" else abs(s.speed) * s.nodes * s.hm * s.h_max) + 1.0
        lo, hi = s.terrain.height_range(-1.0, x_hi)
        h0 = float(s.terrain.heights_np(0.0, 0.0))
        lb["q"][:, iq["base_z"]] += min(0.0, lo - h0)
        ub["q"][:, iq["base_z"]] += max(0.0, hi - h0)
    lb["q"][:, iq["base_pitch"]] = q_init[iq["base_pitch"]] - s.pitch_limit
    ub["q"][:, iq["base_pitch"]] = q_init[iq["base_pitch"]] + s.pitch_limit
    if s.mode == "3d":
        lb["q"][:, iq["base_roll"]], ub["q"][:, iq["base_roll"]] = -s.pitch_limit, s.pitch_limit
        # Euler angles are singular at pitch = +-pi/2: never come near it
        lb["q"][:, iq["base_pitch"]] = np.maximum(lb["q"][:, iq["base_pitch"]], -1.2)
        ub["q"][:, iq["base_pitch"]] = np.minimum(ub["q"][:, iq["base_pitch"]], 1.2)
    for n in ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw"):
        if n in iq:
            lb["qd"][:, iq[n]] = np.maximum(lb["qd"][:, iq[n]], -VEL_CAP)
            ub["qd"][:, iq[n]] = np.minimum(ub["qd"][:, iq[n]], VEL_CAP)
    cap = s.max_grf if s.max_grf is not None else FN_CAP
    lb["u"][:], ub["u"][:] = -s.effort_fraction, s.effort_fraction
    jmap = {j.name: j for j in m.joints}
    passive = [k for k, n in enumerate(lay.joint_names) if jmap[n].passive]
    lb["u"][:, passive], ub["u"][:, passive] = 0.0, 0.0      # no actuator
    lb["fn"][:], ub["fn"][:] = 0.0, cap
    lb["beta"][:], ub["beta"][:] = 0.0, cap * s.mu
    lb["gamma"][:], ub["gamma"][:] = 0.0, VEL_CAP
    lb["h"][:], ub["h"][:] = step_band(s, length)
    lb["eps"][:], ub["eps"][:] = 0.0, 1.0
    if s.task == "reach":
        lb["q"][0, :], ub["q"][0, :] = q_init, q_init
        lb["qd"][0, :], ub["qd"][0, :] = 0.0, 0.0
        if s.goal is not None:     # --to X,Y: the base ends over the goal point
            lb["q"][N, iq["base_x"]] = ub["q"][N, iq["base_x"]] = s.goal[0]
            lb["q"][N, iq["base_y"]] = ub["q"][N, iq["base_y"]] = s.goal[1]
        else:
            lb["q"][N, iq["base_x"]] = s.distance
        if s.heading is not None:  # --heading: the final yaw
            lb["q"][N, iq["base_yaw"]] = ub["q"][N, iq["base_yaw"]] = s.heading
    else:
        lb["q"][0, iq["base_x"]] = ub["q"][0, iq["base_x"]] = 0.0
        if "base_y" in iq:
            # a mirrored cycle's sway is centred on y = 0 by its rows (y[k + N/2] = -y[k]): pinning y[0] too
            # would make its sway and its yaw cross zero at the same node (a walk's are a quarter period apart)
            if not s.symmetric:
                lb["q"][0, iq["base_y"]] = ub["q"][0, iq["base_y"]] = 0.0
            lb["q"][0, iq["base_yaw"]] = ub["q"][0, iq["base_yaw"]] = 0.0
        if s.period is not None:
            hfix = s.period / (N * s.hm)
            if not (s.h_min - 1e-12 <= hfix <= s.h_max + 1e-12):
                from planner.errors import PlannerInputError
                raise PlannerInputError(f"--period {s.period}: with {N} nodes of {s.hm} s the period must lie in "
                                        f"[{N * s.hm * s.h_min:.3g}, {N * s.hm * s.h_max:.3g}] s")
            lb["h"][:] = ub["h"][:] = hfix
    return lb, ub
