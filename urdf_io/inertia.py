"""Is a body's inertia physical, and are the equations of motion regular?

Real robot files hold inertias that are untidy but harmless (a point mass, a dummy link's token
1e-6, round-off, a camera whose own tensor breaks the triangle inequality but is merged into a
trunk). What matters for the dynamics is the body that moves: the merged body's tensor must be
positive semi-definite and satisfy the triangle inequality to ``TOL`` relative to its largest
principal moment (as Pinocchio and MuJoCo judge it), and the joint-space mass matrix must be regular.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOL = 1e-6  # relative to the largest principal moment: the rounding of 6-7 significant digits
ZERO = 1e-15  # kg m^2: moments all this small are a point mass written with round-off (iCub's -5.4e-20)


@dataclass(frozen=True)
class Verdict:
    """``kind``: ok | point (all moments zero) | singular (one moment ~0: a thin rod) | roundoff
    (negative by round-off only) | unphysical; ``moments`` principal moments, kg m^2; ``why`` text."""

    kind: str
    moments: tuple[float, float, float]
    why: str = ""


def judge(inertia) -> Verdict:
    """Classify a 3x3 inertia tensor (kg m^2, about the COM)."""
    I = np.asarray(inertia, dtype=float)
    ev = np.linalg.eigvalsh(0.5 * (I + I.T))
    mom = tuple(float(x) for x in ev)
    shown = ", ".join(f"{x:.3g}" for x in ev) + " kg m^2"
    scale = float(np.max(np.abs(ev)))
    if scale == 0.0:
        return Verdict("point", mom, "zero inertia (a point mass)")
    if scale <= ZERO:
        return Verdict("point", mom, f"zero inertia up to round-off (principal moments {shown}; a point mass)")
    a, b, c = ev
    if a < -TOL * scale:
        return Verdict("unphysical", mom, f"is not positive definite (principal moments {shown})")
    if a + b < c * (1 - TOL):
        return Verdict("unphysical", mom, f"breaks the triangle inequality: {a:.6g} + {b:.6g} < {c:.6g} "
                       "(principal moments, kg m^2)")
    if a < 0:
        return Verdict("roundoff", mom, f"a principal moment is negative by round-off ({a:.3g} kg m^2)")
    if a <= TOL * scale:
        return Verdict("singular", mom, f"a principal moment is ~0 (a thin rod; principal moments {shown})")
    return Verdict("ok", mom)


def tidy(inertia) -> np.ndarray:
    """Symmetrised, with principal moments negative by round-off raised to exactly 0."""
    I = 0.5 * (np.asarray(inertia, dtype=float) + np.asarray(inertia, dtype=float).T)
    ev, V = np.linalg.eigh(I)
    if ev[0] >= 0:
        return I
    return (V * np.maximum(ev, 0.0)) @ V.T


def _skew(c) -> np.ndarray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def spatial_inertia(mass: float, com_w, inertia_w) -> np.ndarray:
    """6x6 inertia about the world origin, world axes, for twists [omega; v_origin]."""
    c = np.asarray(com_w, dtype=float)
    S = _skew(c)
    out = np.zeros((6, 6))
    out[:3, :3] = inertia_w + mass * (c @ c * np.eye(3) - np.outer(c, c))
    out[:3, 3:] = mass * S
    out[3:, :3] = mass * S.T
    out[3:, 3:] = mass * np.eye(3)
    return out


BASE_COORDS = ("base roll", "base pitch", "base yaw", "base x", "base y", "base z")


def mass_matrix(bodies, joints, world: dict[str, np.ndarray]):
    """The floating-base mass matrix at the zero pose (base at the world origin), by composite rigid
    bodies (O(n x depth)). Coordinates: BASE_COORDS (rotation about, and velocity of, the base
    origin, world axes), then the joints. Returns (M, motion subspaces S 6 x n, ancestor columns of
    each body). ``world``: body name -> 4x4 pose at the zero pose."""
    n = 6 + len(joints)
    S = np.zeros((6, n))
    S[:, :6] = np.eye(6)
    base = bodies[0].name
    own = {base: list(range(6))}
    anc: dict[str, list[int]] = {base: list(range(6))}
    parent = {}
    for k, j in enumerate(joints):
        T = world[j.child]
        a = T[:3, :3] @ np.asarray(j.axis, dtype=float)
        S[:, 6 + k] = np.concatenate([np.zeros(3), a]) if j.type == "prismatic" else np.concatenate([a, np.cross(T[:3, 3], a)])
        own[j.child] = [6 + k]
        anc[j.child] = anc[j.parent] + [6 + k]
        parent[j.child] = j.parent
    Ic = {}
    for b in bodies:
        T = world[b.name]
        R = T[:3, :3]
        Ic[b.name] = spatial_inertia(b.mass, T[:3, 3] + R @ np.asarray(b.com), R @ np.asarray(b.inertia) @ R.T)
    for b in reversed(bodies[1:]):  # topological order: children after parents
        Ic[parent[b.name]] = Ic[parent[b.name]] + Ic[b.name]
    M = np.zeros((n, n))
    for b in bodies:
        F = Ic[b.name] @ S[:, own[b.name]]
        block = S[:, anc[b.name]].T @ F          # rows: ancestors (and own), columns: own
        M[np.ix_(anc[b.name], own[b.name])] = block
        M[np.ix_(own[b.name], anc[b.name])] = block.T
    return M, S, anc


def null_motion(bodies, joints, world: dict[str, np.ndarray], rel: float = 1e-10):
    """None if the mass matrix at the zero pose is regular (smallest eigenvalue of the diagonally
    scaled matrix above ``rel``), else (coordinate names that the null motion uses, body names it
    moves)."""
    M, S, anc = mass_matrix(bodies, joints, world)
    n = M.shape[0]
    names = list(BASE_COORDS) + [j.name for j in joints]
    diag = np.clip(np.diag(M), 0.0, None)
    dead = diag <= 1e-14 * diag.max()  # a coordinate that moves nothing (round-off aside)
    d = np.sqrt(diag)
    if np.any(dead):
        v = dead.astype(float)
    else:
        Ms = 0.5 * (M + M.T) / np.outer(d, d)
        try:  # regular iff Ms - rel I is positive definite: one Cholesky, far cheaper than eigh
            np.linalg.cholesky(Ms - rel * np.eye(n))
            return None
        except np.linalg.LinAlgError:
            pass
        ev, V = np.linalg.eigh(Ms)
        if ev[0] > rel:  # pragma: no cover - Cholesky's own round-off at the threshold
            return None
        v = V[:, 0] / d
        v /= np.max(np.abs(v))
    coords = [names[i] for i in range(n) if abs(v[i]) > 0.05]
    moved = [b.name for b in bodies if np.linalg.norm(S[:, anc[b.name]] @ v[anc[b.name]]) > 1e-9]
    return coords, moved
