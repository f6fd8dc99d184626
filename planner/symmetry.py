"""A gait's mirror image in the planner's coordinates: which coordinate is which one's twin, and its sign.

Mirroring across the base's x-z plane maps base y, roll and yaw to their negatives and keeps x, z and
pitch (ZYX Euler angles: S Rz(yaw) Ry(pitch) Rx(roll) S = Rz(-yaw) Ry(pitch) Rx(-roll)); a joint maps
onto its twin (urdf_io.symmetry) with the twin's sign. The same map serves the rates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.dynamics import Layout, layout
from planner.errors import ImpossibleTaskError
from urdf_io.errors import AsymmetryError
from urdf_io.morphology import Morphology
from urdf_io.symmetry import mirror_of

BASE_SIGN = {"base_x": 1.0, "base_y": -1.0, "base_z": 1.0, "base_roll": -1.0, "base_pitch": 1.0, "base_yaw": -1.0}


@dataclass(frozen=True)
class CoordinateMirror:
    """Coordinate i of the mirrored state is ``sign[i]`` x coordinate ``twin[i]`` (sign 0: coordinate i is
    free, a joint without a twin); contact c's twin is ``contact[c]``."""

    twin: np.ndarray
    sign: np.ndarray
    contact: np.ndarray

    def apply(self, q: np.ndarray) -> np.ndarray:
        """The mirror image of states ``q`` (..., nq); free coordinates are 0."""
        q = np.asarray(q, dtype=float)
        return q[..., self.twin] * self.sign


def coordinate_mirror(m: Morphology, lay: Layout) -> CoordinateMirror:
    """The mirror map over ``lay.q_names``; AsymmetryError (urdf_io) for a body with no mirror image,
    ImpossibleTaskError for one with no pair of joints to swap or when a planned joint's twin is held
    out of the plane (a lopsided start pose)."""
    mi = mirror_of(m)
    if not mi.pairs:
        raise ImpossibleTaskError(f"--symmetric: {m.name} has no left-right pair of joints to swap (each is its own "
                                  "mirror image, as a one-legged hopper's): its mirrored cycle would only repeat "
                                  "its first half; plan a free cycle (--no-symmetric)")
    names = [j.name for j in m.joints]
    index = {n: i for i, n in enumerate(lay.q_names)}
    twin = np.arange(lay.nq)
    sign = np.ones(lay.nq)
    for i, n in enumerate(lay.q_names):
        if i < lay.n_base:
            sign[i] = BASE_SIGN[n]
            continue
        jm = names.index(n)
        t = mi.joint[jm]
        if t < 0:
            sign[i] = 0.0
            continue
        other = names[t]
        if other not in index:
            raise ImpossibleTaskError(f"--symmetric: joint {n!r} moves in the {lay.mode} plan but its twin {other!r} "
                                      "is held still: their motions cannot mirror")
        twin[i], sign[i] = index[other], mi.sign[jm]
    return CoordinateMirror(twin=twin, sign=sign, contact=np.array(mi.contact, dtype=int))


def can_mirror(m: Morphology, mode: str = "sagittal") -> bool:
    """Whether a ``mode`` plan of ``m`` can mirror its cycle's halves: ``m`` is its own mirror image
    across its base's x-z plane with a pair of joints to swap, and its twins are planned alike (a
    lopsided start pose can hold one knee of a pair out of the sagittal plane)."""
    try:
        coordinate_mirror(m, layout(m, mode))
    except (AsymmetryError, ImpossibleTaskError):
        return False
    return True
