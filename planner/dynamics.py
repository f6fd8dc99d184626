"""Floating-base rigid-body dynamics of any Morphology as CasADi functions (Featherstone's RNEA).

No symbolic Lagrangian: the inverse dynamics are built by the recursive Newton-Euler algorithm on
CasADi SX symbols in O(bodies) operations, the mass matrix as the (exact) Jacobian of the inverse
dynamics with respect to the accelerations, contact Jacobians by differentiating the forward
kinematics. Building a 13-body character takes milliseconds to a fraction of a second.

Coordinates (``q``; ``qd`` is exactly its time derivative):

- ``3d``: base_x, base_y, base_z (world, m), base_roll, base_pitch, base_yaw (Z-Y-X Euler angles,
  R = Rz(yaw) Ry(pitch) Rx(roll)), then every moving joint. The Euler parameterisation is singular at
  pitch = +-pi/2 (the base standing on its nose or tail); the planner keeps |pitch| below 1.2 rad.
  It was kept over quaternions because q stays minimal and qd = dq/dt, so Euler integration
  q[k+1] = q[k] + h qd needs no manifold step and IPOPT sees no unit-norm constraint.
- ``sagittal``: base_x, base_z, base_pitch, then the joints whose axis is parallel to the world y
  (pitch) axis at the initial pose; all other joints are held at their initial values.

The base is modelled as a chain of massless virtual joints (prismatic x, y, z; revolute z, y, x), so
the same recursive algorithm covers base and limbs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from urdf_io.morphology import Morphology

GRAVITY = 9.81
DYNAMICS_VERSION = "2"


@dataclass(frozen=True)
class Element:
    """One joint of the dynamic chain: fixed transform (R0, p0) from the parent element's frame,
    then a motion about/along ``axis`` driven by ``q[index]``. Held joints have index -1 and a
    fixed ``value``. Inertia (mass kg, com m, inertia kg m^2 about com) is in this element's frame."""

    name: str
    parent: int
    R0: np.ndarray
    p0: np.ndarray
    kind: str  # "revolute" | "prismatic"
    axis: np.ndarray
    index: int
    value: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    body: str  # morphology body name ("" for virtual base elements)


@dataclass(frozen=True)
class Layout:
    """Generalised-coordinate layout of one mode."""

    mode: str
    q_names: tuple[str, ...]
    n_base: int
    joint_names: tuple[str, ...]          # moving joints, in q order
    held: tuple[tuple[str, float], ...]   # joints held still in this mode, at these values

    @property
    def nq(self) -> int:
        return len(self.q_names)

    @property
    def nj(self) -> int:
        return len(self.joint_names)


def _rot(axis, angle):
    """Rodrigues rotation matrix (numpy or casadi angle)."""
    a = np.asarray(axis, dtype=float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    if isinstance(angle, (float, int, np.floating)):
        return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)
    s, c = ca.sin(angle), ca.cos(angle)
    # exploit the common axis-aligned case so SX sees exact zeros
    return ca.DM(np.eye(3)) + s * ca.sparsify(ca.DM(K)) + (1 - c) * ca.sparsify(ca.DM(K @ K))


def sagittal_joints(m: Morphology, tol: float = 1e-6) -> tuple[str, ...]:
    """Joints a sagittal model moves (see ``Morphology.sagittal_joint_names``)."""
    return m.sagittal_joint_names(tol)


def layout(m: Morphology, mode: str) -> Layout:
    if mode == "3d":
        base = ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw")
        moving = m.joint_names
    elif mode == "sagittal":
        base = ("base_x", "base_z", "base_pitch")
        moving = sagittal_joints(m)
    else:
        raise ValueError(f"mode must be 'sagittal' or '3d', not {mode!r}")
    q0 = dict(zip(m.joint_names, m.q0_joints()))
    held = tuple((n, float(q0[n])) for n in m.joint_names if n not in moving)
    return Layout(mode, base + tuple(moving), len(base), tuple(moving), held)


