"""The NLP's constraint families, one named function each, on one interval's local symbols.

Each family returns rows as ``(group, expr, lower, upper)``; ``planner.nlp`` stacks them into the
interval's rows (derived once and evaluated per interval) and sums the groups into report-friendly
index lists. Units: forces in body weights (m g), dynamics rows divided by m g (force rows) or m g L
(torque rows), so complementarity products are in body-weight metres and eps is too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.dynamics import Dynamics
from planner.settings import PlanSettings
from planner.terrain import EDGE_MARGIN
from planner.transcription import Transcription

Row = tuple[str, ca.SX, float, float]


@dataclass(frozen=True)
class IntervalSymbols:
    """One interval's local variables (SX) and what its rows need to know."""

    qk: ca.SX
    vk: ca.SX
    qk1: ca.SX
    vk1: ca.SX
    u: ca.SX            # nj, torque / tau_max
    fn: ca.SX           # nc, normal force, body weights
    beta: ca.SX         # K x nc friction along each direction, body weights
    gamma: ca.SX        # nc sliding-speed slack, m/s
    h: ca.SX            # step scale: dt = h hm
    eps: ca.SX          # the complementarity relaxation, body-weight metres
    extra: ca.SX        # the transcription's extra variables (stage accelerations)
    settings: PlanSettings
    dyn: Dynamics
    trans: Transcription
    mg: float
    length: float
    tau_max: np.ndarray
    dirs: np.ndarray    # K x 2 unit tangential directions
    inv_row: np.ndarray  # 1 / dynamics row scale, nq
    band: tuple[float, float] = (-np.inf, np.inf)   # the base's height above the terrain under it, m

    @property
    def dt(self):
        return self.h * self.settings.hm

    @property
    def acc_scale(self) -> float:
        """Accelerations per unit of the extra variables: g / L."""
        return 9.81 / self.length

    def world_force(self) -> ca.SX:
        """3 x nc contact forces in N (the sagittal model has no y component): on flat ground the
        normal force along z and friction in x-y; on a terrain along its normal and tangents at each
        contact's position at node k+1 (``terrain_frame``)."""
        nc = self.fn.shape[0]
        ft = ca.mtimes(ca.DM(self.dirs).T, self.beta)          # 2 x nc
        y = ft[1, :] if self.settings.mode == "3d" else ca.DM.zeros(1, nc)
        if self.settings.terrain.is_flat:
            return ca.vertcat(ft[0, :], y, self.fn.T) * self.mg
        n, t1, t2 = self.terrain_frame()
        return (n * ca.repmat(self.fn.T, 3, 1) + t1 * ca.repmat(ft[0, :], 3, 1) + t2 * ca.repmat(y, 3, 1)) * self.mg

    def terrain_frame(self) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(n, t1, t2) each 3 x nc: the terrain's unit normal and tangents under each contact at node k+1
        (sagittal: the normal in the x-z plane)."""
        P = self.dyn.contact_pos(self.qk1)
        return tuple(ca.vertcat(*c) for c in self.settings.terrain.frame(P[0, :], P[1, :], self.settings.mode))

    def stages(self):
        return self.trans.stages(self.qk, self.vk, self.qk1, self.vk1, self.extra, self.dt, self.acc_scale)


def integration_rows(x: IntervalSymbols) -> list[Row]:
    """Node k+1 from node k by the transcription's quadrature, and its lifted stage states."""
    return [("integration", x.trans.integration(x.qk, x.vk, x.qk1, x.vk1, x.extra, x.dt, x.acc_scale), 0.0, 0.0),
            ("integration", x.trans.internal(x.qk, x.vk, x.extra, x.dt, x.acc_scale), 0.0, 0.0)]


def dynamics_rows(x: IntervalSymbols) -> list[Row]:
    """Equations of motion in inverse-dynamics form at every stage, with the interval's torque and force:
    M(q) qdd + h(q, qd) + D qd - S tau - J(q)^T F = 0, scaled by 1 / (m g) or 1 / (m g L)."""
    tau = ca.DM(x.tau_max) * x.u
    F = x.world_force()
    inv = ca.DM(x.inv_row)
    return [("dynamics", inv * x.dyn.id_residual(st.q, st.v, st.a, tau, F), 0.0, 0.0) for st in x.stages()]


