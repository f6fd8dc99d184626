"""Design variants of a Morphology: pure functions that return a changed copy (SI units).

- ``scale_length``: stretch bodies along their long axis; mass and inertia follow as for a body of the
  same material and cross-section (mass x s, the second moment of mass stretched along that axis).
- ``scale_mass``: multiply bodies' masses and inertias (same shape, denser material).
- ``add_payload``: a point mass at a body's frame origin (its joint; the base's frame origin).
- ``scale_effort``, ``set_joint_limits``: joints' torque (force) and speed limits.

Bodies are named as the Morphology's bodies: a URDF link that a fixed joint merged into its parent is
part of that body and cannot be changed on its own (the error says which body holds it).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from urdf_io.errors import VariantError
from urdf_io.morphology import Body, Morphology, as_mat3, as_vec3


def body_names_for(m: Morphology, links, what: str) -> tuple[str, ...]:
    """The bodies ``links`` name (all bodies when None), checked; ``what`` names the caller in errors."""
    if links is None:
        return m.body_names
    out = []
    for name in links:
        if name in m.body_names:
            out.append(name)
            continue
        holder = next((b.name for b in m.bodies if name in b.links), None)
        if holder is not None:
            raise VariantError(m.source or m.name, what, f"link '{name}' is merged into body '{holder}' by a "
                               f"fixed joint; name the body '{holder}'")
        raise VariantError(m.source or m.name, what, f"'{name}' is not a link of {m.name} "
                           f"(bodies: {', '.join(m.body_names)})")
    return tuple(dict.fromkeys(out))


def joint_names_for(m: Morphology, joints, what: str) -> tuple[str, ...]:
    """The moving joints ``joints`` names (all when None), checked."""
    if joints is None:
        return m.joint_names
    bad = [j for j in joints if j not in m.joint_names]
    if bad:
        raise VariantError(m.source or m.name, what, f"'{bad[0]}' is not a moving joint of {m.name} "
                           f"(joints: {', '.join(m.joint_names)})")
    return tuple(dict.fromkeys(joints))


def _positive(v: float, m: Morphology, what: str, allow_zero: bool = False) -> float:
    v = float(v)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise VariantError(m.source or m.name, what, f"{v!r} must be a {'non-negative' if allow_zero else 'positive'} "
                           "finite number")
    return v


def long_axis(m: Morphology, body: str) -> np.ndarray:
    """Unit vector (sign arbitrary), in the body frame, along which the body is long: the principal axis
    of largest second moment of its end points about its origin (its child joints' origins, its contact
    points and twice its COM), so that a torso with legs at both sides stretches symmetrically; for a
    body whose points all sit at its origin, the axis of its smallest principal inertia."""
    pts = [np.asarray(j.origin_pos) for j in m.joints if j.parent == body]
    pts += [np.asarray(c.point) for c in m.contacts if c.body == body]
    b = m.bodies[m.body_index(body)]
    pts.append(2 * np.asarray(b.com))
    P = np.array(pts, dtype=float)
    S = P.T @ P
    w, v = np.linalg.eigh(S)
    if w[-1] > 1e-18:
        return v[:, -1]
    w, v = np.linalg.eigh(np.asarray(b.inertia))
    return v[:, 0]


def _stretch(p, d: np.ndarray, s: float):
    p = np.asarray(p, dtype=float)
    return p + (s - 1.0) * float(p @ d) * d


def scale_length(m: Morphology, factor: float, links=None) -> Morphology:
    """Each named body (all when None) stretched by ``factor`` along its long axis (``long_axis``): its
    child joints' origins, contact points and COM move out along that axis; its mass is multiplied by
    ``factor`` (same material and cross-section) and its inertia is that of the stretched mass
    distribution: with S = tr(I)/2 1 - I the second moment about the COM and A = 1 + (s - 1) d d^T,
    S' = s A S A and I' = tr(S') 1 - S' (exact for a uniform body; a rod's transverse inertia goes as
    s^3, its axial as s)."""
    s = _positive(factor, m, "scale_length")
    names = body_names_for(m, links, "scale_length")
    if s == 1.0:
        return m
    axes = {b: long_axis(m, b) for b in names}
    bodies = []
    for b in m.bodies:
        if b.name not in axes:
            bodies.append(b)
            continue
        d = axes[b.name]
        A = np.eye(3) + (s - 1.0) * np.outer(d, d)
        inertia = np.asarray(b.inertia)
        S = 0.5 * np.trace(inertia) * np.eye(3) - inertia
        S2 = s * A @ S @ A
        bodies.append(replace(b, mass=b.mass * s, com=as_vec3(_stretch(b.com, d, s)),
                              inertia=as_mat3(np.trace(S2) * np.eye(3) - S2)))
    joints = tuple(replace(j, origin_pos=as_vec3(_stretch(j.origin_pos, axes[j.parent], s))) if j.parent in axes else j
                   for j in m.joints)
    contacts = tuple(replace(c, point=as_vec3(_stretch(c.point, axes[c.body], s))) if c.body in axes else c
                     for c in m.contacts)
    return replace(m, bodies=tuple(bodies), joints=joints, contacts=contacts)


def scale_mass(m: Morphology, factor: float, links=None) -> Morphology:
    """Each named body's (all when None) mass and inertia multiplied by ``factor`` (shape unchanged)."""
    s = _positive(factor, m, "scale_mass")
    names = set(body_names_for(m, links, "scale_mass"))
    if s == 1.0:
        return m
    return replace(m, bodies=tuple(
        replace(b, mass=b.mass * s, inertia=as_mat3(s * np.asarray(b.inertia))) if b.name in names else b
        for b in m.bodies))


def add_payload(m: Morphology, link: str, mass: float) -> Morphology:
    """A point mass of ``mass`` kg at the frame origin of body ``link``: its mass, COM and inertia about
    the new COM (parallel-axis theorem)."""
    p = _positive(mass, m, "payload", allow_zero=True)
    (name,) = body_names_for(m, [link], "payload")
    if p == 0.0:
        return m
    bodies = []
    for b in m.bodies:
        if b.name == name:
            b = _with_point_mass(b, p, np.zeros(3))
        bodies.append(b)
    return replace(m, bodies=tuple(bodies))


def _with_point_mass(b: Body, p: float, at: np.ndarray) -> Body:
    M = b.mass + p
    c0 = np.asarray(b.com)
    c = (b.mass * c0 + p * at) / M
    d1, d2 = c0 - c, at - c
    inertia = np.asarray(b.inertia) + b.mass * (d1 @ d1 * np.eye(3) - np.outer(d1, d1)) \
        + p * (d2 @ d2 * np.eye(3) - np.outer(d2, d2))
    return replace(b, mass=M, com=as_vec3(c), inertia=as_mat3(inertia))


def scale_effort(m: Morphology, factor: float, joints=None) -> Morphology:
    """Each named joint's (all when None) effort limit (N m, N) multiplied by ``factor``."""
    s = _positive(factor, m, "effort_scale")
    names = set(joint_names_for(m, joints, "effort_scale"))
    return replace(m, joints=tuple(replace(j, effort=j.effort * s) if j.name in names else j for j in m.joints))


def set_joint_limits(m: Morphology, *, effort: float | None = None, velocity: float | None = None,
                     joints=None) -> Morphology:
    """Each named joint's (all when None) effort (N m) and velocity (rad/s) limits set to these values
    (None: kept), e.g. those of the servo that drives it."""
    names = set(joint_names_for(m, joints, "servo"))
    kw = {}
    if effort is not None:
        kw["effort"] = _positive(effort, m, "servo effort")
        kw["passive"] = False          # the servo drives it, a joint the model file left passive too
    if velocity is not None:
        kw["velocity"] = _positive(velocity, m, "servo velocity")
    return replace(m, joints=tuple(replace(j, **kw) if j.name in names else j for j in m.joints))


def content_key(m: Morphology) -> str:
    """Content hash of everything about a Morphology that a plan depends on (not its source file or
    warnings): bodies, joints with their limits, contacts, initial pose, planning defaults, name."""
    import hashlib
    import json
    from dataclasses import asdict

    d = asdict(m)
    d.pop("source", None)
    d.pop("warnings", None)
    text = json.dumps(d, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()
