"""Left-right symmetry: which joint and contact is which one's mirror image across the base's x-z plane.

At the zero pose (every joint at 0) a joint's twin sits at its origin mirrored (y -> -y) on the twin of
its parent body, with its axis mirrored: a hinge's axis is a pseudo-vector, so a twin whose axis is
-S a (S = diag(1, -1, 1)) turns by the same angle in the mirrored motion (two knees about +y), and one
whose axis is S a by the opposite angle (two hip abductions about +x). A joint on the midline is its
own twin: a pitch joint keeps its angle, a yaw or roll joint changes its sign. A prismatic joint's axis
is a vector: S a keeps the displacement, -S a changes its sign. A joint with no twin that carries no
contact (OP3's head tilt, 19 mm off the midline) has none and moves freely; one that carries a contact
has no mirrored gait. Pure geometry; masses are not compared (a gait may be mirror-symmetric on a body
that is not quite).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from urdf_io.errors import AsymmetryError
from urdf_io.morphology import Morphology

S = np.diag([1.0, -1.0, 1.0])
POS_TOL = 1e-3     # of the body's size: how far a twin may sit from the mirror image
AXIS_TOL = 1e-2    # how far a twin's unit axis may point from the mirrored one


@dataclass(frozen=True)
class Mirror:
    """``joint[i]``: the index (in ``Morphology.joints``) of joint i's twin, i itself on the midline, -1
    for none (it carries no contact and moves freely); ``sign[i]``: the twin's position in the mirrored
    motion is ``sign[i]`` x joint i's (0 without a twin); ``contact[c]``: contact c's twin."""

    joint: tuple[int, ...]
    sign: tuple[float, ...]
    contact: tuple[int, ...]

    @property
    def pairs(self) -> int:
        """How many joints have a twin other than themselves: 0 for a body with nothing to swap (a
        one-legged hopper), whose mirrored cycle would only repeat its first half."""
        return sum(1 for i, t in enumerate(self.joint) if t > i)


def _zero_pose_frames(m: Morphology):
    """Each body's rotation and origin in the base frame, and each joint's origin and world axis, at q = 0."""
    R = {m.base.name: np.eye(3)}
    p = {m.base.name: np.zeros(3)}
    jpos, jaxis = [], []
    for j in m.joints:
        Rj = R[j.parent] @ np.asarray(j.origin_rot, dtype=float)
        pj = p[j.parent] + R[j.parent] @ np.asarray(j.origin_pos, dtype=float)
        R[j.child], p[j.child] = Rj, pj
        jpos.append(pj)
        jaxis.append(Rj @ np.asarray(j.axis, dtype=float))
    return R, p, jpos, jaxis


def mirror_of(m: Morphology) -> Mirror:
    """The twins of every joint and contact of ``m``; AsymmetryError naming what has none."""
    R, p, jpos, jaxis = _zero_pose_frames(m)
    cpos = [p[c.body] + R[c.body] @ np.asarray(c.point, dtype=float) for c in m.contacts]
    size = max([1e-9] + [float(np.linalg.norm(v)) for v in jpos + cpos])
    tol = POS_TOL * size
    body_twin = {m.base.name: m.base.name}
    twin: dict[int, int] = {}
    sign: dict[int, float] = {}
    lonely: list[str] = []
    orphans: set[str] = set()
    for i, j in enumerate(m.joints):
        if i in twin:
            continue
        if j.parent not in body_twin:
            lonely.append(j.name)            # its parent has no twin, so neither has it
            orphans.add(j.name)
            continue
        best, best_err, best_sign = None, None, 0.0
        for k, jk in enumerate(m.joints):
            if k in twin or jk.parent != body_twin[j.parent] or jk.type != j.type:
                continue
            if np.linalg.norm(jpos[k] - S @ jpos[i]) > tol:
                continue
            same = S @ jaxis[i] if j.type == "prismatic" else -S @ jaxis[i]   # the twin's axis for sign +1
            for sg, target in ((1.0, same), (-1.0, -same)):
                # ties go to another joint: two legs drawn on the midline (a planar walker's) are each
                # other's twins, not each its own
                err = (round(float(np.linalg.norm(jaxis[k] - target)), 9), k == i)
                if err[0] <= AXIS_TOL and (best_err is None or err < best_err):
                    best, best_err, best_sign = k, err, sg
        if best is None:
            lonely.append(j.name)
            continue
        twin[i], twin[best] = best, i
        sign[i] = sign[best] = best_sign
        body_twin[j.child] = m.joints[best].child
        body_twin[m.joints[best].child] = j.child
    carriers = _contact_carriers(m)
    # the first joint of each limb without a twin (its descendants have none because of it)
    roots = [n for n in lonely if n in carriers and n not in orphans]
    if roots:
        raise AsymmetryError(m.source, f"joint {roots[0]!r}",
                             "carries a contact but has no mirror twin across the base's x-z plane (at the zero "
                             "pose, a joint of the same type at its origin mirrored, y -> -y, on the twin of its "
                             "parent, its axis mirrored)"
                             + (f"; nor has {', '.join(repr(n) for n in roots[1:4])}" if len(roots) > 1 else "")
                             + ": this body cannot walk a mirror-symmetric gait",
                             reason="carries a contact but has no mirror twin across the base's x-z plane")
    ctwin: list[int] = []
    for c, contact in enumerate(m.contacts):
        cands = [d for d, other in enumerate(m.contacts)
                 if other.body == body_twin.get(contact.body) and np.linalg.norm(cpos[d] - S @ cpos[c]) <= tol]
        if not cands:
            raise AsymmetryError(m.source, f"contact {contact.name!r}",
                                 "has no mirror twin across the base's x-z plane (a contact on its body's twin at its "
                                 "point mirrored, y -> -y, at the zero pose): this body cannot walk a "
                                 "mirror-symmetric gait", reason="has no mirror twin across the base's x-z plane")
        ctwin.append(min(cands, key=lambda d: float(np.linalg.norm(cpos[d] - S @ cpos[c]))))
    if any(ctwin[ctwin[c]] != c for c in range(len(ctwin))):
        bad = next(c for c in range(len(ctwin)) if ctwin[ctwin[c]] != c)
        raise AsymmetryError(m.source, f"contact {m.contacts[bad].name!r}",
                             "shares its mirror twin with another contact: two contacts at the same point?",
                             reason="shares its mirror twin with another contact")
    return Mirror(joint=tuple(twin.get(i, -1) for i in range(len(m.joints))),
                  sign=tuple(sign.get(i, 0.0) for i in range(len(m.joints))), contact=tuple(ctwin))


def _contact_carriers(m: Morphology) -> set[str]:
    """Names of the joints between the base and some contact."""
    joint_of_child = {j.child: j for j in m.joints}
    out: set[str] = set()
    for c in m.contacts:
        body = c.body
        while body in joint_of_child:
            out.add(joint_of_child[body].name)
            body = joint_of_child[body].parent
    return out
