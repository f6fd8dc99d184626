"""Morphology -> URDF (written with lxml) and character .toml.

The URDF written has one link per body (fixed joints already merged), one joint per moving joint,
inertials at each body's COM, and a capsule-like cylinder visual from each joint to its children so
that viewers show a skeleton. Infinite limits are left out (a continuous joint, velocity 0 = none).

A ``<mujoco><compiler .../></mujoco>`` element (MuJoCo's documented URDF extension; other readers skip
it) keeps the root link as a body (MuJoCo would otherwise fuse the static root into the world and
drop its mass) and bounds the mass of massless intermediate links to 1e-9 kg (MuJoCo refuses moving
bodies without mass).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from urdf_io.morphology import Morphology


def _rpy(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed-axis XYZ, R = Rz(y) Ry(p) Rx(r)) of a rotation matrix."""
    sy = -R[2, 0]
    pitch = math.asin(max(-1.0, min(1.0, sy)))
    if abs(sy) < 1 - 1e-12:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def _T(pos, rot) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(rot, dtype=float)
    T[:3, 3] = np.asarray(pos, dtype=float)
    return T


def _num(v) -> str:
    return repr(float(v))


def _nums(vs) -> str:
    return " ".join(repr(float(v)) for v in vs)


def _origin(parent, pos, rot) -> None:
    from lxml import etree

    etree.SubElement(parent, "origin", xyz=_nums(pos), rpy=_nums(_rpy(np.asarray(rot, dtype=float))))


def urdf_string(m: Morphology) -> str:
    """The morphology as URDF text: one link per body, one joint per moving joint."""
    from lxml import etree

    root = etree.Element("robot", name=m.name)
    mj = etree.SubElement(root, "mujoco")
    etree.SubElement(mj, "compiler", fusestatic="false", discardvisual="false", boundmass=repr(MJ_BOUND_MASS),
                     boundinertia=repr(MJ_BOUND_INERTIA))
    child_offsets: dict[str, list[np.ndarray]] = {}
    for j in m.joints:
        child_offsets.setdefault(j.parent, []).append(np.asarray(j.origin_pos))
    for c in m.contacts:
        child_offsets.setdefault(c.body, []).append(np.asarray(c.point))
    for b in m.bodies:
        link = etree.SubElement(root, "link", name=b.name)
        if b.mass > 0:
            ine = etree.SubElement(link, "inertial")
            _origin(ine, b.com, np.eye(3))
            etree.SubElement(ine, "mass", value=_num(b.mass))
            I = np.asarray(b.inertia)
            etree.SubElement(ine, "inertia", ixx=_num(I[0, 0]), ixy=_num(I[0, 1]), ixz=_num(I[0, 2]),
                             iyy=_num(I[1, 1]), iyz=_num(I[1, 2]), izz=_num(I[2, 2]))
        for off in child_offsets.get(b.name, []):
            L = float(np.linalg.norm(off))
            if L < 1e-9:
                continue
            z = off / L
            x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
            x /= np.linalg.norm(x)
            R = np.column_stack([x, np.cross(z, x), z])
            vis = etree.SubElement(link, "visual")
            geo = etree.SubElement(vis, "geometry")
            etree.SubElement(geo, "cylinder", radius=_num(0.01 + 0.05 * L * 0.2), length=_num(L))
            _origin(vis, off / 2, R)
    for j in m.joints:
        el = etree.SubElement(root, "joint", name=j.name, type=j.type)
        etree.SubElement(el, "parent", link=j.parent)
        etree.SubElement(el, "child", link=j.child)
        _origin(el, j.origin_pos, j.origin_rot)
        etree.SubElement(el, "axis", xyz=_nums(j.axis))
        lim = {"effort": _num(j.effort), "velocity": _num(0.0 if math.isinf(j.velocity) else j.velocity)}
        if not math.isinf(j.lower):
            lim["lower"] = _num(j.lower)
        if not math.isinf(j.upper):
            lim["upper"] = _num(j.upper)
        etree.SubElement(el, "limit", **lim)
        if j.damping:
            etree.SubElement(el, "dynamics", damping=_num(j.damping))
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="utf-8").decode()


MJ_BOUND_MASS = 1e-9       # kg, MuJoCo's floor for massless links (ignored by every other reader)
MJ_BOUND_INERTIA = 1e-12   # kg m^2


def _toml_key(k: str) -> str:
    """A TOML key: bare when it can be, quoted otherwise (URDF names may hold dots or spaces)."""
    return k if k and re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def character_toml(m: Morphology, urdf_name: str) -> str:
    lines = [f"urdf = {_toml_value(urdf_name)}", f"name = {_toml_value(m.name)}"]
    if m.planar_root:                       # a URDF's root is free: the file says it moves in the plane
        lines.append("planar_root = true")
    lines.append("")
    for c in m.contacts:
        lines += ["[[contacts]]", f"link = {_toml_value(c.body)}",
                  f"point = {_toml_value([float(x) for x in c.point])}", f"name = {_toml_value(c.name)}", ""]
    for j in m.joints:
        # what a URDF cannot hold: the joint's kind, no actuator, a spring, a drive's armature
        keys = [f"kind = {_toml_value(j.kind)}"] if j.kind != "plain" else []
        if j.passive:
            keys.append("passive = true")
        if j.stiffness:
            keys += [f"stiffness = {_toml_value(float(j.stiffness))}", f"spring_ref = {_toml_value(float(j.spring_ref))}"]
        if j.armature:
            keys.append(f"armature = {_toml_value(float(j.armature))}")
        if keys:
            lines += [f"[joints.{_toml_key(j.name)}]", *keys, ""]
    lines.append("[initial]")
    lines.append("joints = { " + ", ".join(f"{_toml_key(k)} = {float(v)!r}" for k, v in m.initial_joints) + " }")
    if m.initial_base_height is not None:
        lines.append(f"base_height = {m.initial_base_height!r}")
    lines.append(f"base_pitch = {m.initial_base_pitch!r}")
    lines.append("")
    lines.append("[planning]")
    p = m.planning
    for k in ("plane", "height_band", "mu", "distance", "speed", "nodes", "hm", "friction_directions", "max_grf",
              "max_loading_rate", "load_share", "max_froude"):
        if getattr(p, k) is not None:       # hm None: from the body's size, so left out
            lines.append(f"{k} = {_toml_value(getattr(p, k))}")
    if p.swing_clearance:
        lines.append(f"swing_clearance = {_toml_value(p.swing_clearance)}")
    if not p.energy:                        # the default is on
        lines.append("energy = false")
    if p.symmetric is not None:
        lines.append(f"symmetric = {_toml_value(p.symmetric)}")
    if p.terrain:
        lines.append("terrain = { " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in p.terrain) + " }")
    return "\n".join(lines) + "\n"


def write_character(m: Morphology, folder: str | Path, stem: str | None = None) -> Path:
    """Write ``folder/STEM.urdf`` and ``folder/STEM.toml``; returns the .toml path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = stem or m.name
    toml = folder / f"{stem}.toml"
    for path, text in ((folder / f"{stem}.urdf", urdf_string(m)), (toml, character_toml(m, f"{stem}.urdf"))):
        tmp = path.with_name(path.name + ".part")   # never a half-written file under the real name
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return toml
