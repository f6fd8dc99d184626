"""URDF text -> checked tree (RawRobot), read with lxml alone.

XML is parsed by lxml with entity resolution, DTD loading and network access all off; a document
that declares or uses entities is refused (looked for in every encoding before parsing, and again in
the parsed tree), so no file or URL named in it is ever read. Every element we use is checked here,
naming it, before its numbers are read: links' inertials, joints' type, parent, child, origin, axis,
limits and damping. Visuals, collisions, meshes, <transmission>, <gazebo> and unknown tags are never
read, so a capsule geometry or a typo in a visual cannot stop a robot from loading. Whether an
inertia is physical is judged later, on the body that fixed joints merge it into (urdf_io.inertia).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from lxml import etree

from urdf_io import errors as E

ALLOWED_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass(frozen=True)
class RawInertial:
    mass: float
    origin: np.ndarray  # 4x4, inertial frame in link frame
    inertia: np.ndarray  # 3x3 in the inertial frame


@dataclass(frozen=True)
class RawJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # 4x4
    axis: np.ndarray
    lower: float | None
    upper: float | None
    velocity: float | None
    effort: float | None
    damping: float
    mimic: bool
    armature: float = 0.0   # kg m^2 (kg for a slide): reflected rotor inertia, from MJCF (URDF has none)
    passive: bool = False   # no actuator drives it (MJCF: no actuator on it; URDF has no such notion)
    stiffness: float = 0.0  # N m/rad (N/m): a spring about spring_ref, from MJCF (URDF has none)
    spring_ref: float = 0.0  # rad (m), counted as the joint's angle is


@dataclass(frozen=True)
class RawRobot:
    """The parsed URDF before fixed joints are merged."""

    name: str
    file: str
    links: dict[str, RawInertial | None]
    link_order: tuple[str, ...]
    joints: tuple[RawJoint, ...]
    root: str
    notes: tuple[str, ...] = ()  # things the reader tolerated, for Morphology.warnings
    zero_mass: tuple[str, ...] = ()  # links whose <mass> was 0 with a non-zero inertia (taken as massless)
    planar_root: bool = False  # the file's root moves only in x, z and pitch (MJCF's slide x, slide z, hinge y)


_ENCODINGS = ("utf-8", "utf-16-le", "utf-16-be", "utf-32-le", "utf-32-be")
_ENTITY_MARKS = tuple("<!ENTITY".encode(enc) for enc in _ENCODINGS)
_DOCTYPE_MARKS = tuple("<!DOCTYPE".encode(enc) for enc in _ENCODINGS)
_XACRO_HINT = " (an unexpanded xacro file? run `xacro FILE.urdf.xacro > FILE.urdf` first)"


def parse_xml(data: bytes, file: str) -> etree._Element:
    """Parse with entity resolution, DTD loading and network access off; refuse any entity."""
    if any(mark in data for mark in _ENTITY_MARKS):
        raise E.ForbiddenEntityError(file, "DOCTYPE", "entity declarations are not allowed (never resolved)")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             dtd_validation=False, remove_comments=True, remove_pis=True, huge_tree=False)
    try:
        root = etree.fromstring(data, parser=parser)
    except etree.XMLSyntaxError as e:
        where = f"line {e.lineno}" if e.lineno else "document"
        msg = str(e.msg or e).splitlines()[0] if (e.msg or str(e)) else "unreadable"
        if "entity" in msg.lower() and any(mark in data for mark in _DOCTYPE_MARKS):
            raise E.ForbiddenEntityError(file, where, "entities are not allowed (never resolved)") from None
        hint = _XACRO_HINT if "xacro" in msg else ""
        raise E.URDFSyntaxError(file, where, f"malformed XML: {msg}{hint}") from None
    if root is None:
        raise E.URDFSyntaxError(file, "document", "empty document")
    dtd = root.getroottree().docinfo.internalDTD
    if (dtd is not None and any(True for _ in dtd.iterentities())) or \
            any(isinstance(el, etree._Entity) for el in root.iter()):
        raise E.ForbiddenEntityError(file, "DOCTYPE", "entities are not allowed (never resolved)")
    return root


def read_robot(path: str | Path | None = None, text: str | bytes | None = None) -> RawRobot:
    """Parse and check a URDF from ``path`` or ``text``."""
    if text is None:
        p = Path(path)  # type: ignore[arg-type]
        if not p.is_file():
            raise E.CharacterNotFoundError(p, "file", "no such URDF file")
        try:
            data = p.read_bytes()
        except OSError as e:
            raise E.CharacterNotFoundError(p, "file", f"cannot read it: {e.strerror or e}") from None
        file = str(p)
    else:
        data = text.encode() if isinstance(text, str) else text
        file = str(path) if path is not None else "<string>"
    root = parse_xml(data, file)
    tag = etree.QName(root).localname if isinstance(root.tag, str) else str(root.tag)
    if tag != "robot":
        raise E.URDFStructureError(file, f"<{tag}>", "the root element must be <robot>")
    _strip_namespaced(root)
    zero_mass, zero_mass_inertia = _precheck(root, file)
    raw = _to_raw(root, file, set(zero_mass) | set(zero_mass_inertia))
    notes = []
    if zero_mass:
        notes.append(f"<inertial> with zero mass and zero inertia taken as massless: {', '.join(zero_mass)}")
    if zero_mass_inertia:
        notes.append(f"<inertial> with zero mass but a non-zero inertia taken as massless (inertia dropped): "
                     f"{', '.join(zero_mass_inertia)}")
    return replace(raw, notes=tuple(notes), zero_mass=tuple(zero_mass_inertia))


def _strip_namespaced(root) -> None:
    """Drop elements in a namespace (xacro:..., vendor extensions); a default namespace on <robot>
    itself is taken as plain URDF."""
    own = etree.QName(root).namespace
    for el in list(root.iter()):
        if not isinstance(el.tag, str) or el is root:
            continue
        q = etree.QName(el)
        if q.namespace is None:
            continue
        if q.namespace == own:
            el.tag = q.localname
        elif el.getparent() is not None:
            el.getparent().remove(el)
    if own is not None:
        root.tag = "robot"
        etree.cleanup_namespaces(root)


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z; R = Rz(yaw) Ry(pitch) Rx(roll)) as a rotation matrix."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(el) -> np.ndarray:
    """4x4 pose of an (already checked) ``<origin xyz rpy>``; identity where absent."""
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = rpy_matrix(float(v) for v in el.get("rpy", "0 0 0").split())
        T[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
    return T


def _attr(el, name: str) -> float | None:
    v = el.get(name) if el is not None else None
    return None if v is None else float(v)


def _floats(el, attr: str, n: int, default: str | None, file: str, where: str,
            nonfinite: type[E.MorphologyError] | None = E.URDFStructureError) -> list[float] | None:
    """``n`` numbers from attribute ``attr`` of ``el`` (``default`` if absent; None if no default).
    Non-finite values raise ``nonfinite`` (None: allowed)."""
    raw = el.get(attr, default) if el is not None else default
    if raw is None:
        return None
    parts = raw.split()
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        hint = _XACRO_HINT if "$" in raw else ""
        raise E.NotANumberError(file, where, f"attribute {attr}='{raw}' is not a number{hint}") from None
    if len(vals) != n:
        raise E.NotANumberError(file, where, f"attribute {attr}='{raw}' needs {n} number{'s' * (n > 1)}, "
                                f"has {len(vals)}")
    if nonfinite is not None and not all(math.isfinite(v) for v in vals):
        raise nonfinite(file, where, f"attribute {attr}='{raw}' is not finite")
    return vals


def _all_zero(ine, file: str, where: str) -> bool:
    if ine is None:
        return True
    vals = [_floats(ine, a, 1, "0", file, where, nonfinite=E.InertiaError)[0]
            for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")]
    return all(v == 0 for v in vals)


def _precheck(root, file: str) -> tuple[list[str], list[str]]:
    """Every check that needs the XML itself, so that messages can name the element. Returns the links
    whose <inertial> has zero mass and zero inertia, and those with zero mass but some inertia (both
    taken as massless)."""
    links, joints = set(), set()
    zero: list[str] = []
    zero_inertia: list[str] = []
    for i, link in enumerate(root.findall("link")):
        name = link.get("name")
        if not name:
            raise E.MissingAttributeError(file, f"<link> #{i + 1}", "has no 'name' attribute")
        if name in links:
            raise E.DuplicateNameError(file, f"link '{name}'", "is defined twice")
        links.add(name)
        inert = link.find("inertial")
        where = f"link '{name}' <inertial>"
        if inert is not None:
            _floats(inert.find("origin"), "xyz", 3, "0 0 0", file, where + " <origin>")
            _floats(inert.find("origin"), "rpy", 3, "0 0 0", file, where + " <origin>")
            m = inert.find("mass")
            if m is None or m.get("value") is None:
                raise E.MissingAttributeError(file, where, "has no <mass value=...> (omit <inertial> for a "
                                              "massless link)")
            (mass,) = _floats(m, "value", 1, None, file, where + " <mass>", nonfinite=None)
            ine = inert.find("inertia")
            if mass == 0 and _all_zero(ine, file, where + " <inertia>"):
                zero.append(name)  # the exporters' idiom for a massless (collision-only, frame) link
                continue
            if mass == 0:  # a foot frame with a token inertia (ODRI Bolt): no mass, so nothing to rotate
                zero_inertia.append(name)
                continue
            if not math.isfinite(mass) or mass <= 0:
                raise E.MassError(file, where + " <mass>", f"value={m.get('value')} must be positive and finite "
                                  "(omit <inertial>, or give zero mass, for a massless link)")
            if ine is None:
                raise E.MissingAttributeError(file, where, "has no <inertia>")
            for a in ("ixx", "iyy", "izz"):
                if ine.get(a) is None:
                    raise E.MissingAttributeError(file, where + " <inertia>", f"has no '{a}' attribute")
            for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                _floats(ine, a, 1, "0", file, where + " <inertia>", nonfinite=E.InertiaError)
    if not links:
        raise E.RootError(file, "robot", "has no <link>")
    for i, j in enumerate(root.findall("joint")):
        name = j.get("name")
        if not name:
            raise E.MissingAttributeError(file, f"<joint> #{i + 1}", "has no 'name' attribute")
        where = f"joint '{name}'"
        if name in joints:
            raise E.DuplicateNameError(file, where, "is defined twice")
        joints.add(name)
        jtype = j.get("type")
        if jtype not in ALLOWED_TYPES:
            what = "has no 'type' attribute" if jtype is None else f"type='{jtype}' is not a URDF joint type"
            raise E.UnknownJointTypeError(file, where, f"{what} (one of {', '.join(ALLOWED_TYPES)})")
        for tag in ("parent", "child"):
            el = j.find(tag)
            if el is None or not el.get("link"):
                raise E.MissingAttributeError(file, where, f"has no <{tag} link=...>")
            if el.get("link") not in links:
                raise E.MissingLinkError(file, where, f"<{tag} link='{el.get('link')}'> names a link that does not exist")
        _floats(j.find("origin"), "xyz", 3, "0 0 0", file, where + " <origin>")
        _floats(j.find("origin"), "rpy", 3, "0 0 0", file, where + " <origin>")
        axis = _floats(j.find("axis"), "xyz", 3, "1 0 0", file, where + " <axis>", nonfinite=E.AxisError)
        if jtype in ("revolute", "continuous", "prismatic"):
            if axis is not None and np.linalg.norm(axis) < 1e-12:
                raise E.AxisError(file, where + " <axis>", f"xyz='{j.find('axis').get('xyz')}' is a zero vector")
        lim = j.find("limit")
        if lim is not None:
            vals = {a: _floats(lim, a, 1, None, file, where + " <limit>", nonfinite=None)
                    for a in ("lower", "upper", "velocity", "effort")}
            for a, v in vals.items():
                if v is not None and math.isnan(v[0]):
                    raise E.LimitError(file, where + " <limit>", f"{a}={lim.get(a)} is not a number")
            lo, up = vals["lower"], vals["upper"]
            if lo is not None and up is not None and lo[0] > up[0] and jtype != "continuous":
                raise E.LimitError(file, where + " <limit>", f"lower={lo[0]} is above upper={up[0]}")
            for a in ("velocity", "effort"):
                if vals[a] is not None and vals[a][0] < 0:
                    raise E.LimitError(file, where + " <limit>", f"{a}={vals[a][0]} is negative")
            if vals["effort"] is not None and math.isinf(vals["effort"][0]):
                raise E.LimitError(file, where + " <limit>", "effort=inf: give a finite torque limit or 0 for none")
        dyn = j.find("dynamics")
        if dyn is not None:
            for a in ("damping", "friction"):
                v = _floats(dyn, a, 1, None, file, where + " <dynamics>")
                if v is not None and v[0] < 0:
                    raise E.LimitError(file, where + " <dynamics>", f"{a}={v[0]} is negative")
    return zero, zero_inertia


def _to_raw(root, file: str, massless: set[str]) -> RawRobot:
    """The checked XML tree -> RawRobot (links' inertials, joints' kinematics, limits, damping)."""
    links: dict[str, RawInertial | None] = {}
    order = []
    for link in root.findall("link"):
        name = link.get("name")
        order.append(name)
        ine = link.find("inertial")
        if ine is None or name in massless:
            links[name] = None
            continue
        el = ine.find("inertia")
        v = {a: float(el.get(a, "0")) for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                            [v["ixz"], v["iyz"], v["izz"]]])
        links[name] = RawInertial(float(ine.find("mass").get("value")), _origin(ine.find("origin")), inertia)
    joints = []
    for j in root.findall("joint"):
        lim, dyn, ax = j.find("limit"), j.find("dynamics"), j.find("axis")
        axis = np.array([float(x) for x in (ax.get("xyz", "1 0 0") if ax is not None else "1 0 0").split()])
        joints.append(RawJoint(
            name=j.get("name"), type=j.get("type"), parent=j.find("parent").get("link"),
            child=j.find("child").get("link"), origin=_origin(j.find("origin")),
            axis=axis / max(np.linalg.norm(axis), 1e-300),
            lower=_attr(lim, "lower"), upper=_attr(lim, "upper"),
            velocity=_attr(lim, "velocity"), effort=_attr(lim, "effort"),
            damping=_attr(dyn, "damping") or 0.0, mimic=j.find("mimic") is not None))
    root_name = _find_root(order, joints, file)
    return RawRobot(name=root.get("name") or Path(file).stem, file=file, links=links, link_order=tuple(order),
                    joints=tuple(joints), root=root_name)


def _find_root(order, joints, file: str) -> str:
    parent_of: dict[str, str] = {}
    joint_of: dict[str, str] = {}
    for j in joints:
        if j.child in parent_of:
            raise E.MultipleParentsError(file, f"joint '{j.name}'", f"link '{j.child}' is already the child of "
                                         f"joint '{joint_of[j.child]}' (a link child of two joints is a "
                                         "kinematic loop; URDF describes trees only)")
        parent_of[j.child] = j.parent
        joint_of[j.child] = j.name
    roots = [l for l in order if l not in parent_of]
    if not roots:
        raise E.CycleError(file, "robot", "every link is the child of a joint: the joints form a cycle")
    # every link must reach a root; those that don't sit on a cycle (linear: each link is walked once)
    reaches_root: set[str] = set(roots)
    for l in order:
        path, on_path, cur = [], set(), l
        while cur not in reaches_root:
            if cur in on_path:
                loop = path[path.index(cur):]
                raise E.CycleError(file, f"link '{cur}'", "its joints form a cycle: " +
                                   " -> ".join(f"'{x}'" for x in loop + [cur]))
            path.append(cur)
            on_path.add(cur)
            cur = parent_of[cur]
        reaches_root.update(path)
    if len(roots) > 1:
        raise E.RootError(file, "robot", f"several root links ({', '.join(roots)}): every link but one must be "
                          "the child of a joint")
    return roots[0]