def clearance_rows(x: IntervalSymbols) -> list[Row]:
    """No joint and not the base's centre of mass below the ground (the terrain's surface) at node k+1 (with the contacts above
    it too, no limb segment is)."""
    return [("clearance", x.settings.terrain.gap(x.dyn.clearance_points(x.qk1)).T, 0.0, np.inf)]


EDGE_SAMPLES_MAX = 16     # points per limb segment kept clear of stair edges


def segment_samples(length: float, terrain) -> tuple[np.ndarray, object]:
    """(fractions along a segment of ``length`` m, the surface its points there must stay above) on a
    terrain with edges (stairs): n - 1 evenly spaced interior points (n = length / the terrain's edge
    spacing, 2 to EDGE_SAMPLES_MAX) and one 3 x the edge rounding from each end, above the terrain's
    envelope whose full height reaches the points' spacing + 3 x the edge rounding before each edge.
    So no straight segment between two neighbouring points passes under a stair's corner, and a piece
    between an end (a joint or a contact, kept above the terrain itself) and its nearest point passes
    under it by at most that piece's length, 3 x the edge rounding."""
    n = int(min(EDGE_SAMPLES_MAX, max(2, math.ceil(length / terrain.edge_spacing()))))
    near = min(3.0 * terrain.edge, 0.5 * length / n) / length
    fr = np.concatenate([[near], np.arange(1, n) / n, [1.0 - near]])
    return fr, terrain.envelope(2.0 * (length / n + 3.0 * terrain.edge))


def edge_clearance_points(dyn: Dynamics, terrain, q) -> list[tuple[object, object]]:
    """(3 x n points, surface) along every limb segment at q (``segment_samples``) on a terrain with
    edges; [] on other terrains."""
    if not terrain.has_edges or not dyn.segments:
        return []
    P, R = dyn.body_pos(q), dyn.body_rot(q)
    out = []
    for b, end in dyn.segments:
        e = np.asarray(end, dtype=float)
        fr, env = segment_samples(float(np.linalg.norm(e)), terrain)
        pts = ca.repmat(P[:, b], 1, len(fr)) + ca.mtimes(R[:, 3 * b:3 * b + 3], ca.DM(np.outer(e, fr)))
        out.append((pts, env))
    return out


def edge_gap(p, terrain, env, margin: float = EDGE_MARGIN):
    """How far points p (3 x n) clear a terrain's edges (m, >= 0 clear): their height above the
    envelope ``env`` less ``margin`` x (the envelope's height above the terrain) / the rise, so a
    point near an edge (where the envelope stands a full rise above the surface) clears the corner by
    ``margin`` rises, and one over a tread away from edges only has to stand on it."""
    ge = env.gap(p)
    return (1.0 + margin) * ge - margin * terrain.gap(p)


def edge_clearance_rows(x: IntervalSymbols) -> list[Row]:
    """On stairs, points along every limb segment clear of the stairs' edges (``edge_clearance_points``,
    ``edge_gap``) at node k+1: the joints and contacts above the surface do not keep a shin from cutting
    a stair's corner between a knee over one tread and a foot on the next."""
    if not x.settings.edge_clearance:
        return []
    t = x.settings.terrain
    return [("edge_clearance", edge_gap(p, t, env).T, 0.0, np.inf) for p, env in edge_clearance_points(x.dyn, t, x.qk1)]


