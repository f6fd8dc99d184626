"""The Morphology: one immutable model of a character, the only thing the planner reads.

Bodies are the URDF links left after fixed joints are merged into their parents; they are stored in
topological order (the floating base first) and joint ``i`` moves body ``i + 1``. All vectors are in
SI units; rotations are 3x3 matrices stored row-major as nested tuples so that the model hashes.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

MOVING_TYPES = ("revolute", "continuous", "prismatic")
KINDS = ("knee", "elbow", "plain")


@dataclass(frozen=True)
class Body:
    """A rigid body: ``mass`` kg, ``com`` m in the body frame, ``inertia`` kg m^2 about the COM in
    body axes. ``links`` lists the URDF links merged into it (its own name first)."""

    name: str
    mass: float
    com: Vec3
    inertia: Mat3
    links: tuple[str, ...]


@dataclass(frozen=True)
class Joint:
    """A moving joint. ``origin_rot``/``origin_pos`` place the joint frame in the parent body frame
    (at zero joint position the child body frame is the joint frame); ``axis`` is a unit vector in
    the joint frame. Limits in rad (m for prismatic), rad/s, N m; ``math.inf`` where none. ``armature``
    kg m^2 (kg for prismatic): a drive's reflected rotor inertia, added to the joint's diagonal of the
    mass matrix (0 unless a drive model sets it; URDF has no such field)."""

    name: str
    type: str
    parent: str
    child: str
    origin_pos: Vec3
    origin_rot: Mat3
    axis: Vec3
    lower: float
    upper: float
    velocity: float
    effort: float
    damping: float
    kind: str = "plain"
    armature: float = 0.0
    passive: bool = False       # no actuator: its torque is 0 (its effort too); it moves by the body's dynamics
    stiffness: float = 0.0      # N m/rad (N/m): a spring's torque -stiffness (q - spring_ref) on the joint
    spring_ref: float = 0.0     # rad (m)

    def __post_init__(self):
        if self.passive and self.effort != 0:
            raise ValueError(f"joint {self.name!r}: a passive joint has no actuator, so its effort is 0, not {self.effort}")


@dataclass(frozen=True)
class Contact:
    """A point that may touch the ground: ``point`` m in the frame of body ``body``; ``link`` is the
    URDF link the character file put it on (a link merged into ``body`` by fixed joints, or ``body``)."""

    name: str
    body: str
    point: Vec3
    link: str = ""


@dataclass(frozen=True)
class PlanningDefaults:
    """Planning defaults from the character file; the command line overrides them. ``plane``
    sagittal | 3d; ``height_band`` m about the initial base height (None: from the body's size, half its
    length scale up to 0.4 m, planner.plan.body_band); ``mu`` friction coefficient;
    ``distance`` m; ``speed`` m/s; ``nodes`` time steps; ``hm`` s, the nominal step (each step is a
    scaled ``hm``; None: from the body's size, 20 ms from a 0.4 m length scale up, planner.plan.body_step); ``friction_directions`` edges of the linearised friction cone in 3d; ``max_grf``
    the peak normal force of one contact, body weights (None: from the number of limbs the contacts
    sit on, planner.plan.body_grf); ``max_loading_rate`` how fast it may change,
    body weights per second (0: no limit); ``load_share`` each contact's least share of an equal split of
    the body weight, averaged over a plan (0: no rule); ``max_froude`` a reach's mean speed at most
    sqrt(max_froude g L), L the body's length scale (0: no limit); ``swing_clearance`` the least slope at
    which a foot that travels along the ground over a step leaves or meets it (0: no rule); ``energy`` a
    second stage that lowers the effort (sum of tau^2 h) at the first stage's eps (default on); ``symmetric``
    a cycle's second half period the first mirrored, left and right swapped (None: whenever the body is
    its own mirror image)."""

    plane: str = "sagittal"
    height_band: float | None = None   # m; None: from the body's size (planner.plan.body_band)
    mu: float = 5.0
    distance: float = 8.0
    speed: float = 1.0
    nodes: int = 150
    hm: float | None = None            # s; None: from the body's size (planner.plan.body_step)
    friction_directions: int = 10
    max_grf: float | None = None       # body weights: peak normal force of any one contact; None: from
                                       # the number of limbs (planner.plan.body_grf: 3 for two, 1.25 for four)
    max_loading_rate: float = 60.0     # body weights per second: how fast it may change (0: no limit)
    load_share: float = 0.0            # each contact's least share of an equal split of the body weight (0: no rule)
    max_froude: float = 0.4            # a reach's mean speed^2 / (g L) at most this (0: no limit): faster plans
                                       # fell in MuJoCo (bench/NOTES.md, eleventh and twelfth sessions)
    swing_clearance: float = 0.0       # feet lift off and touch down at least at this slope (0: no rule)
    energy: bool = True                # the energy stage (planner.plan; PlanSettings.energy_stage): on unless the
                                       # file says false (random creatures replay far more often with it,
                                       # bench/NOTES.md, nineteenth session)
    symmetric: bool | None = None      # cycles: the second half period mirrors the first (planner: symmetric_rows);
                                       # None: whenever the body is its own mirror image (gaitforge plan)
    terrain: tuple = ()                # the ground, as (key, value) pairs of [planning] terrain (planner.terrain); () flat


@dataclass(frozen=True)
class Morphology:
    """A character: ``bodies`` (base first, topological order), ``joints`` (joint ``i`` moves body
    ``i + 1``), ``contacts``; the initial pose (``initial_joints`` rad or m by joint name,
    ``initial_base_height`` m or None = lowered until the lowest contact touches z = 0,
    ``initial_base_pitch`` rad); ``planning`` defaults; ``source`` file; ``warnings`` about what the
    loader tolerated or assumed. The generalised coordinates are the floating base's, then
    ``joint_names``."""

    name: str
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    contacts: tuple[Contact, ...]
    initial_joints: tuple[tuple[str, float], ...] = ()
    initial_base_height: float | None = None
    initial_base_pitch: float = 0.0
    planning: PlanningDefaults = field(default_factory=PlanningDefaults)
    source: str = ""
    warnings: tuple[str, ...] = ()
    planar_root: bool = False      # the model file's root moves only in x, z and pitch: sagittal plans only

    # --- layout -------------------------------------------------------------------------------
    @property
    def base(self) -> Body:
        return self.bodies[0]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def total_mass(self) -> float:
        return float(sum(b.mass for b in self.bodies))

    def body_index(self, name: str) -> int:
        return self.body_names.index(name)

    def parent_index(self) -> tuple[int, ...]:
        """Parent body index of every body (-1 for the base)."""
        idx = {n: i for i, n in enumerate(self.body_names)}
        out = [-1] * len(self.bodies)
        for j in self.joints:
            out[idx[j.child]] = idx[j.parent]
        return tuple(out)

    def limb_segments(self) -> tuple[tuple[str, np.ndarray, bool], ...]:
        """The straight segments a body's solid runs along: from its frame origin to each child joint's
        origin and to each of its contact points, as (body name, end in the body frame (m), to a
        contact). Zero-length segments are left out."""
        out = []
        for b in self.bodies:
            ends = [(np.asarray(j.origin_pos, dtype=float), False) for j in self.joints if j.parent == b.name]
            ends += [(np.asarray(c.point, dtype=float), True) for c in self.contacts if c.body == b.name]
            out += [(b.name, p, to_contact) for p, to_contact in ends if float(np.linalg.norm(p)) > 0.0]
        return tuple(out)

    def q0_joints(self) -> np.ndarray:
        """Initial joint positions (rad, m): the character file's, else 0, or, where 0 lies outside the
        joint's limits (a calf limited to [-2.8, -0.9], say), the limit nearest 0 moved a tenth of the
        range inside."""
        init = dict(self.initial_joints)
        out = []
        for j in self.joints:
            if j.name in init:
                out.append(float(init[j.name]))
                continue
            lo, hi = j.lower, j.upper
            if math.isfinite(lo) and lo > 0:
                out.append(lo + 0.1 * (hi - lo) if math.isfinite(hi) else lo)
            elif math.isfinite(hi) and hi < 0:
                out.append(hi - 0.1 * (hi - lo) if math.isfinite(lo) else hi)
            else:
                out.append(0.0)
        return np.array(out, dtype=float)

    # --- identity -------------------------------------------------------------------------------
    def dynamics_key(self) -> str:
        """Content hash of everything the equations of motion depend on (not planning settings)."""
        payload = {
            "bodies": [(b.name, b.mass, b.com, b.inertia) for b in self.bodies],
            "joints": [(j.name, j.type, j.parent, j.child, j.origin_pos, j.origin_rot, j.axis, j.damping)
                       + ((j.armature,) if j.armature else ())      # keys without armature stay as they were
                       + ((j.stiffness, j.spring_ref) if j.stiffness else ())   # ... and without springs
                       for j in self.joints],
            "contacts": [(c.name, c.body, c.point) for c in self.contacts],
        }
        text = json.dumps(payload, sort_keys=True, default=_float_repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def isclose(self, other: "Morphology", tol: float = 1e-9) -> bool:
        """Equal up to ``tol`` in every number (names, types and topology exactly)."""
        return not self.differences(other, tol)

    def differences(self, other: "Morphology", tol: float = 1e-9) -> list[str]:
        """Human-readable list of what differs from ``other`` (empty when equal)."""
        out: list[str] = []
        if self.body_names != other.body_names:
            out.append(f"bodies {self.body_names} != {other.body_names}")
            return out
        if self.joint_names != other.joint_names:
            out.append(f"joints {self.joint_names} != {other.joint_names}")
            return out
        for a, b in zip(self.bodies, other.bodies):
            for f in ("mass", "com", "inertia"):
                if not _close(getattr(a, f), getattr(b, f), tol):
                    out.append(f"body {a.name}.{f}: {getattr(a, f)} != {getattr(b, f)}")
        for a, b in zip(self.joints, other.joints):
            for f in ("type", "parent", "child", "kind", "passive"):
                if getattr(a, f) != getattr(b, f):
                    out.append(f"joint {a.name}.{f}: {getattr(a, f)} != {getattr(b, f)}")
            for f in ("origin_pos", "origin_rot", "axis", "lower", "upper", "velocity", "effort", "damping", "armature",
                      "stiffness", "spring_ref"):
                if not _close(getattr(a, f), getattr(b, f), tol):
                    out.append(f"joint {a.name}.{f}: {getattr(a, f)} != {getattr(b, f)}")
        if len(self.contacts) != len(other.contacts):
            out.append(f"{len(self.contacts)} contacts != {len(other.contacts)}")
        else:
            for a, b in zip(self.contacts, other.contacts):
                if a.name != b.name or a.body != b.body or not _close(a.point, b.point, tol):
                    out.append(f"contact {a} != {b}")
        if self.planar_root != other.planar_root:
            out.append(f"planar_root {self.planar_root} != {other.planar_root}")
        if not _close(self.q0_joints(), other.q0_joints(), tol):
            out.append("initial joint positions differ")
        for f in ("initial_base_height", "initial_base_pitch"):
            a, b = getattr(self, f), getattr(other, f)
            if (a is None) != (b is None) or (a is not None and not _close(a, b, tol)):
                out.append(f"{f}: {a} != {b}")
        if self.planning != other.planning:
            out.append(f"planning {self.planning} != {other.planning}")
        return out

    def joint_axes_world(self) -> dict[str, np.ndarray]:
        """Each joint's unit axis in the base frame at the initial pose (base pitch not applied)."""
        q0 = dict(zip(self.joint_names, self.q0_joints()))
        R_world = {self.base.name: np.eye(3)}
        out = {}
        for j in self.joints:
            Rj = R_world[j.parent] @ np.asarray(j.origin_rot)
            out[j.name] = Rj @ np.asarray(j.axis)
            R_world[j.child] = Rj @ (_axis_angle(j.axis, q0[j.name]) if j.type != "prismatic" else np.eye(3))
        return out

    def sagittal_joint_names(self, tol: float = 1e-6) -> tuple[str, ...]:
        """The joints a sagittal (x-z plane) model moves at the initial pose: rotational joints whose axis
        is parallel to world y (pitch) and sliding joints whose axis lies in the x-z plane; the others
        are held at their initial values."""
        axes = self.joint_axes_world()
        out = []
        for j in self.joints:
            ax = axes[j.name]
            rotates = j.type != "prismatic"
            if (rotates and abs(abs(ax[1]) - 1.0) < tol) or (not rotates and abs(ax[1]) < tol):
                out.append(j.name)
        return tuple(out)

    def summary(self) -> str:
        """A few lines for people: links, joints, masses, contacts, DOF."""
        nj, ns = self.n_joints, len(self.sagittal_joint_names())
        n_links = sum(len(b.links) for b in self.bodies)
        dof = (f"  DOF: 3 + {ns} = {3 + ns}, sagittal only (the file's root moves in x, z and pitch; pitch joints and "
               "sliders in the x-z plane at the initial pose)" if self.planar_root else
               f"  DOF: 6 + {nj} = {6 + nj} (3d); sagittal: 3 + {ns} = {3 + ns} "
               "(pitch joints and sliders in the x-z plane at the initial pose)")
        lines = [f"{self.name}: {len(self.bodies)} bodies ({n_links} links before fixed joints merge), {nj} moving joints, "
                 f"{len(self.contacts)} contacts, total mass {self.total_mass:.3f} kg", dof]
        lines.append("  bodies:")
        for b in self.bodies:
            merged = f"  (merged: {', '.join(b.links[1:])})" if len(b.links) > 1 else ""
            lines.append(f"    {b.name:<24} {b.mass:8.3f} kg{merged}")
        lines.append("  joints (axis in the joint's frame; 'base' = in the base frame at the start pose, where it differs):")
        world = self.joint_axes_world()
        for j in self.joints:
            lin = j.type == "prismatic"
            wa = world[j.name]
            in_base = "" if np.allclose(wa, j.axis, atol=1e-9) else f" base {_fmt(wa)}"
            u, f = ("m", "N") if lin else ("rad", "N m")
            lim = "unlimited" if math.isinf(j.lower) and math.isinf(j.upper) else f"[{j.lower:+.3f}, {j.upper:+.3f}] {u}"
            drive = "passive (no actuator)" if j.passive else f"effort {j.effort:.3g} {f}"
            if j.stiffness:
                drive += f", spring {j.stiffness:.3g} {f}/{u} about {j.spring_ref:+.3f} {u}"
            lines.append(f"    {j.name:<24} {j.type:<10} {j.kind:<6} axis {_fmt(j.axis)}{in_base} range {lim} "
                         f"{drive}  {j.parent} -> {j.child}")
        q0 = self.q0_joints()
        given = dict(self.initial_joints)
        lines.append("  start pose: " + (", ".join(
            f"{n} {v:+.3f}{'' if n in given else ' (kept inside its limits)'}"
            for n, v in zip(self.joint_names, q0) if v != 0.0 or n in given) or "all joints at 0")
            + (f"; base pitch {self.initial_base_pitch:+.3f} rad" if self.initial_base_pitch else ""))
        lines.append("  contacts:")
        for c in self.contacts:
            lines.append(f"    {c.name:<24} on {c.body} at {_fmt(c.point)} m")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        return "\n".join(lines)


def _axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` rad about unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def _float_repr(o):
    return repr(o)


def _close(a, b, tol) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return False
    both_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    fin = ~both_inf
    return bool(np.all(np.abs(a[fin] - b[fin]) <= tol * (1.0 + np.abs(b[fin]))))


def as_vec3(v) -> Vec3:
    return tuple(float(x) for x in np.asarray(v, dtype=float).reshape(3))  # type: ignore[return-value]


def as_mat3(m) -> Mat3:
    a = np.asarray(m, dtype=float).reshape(3, 3)
    return tuple(tuple(float(x) for x in row) for row in a)  # type: ignore[return-value]