def elements(m: Morphology, lay: Layout) -> list[Element]:
    z3, e3 = np.zeros(3), np.eye(3)
    X, Y, Z = np.eye(3)
    els: list[Element] = []

    def virt(name, kind, axis, idx):
        els.append(Element(name, len(els) - 1, e3, z3, kind, axis, idx, 0.0, 0.0, z3, np.zeros((3, 3)), ""))

    qi = {n: i for i, n in enumerate(lay.q_names)}
    if lay.mode == "3d":
        for n, ax in (("base_x", X), ("base_y", Y), ("base_z", Z)):
            virt(n, "prismatic", ax, qi[n])
        for n, ax in (("base_yaw", Z), ("base_pitch", Y), ("base_roll", X)):
            virt(n, "revolute", ax, qi[n])
    else:
        for n, ax in (("base_x", X), ("base_z", Z)):
            virt(n, "prismatic", ax, qi[n])
        virt("base_pitch", "revolute", Y, qi["base_pitch"])
    # the base body rides on the last virtual element
    b = m.base
    last = els[-1]
    els[-1] = Element(last.name, last.parent, e3, z3, last.kind, last.axis, last.index, 0.0, b.mass,
                      np.asarray(b.com), np.asarray(b.inertia), b.name)
    body_el = {b.name: len(els) - 1}
    held = dict(lay.held)
    bodies = {bb.name: bb for bb in m.bodies}
    for j in m.joints:
        bb = bodies[j.child]
        kind = "prismatic" if j.type == "prismatic" else "revolute"
        els.append(Element(j.name, body_el[j.parent], np.asarray(j.origin_rot), np.asarray(j.origin_pos), kind,
                           np.asarray(j.axis), qi.get(j.name, -1), held.get(j.name, 0.0), bb.mass,
                           np.asarray(bb.com), np.asarray(bb.inertia), bb.name))
        body_el[j.child] = len(els) - 1
    return els


def _skew(v):
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


class _Kinematics:
    """Forward kinematics of the chain on symbols q: world rotation and position of each element."""

    def __init__(self, els: list[Element], q):
        self.R, self.p, self.Rrel, self.prel = [], [], [], []
        for e in els:
            qj = q[e.index] if e.index >= 0 else e.value
            if e.kind == "revolute":
                Rj = ca.mtimes(ca.DM(e.R0), _rot(e.axis, qj)) if e.index >= 0 else ca.DM(e.R0 @ _rot(e.axis, float(qj)))
                pj = ca.DM(e.p0)
            else:
                Rj = ca.DM(e.R0)
                pj = ca.DM(e.p0) + ca.DM(e.R0 @ e.axis) * qj
            self.Rrel.append(Rj)
            self.prel.append(pj)
            if e.parent < 0:
                self.R.append(Rj)
                self.p.append(pj)
            else:
                Rp, pp = self.R[e.parent], self.p[e.parent]
                self.R.append(ca.mtimes(Rp, Rj))
                self.p.append(pp + ca.mtimes(Rp, pj))


def rnea(els: list[Element], q, qd, qdd, gravity: float = GRAVITY):
    """Inverse dynamics (generalised forces, nq) by recursive Newton-Euler in element frames."""
    kin = _Kinematics(els, q)
    n = len(els)
    w, v, dw, dv, f, nm = [None] * n, [None] * n, [None] * n, [None] * n, [None] * n, [None] * n
    nq = q.shape[0]
    for i, e in enumerate(els):
        E = kin.Rrel[i].T            # parent coords -> this element's coords
        r = kin.prel[i]              # this origin in parent coords
        if e.parent < 0:
            wp, vp, dwp, dvp = ca.DM.zeros(3), ca.DM.zeros(3), ca.DM.zeros(3), ca.DM([0, 0, gravity])
        else:
            wp, vp, dwp, dvp = w[e.parent], v[e.parent], dw[e.parent], dv[e.parent]
        # spatial transform of velocity: omega' = E w ; v' = E (v + w x r)
        wi = ca.mtimes(E, wp)
        vi = ca.mtimes(E, vp + ca.cross(wp, r))
        dwi = ca.mtimes(E, dwp)
        dvi = ca.mtimes(E, dvp + ca.cross(dwp, r))
        if e.index >= 0:
            s = ca.DM(e.axis)
            qdi, qddi = qd[e.index], qdd[e.index]
            if e.kind == "revolute":
                # a = X a_p + S qdd + v x S qd  (spatial cross product)
                dwi = dwi + s * qddi + ca.cross(wi, s * qdi)
                dvi = dvi + ca.cross(vi, s * qdi)
                wi = wi + s * qdi
            else:
                dvi = dvi + s * qddi + ca.cross(wi, s * qdi)
                vi = vi + s * qdi
        w[i], v[i], dw[i], dv[i] = wi, vi, dwi, dvi
        # body force about this origin: f = I a + v x* I v
        if e.mass > 0:
            m_, c = e.mass, ca.DM(e.com)
            Ic = ca.DM(e.inertia)
            # linear momentum and angular momentum about the origin
            hl = m_ * (vi + ca.cross(wi, c))
            ha = ca.mtimes(Ic, wi) + m_ * ca.cross(c, vi + ca.cross(wi, c))
            # I a (spatial inertia times spatial acceleration at origin)
            al = dvi + ca.cross(dwi, c)
            fl = m_ * al
            fa = ca.mtimes(Ic, dwi) + m_ * ca.cross(c, al)
            # v x* h
            fl = fl + ca.cross(wi, hl)
            fa = fa + ca.cross(wi, ha) + ca.cross(vi, hl)
        else:
            fl, fa = ca.DM.zeros(3), ca.DM.zeros(3)
        f[i], nm[i] = fl, fa
    tau = [0] * nq
    for i in range(n - 1, -1, -1):
        e = els[i]
        if e.index >= 0:
            s = ca.DM(e.axis)
            tau[e.index] = ca.dot(s, nm[i]) if e.kind == "revolute" else ca.dot(s, f[i])
        if e.parent >= 0:
            R, r = kin.Rrel[i], kin.prel[i]
            fl_p = ca.mtimes(R, f[i])
            f[e.parent] = f[e.parent] + fl_p
            nm[e.parent] = nm[e.parent] + ca.mtimes(R, nm[i]) + ca.cross(r, fl_p)
    return ca.vertcat(*tau), kin