def contact_rows(x: IntervalSymbols) -> list[Row]:
    """Contacts above the ground at node k+1 and at every interior stage; a contact carries normal force
    only when it touches the ground at node k+1: z F_z <= eps (relaxed complementarity), and with
    ``stage_contact`` at every interior stage too, so a step's force acts only while its contact is on
    the ground throughout (as in physics: no force while a foot is still falling onto the ground). On
    stairs (``edge_clearance``) contacts also clear a ridge along each edge (``Terrain.landing_gap``),
    so they swing over a corner with a margin and stand on treads, not on edges."""
    if not x.fn.shape[0]:
        return []
    t = x.settings.terrain
    gap = t.gap                            # height above the terrain (flat: z)
    ridges = x.settings.edge_clearance and t.has_edges

    def above(p, z):                       # the contacts' lower bound: z itself, or above the ridges
        return t.landing_gap(p).T if ridges else z

    p1 = x.dyn.contact_pos(x.qk1)
    z = gap(p1).T
    f = x.settings.hover_load(x.fn, ca.sum1(x.beta).T)       # sum_d beta_d >= |F_t|
    rows: list[Row] = [("height", above(p1, z), 0.0, np.inf), ("complementarity", z * f - x.eps, -np.inf, 0.0)]
    if x.settings.contact_at_start:
        z0 = gap(x.dyn.contact_pos(x.qk)).T
        rows.append(("complementarity", z0 * f - x.eps, -np.inf, 0.0))
    for st in x.stages():
        if 0.0 < st.c < 1.0:
            ps = x.dyn.contact_pos(st.q)
            zs = gap(ps).T
            rows.append(("height", above(ps, zs), 0.0, np.inf))
            if x.settings.stage_contact:
                rows.append(("complementarity", zs * x.fn - x.eps, -np.inf, 0.0))
    return rows


def friction_rows(x: IntervalSymbols) -> list[Row]:
    """Polyhedral friction cone with sliding complementarity (Posa et al. 2014, Stewart-Trinkle):

    cone mu F_z - sum_d beta_d >= 0 with (cone) gamma <= eps; slide gamma + d . v_t >= 0 with
    beta_d (gamma + d . v_t) <= eps, v_t the contact's slip over the step from its positions at the two
    nodes. So a loaded contact that slides has its force on the cone's boundary, against the slip.
    On a terrain the cone's axis is its normal and v_t the slip in its tangent plane.
    ``no_slide``: also F_z gamma <= eps, so a loaded contact sticks."""
    nc = x.fn.shape[0]
    if not nc:
        return []
    s, D = x.settings, ca.DM(x.dirs)
    K = x.dirs.shape[0]
    vel = (x.dyn.contact_pos(x.qk1) - x.dyn.contact_pos(x.qk)) / x.dt
    if s.terrain.is_flat:
        vt = vel[0:2, :] if s.mode == "3d" else ca.vertcat(vel[0, :], ca.DM.zeros(1, nc))
    else:   # the slip in the terrain's tangent plane under each contact
        _, t1, t2 = x.terrain_frame()
        s1 = ca.sum1(vel * t1)
        vt = ca.vertcat(s1, ca.sum1(vel * t2)) if s.mode == "3d" else ca.vertcat(s1, ca.DM.zeros(1, nc))
    cone = s.mu * x.fn - ca.sum1(x.beta).T
    slide = ca.repmat(x.gamma.T, K, 1) + ca.mtimes(D, vt)     # K x nc
    if s.mode == "3d" and s.slip_rows == "dissipation":
        # one row per contact: cone gamma + sum_d beta_d slide_d = mu F_z gamma + v_t . F_t <= eps. Its
        # terms are all >= 0 (rows cone, slide), so each is <= eps as with K + 1 rows, but the sum is
        # what the stick-slip residual measures: (cos(pi/K) mu F_z - |F_t|) |v_t| <= mu F_z gamma + v_t . F_t
        # (gamma >= cos(pi/K) |v_t| by the slide rows). With K + 1 rows of eps each the sum could reach
        # (K + 1) eps, 5.5x the residual's tolerance at eps's stop level, and 3d plans missed it
        ft = ca.mtimes(D.T, x.beta)                                      # 2 x nc, body weights
        gap = s.mu * x.fn.T * x.gamma.T + ca.sum1(vt * ft)
        return [("cone", cone, 0.0, np.inf), ("slide", slide, 0.0, np.inf),
                ("complementarity", gap.T - x.eps, -np.inf, 0.0)] + (
            [("complementarity", x.fn * x.gamma - x.eps, -np.inf, 0.0)] if s.no_slide else [])
    rows: list[Row] = [("cone", cone, 0.0, np.inf), ("complementarity", cone * x.gamma - x.eps, -np.inf, 0.0),
                       ("slide", slide, 0.0, np.inf), ("complementarity", x.beta * slide - x.eps, -np.inf, 0.0)]
    if s.no_slide:
        rows.append(("complementarity", x.fn * x.gamma - x.eps, -np.inf, 0.0))
    return rows


