"""RawRobot + character settings -> Morphology: merge fixed joints, apply knee/elbow defaults."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from urdf_io import errors as E
from urdf_io.inertia import judge, null_motion, tidy
from urdf_io.morphology import (Body, Contact, Joint, Morphology, PlanningDefaults, as_mat3, as_vec3)
from urdf_io.urdf_reader import RawInertial, RawJoint, RawRobot

KNEE_RANGE = 2.6          # rad, one-sided range of a knee or elbow where the URDF gives none
DEFAULT_TORQUE_SCALE = {"knee": 1.0, "elbow": 1.0, "plain": 0.6}
# a URDF effort this many times the body's weight times the joint's lever to its contacts reads as a
# placeholder (Solo12's and Bolt's 1000 N m on 2.5 and 1.3 kg robots: 128x and 185x; real robots and the
# bundled characters 0.01-1.6x): said, since plans and their feedback laws take it at its word
PLACEHOLDER_EFFORT = 20.0
PLACEHOLDER_NOTE = "a placeholder?"      # in each note on a limit that reads as one (effort, range)
PLACEHOLDER_EFFORT_NOTE = "the body's weight times the lever to its contacts: " + PLACEHOLDER_NOTE


@dataclass(frozen=True)
class JointOverride:
    """Per-joint settings from the character file (None: keep the URDF's)."""

    kind: str = "plain"
    bend: int = 1            # +1: flexion is positive rotation about the axis; -1 negative
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    damping: float | None = None
    passive: bool | None = None      # True: no actuator (torque 0); False: driven, whatever the model file says
    stiffness: float | None = None   # N m/rad (N/m)
    spring_ref: float | None = None  # rad (m)
    armature: float | None = None    # kg m^2 (kg): a drive's reflected rotor inertia


@dataclass(frozen=True)
class ContactSpec:
    link: str
    point: tuple[float, float, float]
    name: str


def combine_inertia(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Total mass, COM and inertia about that COM of (mass, com, inertia-about-own-com) parts that
    are all expressed in one frame (parallel-axis theorem)."""
    m = sum(p[0] for p in parts)
    if m <= 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    c = sum(p[0] * p[1] for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        d = ci - c
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def _compose(T: np.ndarray, p) -> np.ndarray:
    return T[:3, :3] @ np.asarray(p, dtype=float) + T[:3, 3]


def base_link(raw: RawRobot) -> tuple[str, list[tuple[str, np.ndarray]], list[str]]:
    """The link that becomes the floating base: the URDF root, unless that is a massless frame with a
    single child joint (a "world" link with a floating/planar joint, or a ROS base_footprint with a
    fixed joint), which is skipped, repeatedly. Returns (base, [(skipped fixed frame, its pose in the
    base frame)], notes)."""
    children: dict[str, list[RawJoint]] = {}
    for j in raw.joints:
        children.setdefault(j.parent, []).append(j)
    root, dropped, notes = raw.root, [], []
    while True:
        kids = children.get(root, [])
        if raw.links.get(root) is not None or len(kids) != 1 or kids[0].type not in ("floating", "planar", "fixed"):
            break
        j = kids[0]
        if j.type == "fixed":
            inv = np.linalg.inv(j.origin)
            dropped = [(link, inv @ T) for link, T in dropped] + [(root, inv)]
            notes.append(f"massless root '{root}' with one fixed joint '{j.name}': the floating base is '{j.child}'")
        else:
            dropped = []  # a world frame: no fixed pose relative to the base
            notes.append(f"joint '{j.name}' ({j.type}) from massless root '{root}' dropped: its child is the "
                         "floating base")
        root = j.child
    return root, dropped, notes


def build_morphology(raw: RawRobot, *, name: str | None = None, contacts: list[ContactSpec] = (),
                     overrides: dict[str, JointOverride] | None = None,
                     initial_joints: dict[str, float] | None = None,
                     initial_base_height: float | None = None, initial_base_pitch: float = 0.0,
                     planning: PlanningDefaults = PlanningDefaults(), source: str = "",
                     character_file: str | None = None) -> Morphology:
    file = raw.file
    cfile = character_file or file
    overrides = dict(overrides or {})
    warnings: list[str] = list(raw.notes)
    children: dict[str, list[RawJoint]] = {}
    for j in raw.joints:
        children.setdefault(j.parent, []).append(j)

    root, dropped, notes = base_link(raw)
    warnings += notes
    for j in raw.joints:
        if j.type in ("floating", "planar") and j.child != root:
            raise E.UnsupportedJointError(file, f"joint '{j.name}'", f"type='{j.type}' inside the tree is not "
                                          "supported (only as the joint from a massless world link to the base)")

    # Walk the tree: each link lands in a body with a transform link->body.
    link_body: dict[str, tuple[str, np.ndarray]] = {}
    body_parts: dict[str, list[tuple[float, np.ndarray, np.ndarray]]] = {}
    body_links: dict[str, list[str]] = {}
    moving: list[tuple[RawJoint, str, np.ndarray]] = []  # joint, parent body, origin in parent body

    # Depth-first pre-order in URDF declaration order, iterative so that long chains cannot hit the
    # recursion limit. A moving joint is recorded when its child is visited, so `moving` lists every
    # parent body before its children.
    stack: list[tuple[str, str, np.ndarray, RawJoint | None, str]] = [(root, root, np.eye(4), None, "")]
    while stack:
        link, body, T, via, parent_body = stack.pop()
        if via is not None:
            moving.append((via, parent_body, T))
            T = np.eye(4)
        link_body[link] = (body, T)
        body_links.setdefault(body, []).append(link)
        ine: RawInertial | None = raw.links.get(link)
        if ine is not None:
            Tin = T @ ine.origin
            R = Tin[:3, :3]
            body_parts.setdefault(body, []).append((ine.mass, Tin[:3, 3].copy(), R @ ine.inertia @ R.T))
        for j in reversed(children.get(link, [])):
            if j.type == "fixed":
                stack.append((j.child, body, T @ j.origin, None, ""))
            elif j.type not in ("floating", "planar"):  # a floating/planar one here is the dropped root joint
                stack.append((j.child, j.child, T @ j.origin, j, body))
    for link, T in dropped:  # massless frames above the base (base_footprint): rigidly on it
        link_body[link] = (root, T)
        body_links[root].append(link)
    order = [root] + [j.child for j, _, _ in moving]

    bodies = []
    for b in order:
        m, c, I = combine_inertia(body_parts.get(b, []))
        if m > 0:
            I = _judged(raw, b, body_links[b], I, warnings)
        bodies.append(Body(name=b, mass=float(m), com=as_vec3(c), inertia=as_mat3(I), links=tuple(body_links[b])))
    mass_of = {b.name: b.mass for b in bodies}
    if sum(mass_of.values()) <= 0:
        raise E.MassError(file, "robot", "no link has an <inertial>: the robot has no mass")

    # subtree masses, for the massless-subtree check and default torque lever arms
    kids_of_body: dict[str, list[str]] = {}
    for j, pb, _ in moving:
        kids_of_body.setdefault(pb, []).append(j.child)

    def subtree(b: str) -> list[str]:
        out, todo = [], [b]
        while todo:
            x = todo.pop()
            out.append(x)
            todo.extend(reversed(kids_of_body.get(x, [])))
        return out

    for name_ in overrides:
        if name_ not in {j.name for j, _, _ in moving}:
            fixed = {j.name for j in raw.joints}
            why = "is fixed (merged); it cannot be marked" if name_ in fixed else "does not exist in the model file"
            raise E.CharacterFileError(cfile, f"[joints.{name_}]", f"joint '{name_}' {why}")
    for j, _, _ in moving:
        ov = overrides.get(j.name)
        if ov is not None and ov.kind != "plain" and j.type == "prismatic":
            raise E.CharacterFileError(cfile, f"[joints.{j.name}] kind", f"'{ov.kind}' marks a rotational joint; "
                                       f"'{j.name}' is prismatic")

    # A massless base with a single moving child: the base's 6 DOF and that joint move the same body.
    base_kids = [j for j, pb, _ in moving if pb == root]
    if mass_of[root] <= 0 and len(base_kids) == 1:
        raise E.MassError(file, f"link '{root}'", f"the floating base ({', '.join(body_links[root])}) has no mass "
                          f"and one moving joint '{base_kids[0].name}': the model would be singular; give the "
                          "base an <inertial>, make that joint fixed, or root the URDF at its child")

    # contacts
    contact_objs = []
    seen_names = set()
    for cs in contacts:
        if cs.link not in link_body:
            if cs.link in raw.links:
                raise E.ContactError(cfile, f"contact '{cs.name}'", f"link '{cs.link}' is not attached to the tree")
            raise E.ContactError(cfile, f"contact '{cs.name}'", f"link '{cs.link}' does not exist in {file}")
        if cs.name in seen_names:
            raise E.ContactError(cfile, f"contact '{cs.name}'", "two contacts share this name (a contact is named "
                                 "after its link unless it has name = \"...\")")
        seen_names.add(cs.name)
        body, T = link_body[cs.link]
        contact_objs.append(Contact(name=cs.name, body=body, point=as_vec3(_compose(T, cs.point)), link=cs.link))

    # zero-pose positions of body frames (for lever arms)
    world: dict[str, np.ndarray] = {root: np.eye(4)}
    for j, pb, To in moving:
        world[j.child] = world[pb] @ To
    total_mass = sum(mass_of.values())
    body_by_name = {b.name: b for b in bodies}

    joints = []
    big_effort: list[tuple[str, float, float]] = []     # (joint, N m, x body weight x lever)
    wide: list[tuple[str, float, float]] = []           # (joint, lower, upper) over a full turn
    for j, pb, To in moving:
        ov = overrides.get(j.name, JointOverride())
        below = subtree(j.child)
        if sum(mass_of[b] for b in below) <= 0:
            moved = [l for b in below for l in body_links[b]]
            zero = [l for l in moved if l in raw.zero_mass]
            if zero:
                raise E.MassError(file, f"link '{zero[0]}' <inertial> <mass>", f"value=0: joint '{j.name}' "
                                  f"moves only massless links ({', '.join(moved)}); give one of them a mass")
            raise E.MassError(file, f"joint '{j.name}'", f"moves only massless links ({', '.join(moved)}): "
                              "give one of them an <inertial> or make the joint fixed")
        if j.mimic:
            warnings.append(f"joint '{j.name}' has <mimic>: planned as an independent joint")
        lower, upper = j.lower, j.upper
        if j.type == "continuous":
            lower, upper = None, None        # URDF: a continuous joint's lower/upper are not used
        elif (lower is None or upper is None) and ov.kind == "plain" and (ov.lower is None or ov.upper is None):
            warnings.append(f"joint '{j.name}' ({j.type}) has no lower/upper limit: treated as unlimited")
        if (lower is None or upper is None) and ov.kind in ("knee", "elbow"):
            sign = ov.bend if ov.kind == "knee" else -ov.bend
            lower, upper = (0.0, KNEE_RANGE) if sign > 0 else (-KNEE_RANGE, 0.0)
        if ov.lower is not None:
            lower = ov.lower
        if ov.upper is not None:
            upper = ov.upper
        lower = -math.inf if lower is None else lower
        upper = math.inf if upper is None else upper
        if lower > upper:
            raise E.LimitError(cfile, f"joint '{j.name}'", f"lower={lower} is above upper={upper}")
        jtype = j.type
        if jtype in ("revolute", "continuous"):
            # one convention for both: a rotation with a finite range is revolute, an unlimited one continuous
            jtype = "continuous" if math.isinf(lower) and math.isinf(upper) else "revolute"
        effort = ov.effort if ov.effort is not None else j.effort
        origin_w = world[j.child][:3, 3]
        pts = [_compose(world[c.body], c.point) for c in contact_objs if c.body in below]
        if not pts:
            pts = [_compose(world[b], body_by_name[b].com) for b in below]
        lever = max(float(np.linalg.norm(p - origin_w)) for p in pts)
        # an effort in the character file drives a joint the model file left passive
        passive = ov.passive if ov.passive is not None else (j.passive and ov.effort is None)
        if passive:
            effort = 0.0
        elif (ov.effort is None and effort and j.type != "prismatic" and lever >= 0.01
                and effort > PLACEHOLDER_EFFORT * total_mass * 9.81 * max(lever, 1e-3)):
            big_effort.append((j.name, effort, effort / (total_mass * 9.81 * max(lever, 1e-3))))
        if (ov.lower is None and ov.upper is None and jtype == "revolute" and math.isfinite(lower)
                and math.isfinite(upper) and upper - lower > 2 * math.pi + 1e-2):
            wide.append((j.name, lower, upper))
        if not passive and (effort is None or effort == 0):
            effort = DEFAULT_TORQUE_SCALE[ov.kind] * total_mass * 9.81 * max(lever, 1e-3)
            if j.type == "prismatic":
                effort = DEFAULT_TORQUE_SCALE[ov.kind] * total_mass * 9.81 * 2
            given = "an effort limit of 0 (read as not given, as exporters write it)" if (
                ov.effort is not None or j.effort is not None) else "no effort limit given"
            warnings.append(f"joint '{j.name}': {given}, using {effort:.3g} "
                            f"{'N' if j.type == 'prismatic' else 'N m'} ({ov.kind} default)")
        velocity = ov.velocity if ov.velocity is not None else j.velocity
        if velocity is None or velocity == 0:
            if velocity == 0:
                warnings.append(f"joint '{j.name}': a velocity limit of 0 is read as not given: no speed limit")
            velocity = math.inf
        damping = ov.damping if ov.damping is not None else j.damping
        stiffness = ov.stiffness if ov.stiffness is not None else j.stiffness
        spring_ref = ov.spring_ref if ov.spring_ref is not None else j.spring_ref
        if ov.spring_ref is not None and not stiffness:
            warnings.append(f"joint '{j.name}': spring_ref without a stiffness: no spring (give stiffness = ...)")
        joints.append(Joint(name=j.name, type=jtype, parent=pb, child=j.child,
                            origin_pos=as_vec3(To[:3, 3]), origin_rot=as_mat3(To[:3, :3]),
                            axis=as_vec3(j.axis), lower=float(lower), upper=float(upper),
                            velocity=float(velocity), effort=float(effort), damping=float(damping),
                            kind=ov.kind, armature=float(ov.armature if ov.armature is not None else j.armature),
                            passive=bool(passive),
                            stiffness=float(stiffness), spring_ref=float(spring_ref) if stiffness else 0.0))

    if big_effort:
        lo = min(r for _, _, r in big_effort)
        warnings.append(f"{_listed([n for n, _, _ in big_effort])}: effort {_span([e for _, e, _ in big_effort])} N m, "
                        f"{lo:.0f}x or more {PLACEHOLDER_EFFORT_NOTE} plans "
                        "and their feedback laws use it as a real limit (give the real one: [joints.NAME] effort = "
                        "... in a character file)")
    if wide:
        warnings.append(f"{_listed([n for n, _, _ in wide])}: a range of more than a turn "
                        f"([{wide[0][1]:g}, {wide[0][2]:g}] rad{' and others' if len({(a, b) for _, a, b in wide}) > 1 else ''}): {PLACEHOLDER_NOTE} "
                        "a plan may swing a limb through the body or the ground between its ends (give the real "
                        "stops: [joints.NAME] lower = ..., upper = ...)")
    init = dict(initial_joints or {})
    names = {j.name for j in joints}
    for k in init:
        if k not in names:
            raise E.CharacterFileError(cfile, f"[initial] joints.{k}", f"joint '{k}' is not a moving joint of the URDF")
    for jt in joints:
        if jt.name in init and not (jt.lower - 1e-12 <= init[jt.name] <= jt.upper + 1e-12):
            raise E.LimitError(cfile, f"[initial] joints.{jt.name}",
                               f"{init[jt.name]} is outside the joint range [{jt.lower}, {jt.upper}]")
    _check_regular(raw, bodies, joints, world, body_links)
    return Morphology(name=name or raw.name, bodies=tuple(bodies), joints=tuple(joints),
                      contacts=tuple(contact_objs), initial_joints=tuple(sorted(init.items())),
                      initial_base_height=initial_base_height, initial_base_pitch=float(initial_base_pitch),
                      planning=planning, source=source, warnings=tuple(warnings), planar_root=raw.planar_root)


def _listed(names: list[str], most: int = 4) -> str:
    """'joint 'a'' or 'joints 'a', 'b', ... (12)'."""
    shown = ", ".join(f"'{n}'" for n in names[:most]) + (", ..." if len(names) > most else "")
    return f"joint {shown}" if len(names) == 1 else f"joints {shown} ({len(names)})"


def _span(values: list[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.4g}" if math.isclose(lo, hi, rel_tol=1e-9) else f"{lo:.4g}-{hi:.4g}"


def _inertia_element(raw: RawRobot, body: str, links: list[str]) -> str:
    massive = [l for l in links if raw.links.get(l) is not None]
    if len(massive) == 1:
        return f"link '{massive[0]}' <inertial> <inertia>"
    return f"link '{body}' <inertial> <inertia> (merged with {', '.join(l for l in massive if l != body)})"


def _judged(raw: RawRobot, body: str, links: list[str], inertia: np.ndarray, warnings: list[str]) -> np.ndarray:
    """Judge the merged body's inertia (refuse the unphysical), note untidy links merged into a
    physical body, and return the tensor tidied of round-off."""
    v = judge(inertia)
    if v.kind == "unphysical":
        raise E.InertiaError(raw.file, _inertia_element(raw, body, links), v.why)
    massive = [l for l in links if raw.links.get(l) is not None]
    if len(massive) > 1:
        for link in massive:
            lv = judge(raw.links[link].inertia)
            if lv.kind == "unphysical":
                warnings.append(f"link '{link}' <inertia> {lv.why}; accepted: fixed joints merge it into body "
                                f"'{body}', whose inertia is physical")
            elif lv.kind == "point" and link != body:
                warnings.append(f"link '{link}' is a point mass ({raw.links[link].mass:.3g} kg, zero inertia), "
                                f"merged into body '{body}'")
    if v.kind == "roundoff":
        warnings.append(f"body '{body}' inertia: {v.why}, rounded to 0")
        return tidy(inertia)
    if v.kind in ("point", "singular"):
        warnings.append(f"body '{body}' has {v.why if v.kind == 'point' else 'a singular inertia: ' + v.why}; "
                        "accepted, as the equations of motion stay regular")
    if v.kind == "point":
        return np.zeros((3, 3))
    return 0.5 * (inertia + inertia.T)


def _check_regular(raw: RawRobot, bodies, joints, world, body_links) -> None:
    """Refuse a model whose mass matrix is singular (a motion with no kinetic energy), naming a body."""
    found = null_motion(bodies, joints, world)
    if found is None:
        return
    coords, moved = found
    by_name = {b.name: b for b in bodies}
    what = ", ".join(f"'{c}'" if not c.startswith("base ") else c for c in coords)
    for name in moved:
        b = by_name[name]
        if b.mass > 0 and judge(b.inertia).kind in ("point", "singular"):
            raise E.InertiaError(raw.file, _inertia_element(raw, name, body_links[name]),
                                 f"{judge(b.inertia).why}: "
                                 f"{what} would move body '{name}' with no kinetic energy, so the equations of "
                                 "motion are singular; give it a rotational inertia")
    name = moved[0] if moved else bodies[0].name
    raise E.MassError(raw.file, f"link '{name}'", f"{what} would move body '{name}' with no kinetic energy, so "
                      "the equations of motion are singular; give it a mass and inertia")