@dataclass(frozen=True)
class Dynamics:
    """CasADi functions of one morphology in one mode (all numeric in SI, world frame z up).

    - ``id_residual(q, qd, qdd, tau, F) -> r`` (nq): M qdd + h + D qd + K (q - q_s) - S tau - sum_c J_c^T F[:, c]
      with ``tau`` (nj) joint torques and ``F`` (3, nc) world contact forces; M includes each joint's
      armature (a drive's reflected rotor inertia) on its diagonal; K, q_s the joints' springs.
    - ``mass_matrix(q)``, ``bias(q, qd)`` (Coriolis, centrifugal, gravity; no damping),
    - ``contact_pos(q) -> (3, nc)``, ``contact_vel(q, qd) -> (3, nc)``, ``contact_jac(q) -> (3 nc, nq)``
      (rows x0, y0, z0, x1, ...), ``body_pos(q) -> (3, nb)`` body frame origins,
    - ``clearance_points(q) -> (3, nb)``: the base's centre of mass, then every joint (body origins),
    - ``segments``: every limb segment as (body index, end point in the body frame), from
      ``Morphology.limb_segments`` (a segment runs from the body's origin to its end),
    - ``forward(q, qd, tau, F) -> qdd``, ``energy(q, qd) -> (kinetic, potential)``, ``com(q) -> (3,)``.
    """

    layout: Layout
    key: str
    body_names: tuple[str, ...]
    contact_names: tuple[str, ...]
    damping: np.ndarray
    sliders: tuple[str, ...]        # prismatic joints among the coordinates (force rows, not torque rows)
    id_residual: ca.Function
    mass_matrix: ca.Function
    bias: ca.Function
    contact_pos: ca.Function
    contact_vel: ca.Function
    contact_jac: ca.Function
    body_pos: ca.Function
    body_rot: ca.Function
    clearance_points: ca.Function
    forward: ca.Function
    energy: ca.Function
    com: ca.Function
    build_seconds: float = 0.0
    from_cache: bool = False
    segments: tuple[tuple[int, tuple[float, float, float]], ...] = ()   # limb segments: body index, end (m)

    FUNCS = ("id_residual", "mass_matrix", "bias", "contact_pos", "contact_vel", "contact_jac", "body_pos",
             "clearance_points",
             "body_rot", "forward", "energy", "com")