def actuator_rows(x: IntervalSymbols) -> list[Row]:
    """Drives' torque-speed lines (``settings.torque_speed``): |tau + slope qd| <= effort_fraction x
    tau_max on each listed joint, at both nodes and every stage of the step (the torque is held over
    the step, the rate is not). With slope = stall torque / no-load speed this is a DC motor's line at
    full voltage, moved in to pass through the planned box's corners, so the plan keeps the same share
    of headroom at speed as at stall. Rows in units of tau_max (of u)."""
    s = x.settings
    if not s.torque_speed:
        return []
    names = x.dyn.layout.joint_names
    nb = x.dyn.layout.n_base
    cols, ks = [], []
    for name, slope in s.torque_speed:
        if name in names and slope > 0:
            i = names.index(name)
            cols.append(i)
            ks.append(float(slope) / float(x.tau_max[i]))
    if not cols:
        return []
    k = ca.DM(ks)
    u = ca.vertcat(*[x.u[i] for i in cols])
    vs = [x.vk, x.vk1] + [st.v for st in x.stages() if 0.0 < st.c < 1.0]
    ef = s.effort_fraction
    return [("torque_speed", u + k * ca.vertcat(*[v[nb + i] for i in cols]), -ef, ef) for v in vs]


def swing_rows(x: IntervalSymbols) -> list[Row]:
    """A foot that moves along the ground over a step leaves or meets it at an angle: the heights above
    the terrain at the step's two nodes sum to at least ``swing_clearance`` x the contact's tangential
    travel over the step, gap_k + gap_k+1 >= alpha (sqrt(|dp_t|^2 + d^2) - d), d = 1e-3 L smoothing the
    norm at rest. A stance foot does not travel (no_slide), so the row is idle there; a foot that skims
    forward a fraction of a millimetre over the ground, which a replay's few millimetres of tracking
    error turn into a stubbed toe, must lift first. alpha = 0.5 is a 27 degree lift-off and touch-down."""
    a = x.settings.swing_clearance
    if not a or not x.fn.shape[0]:
        return []
    t = x.settings.terrain
    p0, p1 = x.dyn.contact_pos(x.qk), x.dyn.contact_pos(x.qk1)
    d = p1 - p0
    if t.is_flat:
        dt2 = ca.sum1(d[0:2, :] ** 2) if x.settings.mode == "3d" else d[0, :] ** 2
    else:   # the travel in the terrain's tangent plane under each contact
        n, _, _ = x.terrain_frame()
        dn = ca.sum1(d * n)
        dt2 = ca.sum1(d ** 2) - dn ** 2
    delta = 1e-3 * x.length
    travel = ca.sqrt(dt2 + delta ** 2) - delta
    return [("swing", (t.gap(p0) + t.gap(p1) - a * travel).T, 0.0, np.inf)]


def band_rows(x: IntervalSymbols) -> list[Row]:
    """On a terrain, the base's height band rides on the ground under it: at node k+1, base_z - h(base_x,
    base_y) within ``band`` (the start's height above the terrain +- height_band). The variables' own
    bounds on base_z are widened by the route's whole rise and fall, so without this row a base at the
    top of a slope could sink to the slope itself (the Canine's 4 m up 10 degrees ended lying on it, its
    knees on the surface; bench/NOTES.md, eighteenth session)."""
    if x.settings.terrain.is_flat:
        return []
    names = list(x.dyn.layout.q_names)
    y = x.qk1[names.index("base_y")] if "base_y" in names else 0.0
    p = ca.vertcat(x.qk1[names.index("base_x")], y, x.qk1[names.index("base_z")])
    return [("band", x.settings.terrain.gap(p), x.band[0], x.band[1])]