def build_dynamics(m: Morphology, mode: str = "sagittal") -> Dynamics:
    import time

    t0 = time.perf_counter()
    lay = layout(m, mode)
    els = elements(m, lay)
    nq, nj, nc = lay.nq, lay.nj, len(m.contacts)
    q, qd, qdd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("qdd", nq)
    tau = ca.SX.sym("tau", nj)
    F = ca.SX.sym("F", 3, nc)
    ID, kin = rnea(els, q, qd, qdd)
    arm = _armature(m, lay)
    if np.any(arm):                    # drives' reflected rotor inertia: on the mass matrix's diagonal
        ID = ID + ca.DM(arm) * qdd
    el_of_body = {e.body: i for i, e in enumerate(els) if e.body}
    cpos = [kin.p[el_of_body[c.body]] + ca.mtimes(kin.R[el_of_body[c.body]], ca.DM(c.point)) for c in m.contacts]
    cpos_m = ca.horzcat(*cpos) if cpos else ca.SX(3, 0)
    cvec = ca.vertcat(*cpos) if cpos else ca.SX(0, 1)
    J = ca.jacobian(cvec, q) if cpos else ca.SX(0, nq)
    cvel = ca.reshape(ca.mtimes(J, qd), 3, nc) if cpos else ca.SX(3, 0)
    # damping and actuation
    damp = _damping(m, lay)
    S = np.zeros((nq, nj))
    for k in range(nj):
        S[lay.n_base + k, k] = 1.0
    gen_f = ca.mtimes(J.T, ca.reshape(F, 3 * nc, 1)) if nc else ca.SX.zeros(nq)
    resid = ID + ca.DM(damp) * qd - ca.mtimes(ca.DM(S), tau) - gen_f
    stiff, ref = _springs(m, lay)
    if np.any(stiff):                  # joint springs: -K (q - q_s) on the joint, as damping is -D qd
        resid = resid + ca.DM(stiff) * (q - ca.DM(ref))
    Mq = ca.jacobian(ID, qdd)
    h = ca.substitute(ID, qdd, ca.SX.zeros(nq))
    body_names = tuple(b.name for b in m.bodies)
    bpos = ca.horzcat(*[kin.p[el_of_body[b]] for b in body_names])
    brot = ca.horzcat(*[kin.R[el_of_body[b]] for b in body_names])  # 3 x 3nb
    # points that must stay above the ground: the base's centre of mass (its frame origin may be a
    # virtual one such as base_footprint) and every joint (the frame origins of the other bodies)
    ib = el_of_body[body_names[0]]
    cpts = [kin.p[ib] + ca.mtimes(kin.R[ib], ca.DM(m.bodies[0].com))] + [kin.p[el_of_body[b]] for b in body_names[1:]]
    cpts = ca.horzcat(*cpts)
    # energy and centre of mass
    ke, pe, msum, mc = 0, 0, 0.0, ca.SX.zeros(3)
    # kinetic energy from the mass matrix is exact for our coordinates
    ke = 0.5 * ca.mtimes([qd.T, Mq, qd])
    for i, e in enumerate(els):
        if e.mass > 0:
            cw = kin.p[i] + ca.mtimes(kin.R[i], ca.DM(e.com))
            pe = pe + e.mass * GRAVITY * cw[2]
            mc = mc + e.mass * cw
            msum += e.mass
    f = {}
    f["id_residual"] = ca.Function("id_residual", [q, qd, qdd, tau, F], [resid], ["q", "qd", "qdd", "tau", "F"], ["r"])
    f["mass_matrix"] = ca.Function("mass_matrix", [q], [Mq], ["q"], ["M"])
    f["bias"] = ca.Function("bias", [q, qd], [h], ["q", "qd"], ["h"])
    f["contact_pos"] = ca.Function("contact_pos", [q], [cpos_m], ["q"], ["p"])
    f["contact_vel"] = ca.Function("contact_vel", [q, qd], [cvel], ["q", "qd"], ["v"])
    f["contact_jac"] = ca.Function("contact_jac", [q], [J], ["q"], ["J"])
    f["body_pos"] = ca.Function("body_pos", [q], [bpos], ["q"], ["p"])
    f["body_rot"] = ca.Function("body_rot", [q], [brot], ["q"], ["R"])
    f["clearance_points"] = ca.Function("clearance_points", [q], [cpts], ["q"], ["p"])
    f["energy"] = ca.Function("energy", [q, qd], [ke, pe], ["q", "qd"], ["kinetic", "potential"])
    f["com"] = ca.Function("com", [q], [mc / msum], ["q"], ["c"])
    # forward dynamics: an MX function around the SX pieces, with a numeric linear solve
    qm, qdm, taum, Fm = ca.MX.sym("q", nq), ca.MX.sym("qd", nq), ca.MX.sym("tau", nj), ca.MX.sym("F", 3, nc)
    rhs = -f["id_residual"](qm, qdm, ca.MX.zeros(nq), taum, Fm)
    qdd_m = ca.solve(f["mass_matrix"](qm), rhs)
    f["forward"] = ca.Function("forward", [qm, qdm, taum, Fm], [qdd_m], ["q", "qd", "tau", "F"], ["qdd"])
    return Dynamics(layout=lay, key=f"{m.dynamics_key()}-{mode}-{_held_key(lay)}-v{DYNAMICS_VERSION}",
                    body_names=body_names, contact_names=tuple(c.name for c in m.contacts), damping=damp,
                    sliders=_sliders(m, lay), segments=_segments(m),
                    build_seconds=time.perf_counter() - t0, **f)