INTERVAL_FAMILIES = (integration_rows, dynamics_rows, band_rows, clearance_rows, edge_clearance_rows, contact_rows, swing_rows, friction_rows, actuator_rows)


def periodic_rows(Q, QD, T, q_names, speed: float, turn_rate: float = 0.0, grade: float = 0.0) -> list[Row]:
    """A loopable cycle: the last node equals the first, except base x, which advances by speed x T
    (and on a slope of ``grade`` dz/dx, base z, which climbs grade x speed x T with it).

    With ``turn_rate`` w (rad/s, 3d): the last node is the first rotated about z by w T and moved along
    the arc of radius speed / w that the start heading begins: x and y advance by (speed / w) (sin(w T),
    1 - cos(w T)) in the start's frame (yaw 0 at the start), yaw by w T, the base's horizontal velocity
    turns with it; every other coordinate and rate (z, roll, pitch, their ZYX Euler rates, joints) repeats."""
    N = Q.shape[0] - 1
    rows: list[Row] = []
    if turn_rate == 0.0:
        shift = {"base_x": speed * T, "base_z": grade * speed * T}
        for i, n in enumerate(q_names):
            rows.append(("periodic", Q[N, i] - Q[0, i] - shift.get(n, 0), 0.0, 0.0))
        rows.append(("periodic", (QD[N, :] - QD[0, :]).T, 0.0, 0.0))
        return rows
    ix, iy, iw = (list(q_names).index(n) for n in ("base_x", "base_y", "base_yaw"))
    a = turn_rate * T
    r = speed / turn_rate
    c, s_ = ca.cos(a), ca.sin(a)
    # start heading: the base's yaw at node 0 (held at 0 by the bounds), written generally
    c0, s0 = ca.cos(Q[0, iw]), ca.sin(Q[0, iw])
    dx, dy = r * s_, r * (1 - c)
    shift = {ix: c0 * dx - s0 * dy, iy: s0 * dx + c0 * dy, iw: a}
    for i in range(len(q_names)):
        rows.append(("periodic", Q[N, i] - Q[0, i] - shift.get(i, 0), 0.0, 0.0))
    vx, vy = QD[0, ix], QD[0, iy]
    for i in range(len(q_names)):
        if i == ix:
            rows.append(("periodic", QD[N, i] - (c * vx - s_ * vy), 0.0, 0.0))
        elif i == iy:
            rows.append(("periodic", QD[N, i] - (s_ * vx + c * vy), 0.0, 0.0))
        else:
            rows.append(("periodic", QD[N, i] - QD[0, i], 0.0, 0.0))
    return rows


def symmetric_rows(Q, QD, H, FN, T, q_names, mirror, speed: float, grade: float = 0.0) -> list[Row]:
    """A mirror-symmetric cycle: node k + N/2 is node k mirrored across the base's x-z plane (left and
    right swapped, ``mirror`` a planner.symmetry.CoordinateMirror) and moved on by half the stride (base x
    by speed x T / 2, on a slope of ``grade`` base z with it), for k = 0..N/2; step k + N/2 is as long as
    step k and contact c carries there what its twin carried at step k. At k = N/2 the rows give the
    loop (node N is node 0 moved by the stride), so they replace ``periodic_rows``; a joint without a twin
    (sign 0: it carries no contact) only loops. Animals' and robots' walks, trots and paces have this
    symmetry; without it the default cycles limped (the Humanoid's duty factors 0.15 and 0.45)."""
    N = Q.shape[0] - 1
    half = N // 2
    names = list(q_names)
    shift = {names.index("base_x"): speed, names.index("base_z"): grade * speed}
    rows: list[Row] = []
    for k in range(half + 1):
        for i in range(len(names)):
            if mirror.sign[i] == 0.0:
                continue
            t = int(mirror.twin[i])
            rows.append(("symmetric", Q[k + half, i] - mirror.sign[i] * Q[k, t] - shift.get(i, 0.0) * T / 2, 0.0, 0.0))
            rows.append(("symmetric", QD[k + half, i] - mirror.sign[i] * QD[k, t], 0.0, 0.0))
    for i in range(len(names)):
        if mirror.sign[i] == 0.0:
            rows += [("periodic", Q[N, i] - Q[0, i], 0.0, 0.0), ("periodic", QD[N, i] - QD[0, i], 0.0, 0.0)]
    rows.append(("symmetric", H[half:] - H[:half], 0.0, 0.0))
    if FN.shape[1]:
        rows.append(("symmetric", ca.vec(FN[half:, :] - FN[:half, list(mirror.contact)]), 0.0, 0.0))
    return rows


def loading_rate_rows(FN, H, hm: float, rate: float, cyclic: bool) -> list[Row]:
    """Each contact's normal force changes by at most ``rate`` body weights per second between steps:
    |fn[k+1] - fn[k]| <= rate hm (h[k] + h[k+1]) / 2 (linear rows). Feet load and unload over
    several steps, as animals' do, so a foot that touches down a little late misses little force."""
    N = FN.shape[0]
    pairs = [(k, k + 1) for k in range(N - 1)] + ([(N - 1, 0)] if cyclic else [])
    rows: list[Row] = []
    for a, b in pairs:
        allow = rate * hm * 0.5 * (H[a] + H[b])
        d = FN[b, :] - FN[a, :]
        rows += [("loading_rate", (d - allow).T, -np.inf, 0.0), ("loading_rate", (-d - allow).T, -np.inf, 0.0)]
    return rows


def standing_start_rows(FN) -> list[Row]:
    """A reach starts standing: its first step's contacts carry at least the body weight between them
    (sum fn[0] >= 1), not a free fall from the initial pose, which a body whose feet are on the ground
    (MuJoCo's, a robot's) does not make."""
    return [("standing_start", ca.sum2(FN[0, :]), 1.0, np.inf)]


def load_share_rows(FN, H, share: float) -> list[Row]:
    """A plan uses every contact: averaged over its time (a cycle's period), each contact's normal force is at least
    ``share`` of an equal split of the body weight, sum_k h_k (fn[k, c] - share / nc) >= 0 (fn in body
    weights). On flat ground a loop's normal forces average one body weight in all (a reach's nearly,
    starting and ending at rest or level), so share 1 is an even split and 0.5 lets a contact carry
    half its equal part. Without it the default cycles limped
    or left feet unused (the Giraffe's and the Canine's uphill cycle with a hind foot never loaded)."""
    nc = FN.shape[1]
    return [("load_share", ca.mtimes(H.T, FN - share / nc).T, 0.0, np.inf)]


def landed_end_rows(Q, QD, FN, q_names, terrain) -> list[Row]:
    """A reach ends on its feet: the last step's contacts carry at least the body weight and the base's
    height above the ground is not falling at the last node. Without it every 8 m sprint ended with a
    leap of 0.16-0.56 s to the finish, the base at the bottom of its height band falling at 2.5-3.4 m/s
    (bench/NOTES.md, eighth session)."""
    N = Q.shape[0] - 1
    names = list(q_names)
    ix, iz = names.index("base_x"), names.index("base_z")
    iy = names.index("base_y") if "base_y" in names else None
    zero = ca.SX(0)
    p = ca.vertcat(Q[N, ix], Q[N, iy] if iy is not None else zero, Q[N, iz])
    v = ca.vertcat(QD[N, ix], QD[N, iy] if iy is not None else zero, QD[N, iz])
    ps = ca.SX.sym("p", 3)
    grad = ca.Function("grad", [ps], [ca.jacobian(terrain.gap(ps), ps)])
    rate = ca.mtimes(grad(p), v)
    return [("landed_end", ca.sum2(FN[N - 1, :]), 1.0, np.inf), ("landed_end", rate, 0.0, np.inf)]