def _armature(m: Morphology, lay: Layout) -> np.ndarray:
    """Armature (kg m^2, kg) of each coordinate; zero on the base."""
    jmap = {j.name: j for j in m.joints}
    return np.array([0.0] * lay.n_base + [jmap[n].armature for n in lay.joint_names])


def _damping(m: Morphology, lay: Layout) -> np.ndarray:
    """Viscous damping (N m s/rad, N s/m) of each coordinate; zero on the base."""
    jmap = {j.name: j for j in m.joints}
    return np.array([0.0] * lay.n_base + [jmap[n].damping for n in lay.joint_names])


def _springs(m: Morphology, lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Spring stiffness (N m/rad, N/m) and rest position (rad, m) of each coordinate; zero on the base."""
    jmap = {j.name: j for j in m.joints}
    return (np.array([0.0] * lay.n_base + [jmap[n].stiffness for n in lay.joint_names]),
            np.array([0.0] * lay.n_base + [jmap[n].spring_ref for n in lay.joint_names]))


def _sliders(m: Morphology, lay: Layout) -> tuple[str, ...]:
    return tuple(j.name for j in m.joints if j.type == "prismatic" and j.name in lay.joint_names)


def _segments(m: Morphology) -> tuple[tuple[int, tuple[float, float, float]], ...]:
    idx = {n: i for i, n in enumerate(m.body_names)}
    return tuple((idx[b], tuple(float(v) for v in p)) for b, p, _ in m.limb_segments())


def _held_key(lay: Layout) -> str:
    import hashlib

    return hashlib.sha256(repr(lay.held).encode()).hexdigest()[:8]


def cache_dir() -> Path:
    import os

    root = os.environ.get("GAITFORGE_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "gaitforge")
    return Path(root) / "dynamics"


def get_dynamics(m: Morphology, mode: str = "sagittal", cache: bool = True) -> Dynamics:
    """Build the dynamics, or load them from the cache (keyed by the morphology's content hash)."""
    import time

    lay = layout(m, mode)
    key = f"{m.dynamics_key()}-{mode}-{_held_key(lay)}-v{DYNAMICS_VERSION}"
    folder = cache_dir() / key
    if cache and (folder / "complete").is_file():
        t0 = time.perf_counter()
        try:
            funcs = {n: ca.Function.load(str(folder / f"{n}.casadi")) for n in Dynamics.FUNCS}
            return Dynamics(layout=lay, key=key, body_names=tuple(b.name for b in m.bodies),
                            contact_names=tuple(c.name for c in m.contacts), damping=_damping(m, lay),
                            sliders=_sliders(m, lay), segments=_segments(m),
                            build_seconds=time.perf_counter() - t0, from_cache=True, **funcs)
        except Exception:
            pass  # unreadable cache: rebuild below
    d = build_dynamics(m, mode)
    if cache:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            for n in Dynamics.FUNCS:
                getattr(d, n).save(str(folder / f"{n}.casadi"))
            (folder / "complete").write_text(key)
        except OSError:
            pass  # a read-only cache is not an error
    return d


def base_rotation(q: np.ndarray, lay: Layout) -> np.ndarray:
    """World rotation of the base for numeric q (either mode)."""
    if lay.mode == "3d":
        r, p, y = q[3], q[4], q[5]
        return _rot([0, 0, 1], float(y)) @ _rot([0, 1, 0], float(p)) @ _rot([1, 0, 0], float(r))
    return _rot([0, 1, 0], float(q[2]))


def base_position(q: np.ndarray, lay: Layout) -> np.ndarray:
    return np.array([q[0], q[1], q[2]]) if lay.mode == "3d" else np.array([q[0], 0.0, q[1]])


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0."""
    t = np.trace(R)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        qv = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        qv = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        qv = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        qv = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    qv = np.array(qv)
    return qv if qv[0] >= 0 else -qv
