"""MuJoCo MJCF (.xml) -> RawRobot, compiled by MuJoCo itself (``mujoco.MjModel``).

MuJoCo's compiler gives the masses and inertias (from geoms and densities where the file has no
``<inertial>``), joint axes and anchors in body frames, ranges in radians, damping and actuators, so
nothing of MJCF's defaults, classes or ``<compiler>`` options is re-implemented here. The compiled
tree becomes the same RawRobot a URDF gives:

- a body without joints is attached to its parent by a fixed joint (merged later);
- a body with several hinge/slide joints becomes a chain of massless frames named ``BODY/JOINT``,
  one per joint (each joint turns about its own anchor, as MuJoCo composes them), ending in BODY;
- the root body (the one child of the world that moves) is the floating base, with a ``<freejoint>``,
  the classic planar root (slide x, slide z, hinge y: hopper, walker, half-cheetah) or no joint;
  its frame is put at the hinge anchor and turned to world axes;
- effort limits come from the joint's ``actuatorfrcrange``, else from its actuators: |gear| times the
  force range, or for a motor (force = gain x ctrl) |gear| x |gain| x the control range;
- a joint ``ref`` shifts the range so that angles count from the model pose;
- a joint no actuator drives is passive (torque 0) when every actuator acts on a joint; a joint's
  ``stiffness`` is a spring about its ``springref``, both kept.

Refused: ball joints, free joints below the root, several moving subtrees under the world.
MuJoCo is the ``sim`` extra; without it an .xml says so (MJCFNeedsMujocoError).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from lxml import etree

from urdf_io import errors as E
from urdf_io.urdf_reader import RawInertial, RawJoint, RawRobot, parse_xml


@dataclass(frozen=True)
class MJCFRobot:
    """A RawRobot from MJCF, and the contact points guessed from its leaf bodies' geoms (a box foot's heel
    and toe, named LINK_heel and LINK_toe; otherwise one point named for its link)."""

    raw: RawRobot
    guessed: tuple[tuple[str, str, tuple[float, float, float]], ...]  # (name, link, point in the link frame, m)
    start: tuple[tuple[str, float], ...] = ()   # (joint, rad or m) of the keyframe named "home" (or the one)
    start_key: str = ""                          # that keyframe's name


def _mujoco(file: str):
    try:
        import mujoco
    except ImportError:
        raise E.MJCFNeedsMujocoError(file, "mujoco", "reading MJCF needs MuJoCo's compiler: "
                                     "pip install 'gaitforge[sim]' (or pip install mujoco)") from None
    return mujoco


def _quat_mat(q) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _heading(R: np.ndarray) -> float:
    """The yaw (rad) of a body frame ``R`` (in world): where its x axis points in the ground plane; 0 when
    that axis is near vertical (a model turned to stand up, whose forward is not its x axis)."""
    x = R[:, 0]
    return math.atan2(float(x[1]), float(x[0])) if math.hypot(x[0], x[1]) > 0.5 else 0.0


def _T(pos=(0.0, 0.0, 0.0), rot=None) -> np.ndarray:
    T = np.eye(4)
    if rot is not None:
        T[:3, :3] = rot
    T[:3, 3] = np.asarray(pos, dtype=float)
    return T


def read_mjcf(path: str | Path) -> MJCFRobot:
    """Compile the MJCF at ``path`` with MuJoCo and convert it (see the module docstring)."""
    p = Path(path)
    file = str(p)
    if not p.is_file():
        raise E.CharacterNotFoundError(p, "file", "no such MJCF file")
    try:
        data = p.read_bytes()
    except OSError as e:
        raise E.CharacterNotFoundError(p, "file", f"cannot read it: {e.strerror or e}") from None
    root = parse_xml(data, file)  # entities refused, malformed XML named by line, before MuJoCo sees it
    tag = etree.QName(root).localname if isinstance(root.tag, str) else str(root.tag)
    if tag != "mujoco":
        raise E.URDFStructureError(file, f"<{tag}>", "the root element of an MJCF file must be <mujoco>")
    _refuse_nan(root, file, p.parent)
    mujoco = _mujoco(file)
    said: list[str] = []
    old = mujoco.get_mju_user_warning()
    # the compiler's warnings become notes on the model, not lines on stderr and a MUJOCO_LOG.TXT in the
    # user's folder (the callback is MuJoCo's process-wide one: put back as found)
    mujoco.set_mju_user_warning(lambda msg: said.append(" ".join(str(msg).split())))
    try:
        model = mujoco.MjModel.from_xml_path(str(p))
    except Exception as e:  # MuJoCo's compiler: ValueError with its own message
        msg = " ".join(str(e).split()) or type(e).__name__
        raise E.MJCFCompileError(file, "mujoco", f"MuJoCo could not compile it: {msg}{_asset_hint(root, p.parent)}") from None
    finally:
        mujoco.set_mju_user_warning(old)
    mj = _convert(model, mujoco, file, root.get("model") or p.stem)
    extra = tuple(f"MuJoCo's compiler: {w}" for w in said) + tuple(filter(None, [_degree_trap(root, model, mujoco)]))
    return replace(mj, raw=replace(mj.raw, notes=mj.raw.notes + extra)) if extra else mj


def _documents(root, file: str, folder: Path):
    """(root element, file name) of the file and of each file it includes, recursively (once each; those
    that cannot be read or parsed are left to MuJoCo's compiler to report)."""
    todo, seen = [(root, file)], set()
    while todo:
        el, name = todo.pop()
        yield el, name
        for inc in el.iter("include"):
            f = (folder / inc.get("file", "")).resolve()
            if inc.get("file") and f not in seen and f.is_file():
                seen.add(f)
                try:
                    todo.append((parse_xml(f.read_bytes(), str(f)), str(f)))
                except (OSError, E.MorphologyError):
                    continue


def _refuse_nan(root, file: str, folder: Path) -> None:
    """A NaN in any number of the file or the files it includes, named by element and line: MuJoCo's
    compiler takes it with a warning that names nothing (a NaN mass became a mass from the density, a
    NaN range no limit, a NaN gear a NaN effort)."""
    for doc, name in _documents(root, file, folder):
        for el in doc.iter():
            if not isinstance(el.tag, str):
                continue
            tag = etree.QName(el).localname
            for key, value in el.attrib.items():
                tokens = value.split()
                if tokens and any(t.lower().lstrip("+-") == "nan" for t in tokens) and all(
                        t.lower().lstrip("+-") == "nan" or _is_number(t) for t in tokens):
                    label = f"<{tag}{' name=' + repr(el.get('name')) if el.get('name') else ''}> line {el.sourceline}"
                    raise E.NotANumberError(name, label, f"{key}=\"{value}\": NaN is not a number a model can have")


LFS_POINTER = b"version https://git-lfs"


def _asset_hint(root, folder: Path) -> str:
    """Why a file's meshes, height fields or textures may not load: those missing, and those that are Git LFS
    pointers (a repository cloned without `git lfs`; MuJoCo then reports 'at least 4 vertices required'
    or an STL face count, naming no LFS)."""
    docs = [d for d, _ in _documents(root, "", folder)]
    comp = next((c for d in docs for c in d.iter("compiler")), None)
    dirs = {"mesh": "meshdir", "skin": "meshdir", "hfield": "assetdir", "texture": "texturedir"}
    missing, pointers = [], []
    for tag, key in dirs.items():
        for el in (e for d in docs for e in d.iter(tag)):
            if not el.get("file"):
                continue
            sub = (comp.get(key) or comp.get("assetdir") or "") if comp is not None else ""
            f = folder / sub / el.get("file")
            if not f.is_file():
                missing.append(el.get("file"))
                continue
            try:
                with open(f, "rb") as fh:
                    if fh.read(len(LFS_POINTER)) == LFS_POINTER:
                        pointers.append(el.get("file"))
            except OSError:
                missing.append(el.get("file"))
    out = ""
    if pointers:
        out += (f"; {len(pointers)} asset file(s) are Git LFS pointers, not the data ({', '.join(pointers[:3])}"
                f"{', ...' if len(pointers) > 3 else ''}): fetch them with `git lfs pull` in their repository")
    if missing:
        out += f"; {len(missing)} asset file(s) are missing ({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''})"
    return out


def _is_number(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _degree_trap(root, model, mujoco) -> str:
    """A note when the file leaves MJCF's angle unit at its default (degrees) and every limited hinge's
    range is within +-3.2 of those degrees: ranges most likely written in radians."""
    if any(c.get("angle") for c in root.iter("compiler")):
        return ""
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    lim = [i for i in range(model.njnt) if int(model.jnt_type[i]) == hinge and model.jnt_limited[i]]
    if not lim or np.max(np.abs(model.jnt_range[lim])) > math.radians(3.2):
        return ""
    return ("every hinge range is within +-3.2 degrees: MJCF reads angles in degrees unless <compiler "
            "angle=\"radian\"/> says otherwise; if the ranges are radians, add that line")


def _names(model, kind: str, n: int) -> list[str]:
    out = []
    for i in range(n):
        name = getattr(model, kind)(i).name
        out.append(name or f"{kind}{i}")
    return out


def _effort_limits(model, mujoco, jnames: list[str]) -> dict[int, float]:
    """Joint id -> effort limit (N m or N) from actuatorfrcrange or the actuators on it."""
    out: dict[int, float] = {}
    for i in range(model.njnt):
        if model.jnt_actfrclimited[i]:
            out[i] = float(np.max(np.abs(model.jnt_actfrcrange[i])))
    from_act: dict[int, float] = {}
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            continue
        j = int(model.actuator_trnid[a, 0])
        gear = abs(float(model.actuator_gear[a, 0]))
        lims = []
        if model.actuator_forcelimited[a]:
            lims.append(gear * float(np.max(np.abs(model.actuator_forcerange[a]))))
        motor = (int(model.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
                 and int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE))
        if motor and model.actuator_ctrllimited[a]:
            lims.append(gear * abs(float(model.actuator_gainprm[a, 0])) * float(np.max(np.abs(model.actuator_ctrlrange[a]))))
        if lims:
            from_act[j] = from_act.get(j, 0.0) + min(lims)
    for j, v in from_act.items():
        out.setdefault(j, v)
    return out


def _convert(model, mujoco, file: str, name: str) -> MJCFRobot:
    HINGE, SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    FREE, BALL = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)
    bnames = _names(model, "body", model.nbody)
    jnames = _names(model, "joint", model.njnt)
    notes: list[str] = []
    kids: dict[int, list[int]] = {}
    for b in range(1, model.nbody):
        kids.setdefault(int(model.body_parentid[b]), []).append(b)

    def subtree(b: int) -> list[int]:
        out, todo = [], [b]
        while todo:
            x = todo.pop()
            out.append(x)
            todo.extend(reversed(kids.get(x, [])))
        return out

    # the root: the one child of the world whose subtree moves or has mass
    tops = kids.get(0, [])
    moving = [b for b in tops if any(model.body_jntnum[x] > 0 for x in subtree(b))]
    if len(moving) > 1:
        raise E.RootError(file, "worldbody", f"several moving bodies under the world ({', '.join(bnames[b] for b in moving)}): "
                          "gaitforge plans one robot")
    if not moving:
        massive = [b for b in tops if sum(model.body_mass[x] for x in subtree(b)) > 0]
        if len(massive) != 1:
            raise E.RootError(file, "worldbody", "no body under the world has a joint or mass" if not massive else
                              f"several bodies under the world and none moves ({', '.join(bnames[b] for b in massive)})")
        moving = massive
    rb = moving[0]
    static = [bnames[b] for b in tops if b != rb]
    if static:
        notes.append(f"bodies fixed to the world ignored (scenery): {', '.join(static)}")
    for j in range(model.njnt):
        if int(model.jnt_type[j]) == BALL:
            raise E.UnsupportedJointError(file, f"joint '{jnames[j]}'", "type='ball' is not supported "
                                          "(write it as three hinge joints)")
        if int(model.jnt_type[j]) == FREE and model.jnt_bodyid[j] != rb:
            raise E.UnsupportedJointError(file, f"joint '{jnames[j]}'", f"a free joint on body '{bnames[model.jnt_bodyid[j]]}' "
                                          "below the root is not supported (only on the root body)")
    if model.neq:
        notes.append(f"{model.neq} equality constraint(s) ignored (the tree is planned without them)")
    if model.ntendon:
        notes.append(f"{model.ntendon} tendon(s) ignored")

    # --- the root's joints -------------------------------------------------------------------
    adr, num = int(model.body_jntadr[rb]), int(model.body_jntnum[rb])
    root_joints = list(range(adr, adr + num))
    R_root = _quat_mat(model.body_quat[rb])
    anchor = np.zeros(3)
    types = [int(model.jnt_type[j]) for j in root_joints]
    damped = [jnames[j] for j in root_joints if model.dof_damping[model.jnt_dofadr[j]] or model.dof_armature[model.jnt_dofadr[j]]]
    if damped:
        notes.append(f"damping and armature of the root joints ignored: {', '.join(damped)}")
    if types == [FREE]:
        notes.append(f"free joint '{jnames[root_joints[0]]}' of body '{bnames[rb]}': the floating base")
    elif not root_joints:
        notes.append(f"root body '{bnames[rb]}' has no joint (welded to the world in MuJoCo): planned as a floating base")
    else:
        axes = [R_root @ model.jnt_axis[j] for j in root_joints]
        slides = [a for j, a in zip(root_joints, axes) if int(model.jnt_type[j]) == SLIDE]
        planar = (len(root_joints) == 3 and types[-1] == HINGE and types[:2] == [SLIDE, SLIDE]
                  and abs(abs(axes[2][1]) - 1) < 1e-9
                  and sorted(int(np.argmax(np.abs(a))) for a in slides) == [0, 2]
                  and all(abs(np.max(np.abs(a)) - 1) < 1e-9 for a in slides))
        if not planar:
            raise E.UnsupportedJointError(file, f"body '{bnames[rb]}'", "root joints " +
                                          ", ".join(f"'{jnames[j]}'" for j in root_joints) +
                                          " are not supported: give the root a <freejoint/> or the planar root "
                                          "(slide x, slide z, hinge y)")
        anchor = np.asarray(model.jnt_pos[root_joints[2]], dtype=float)
        notes.append(f"planar root joints {', '.join(jnames[j] for j in root_joints)} of body '{bnames[rb]}': "
                     "the floating base (sagittal plans move it in x, z and pitch as they do)")
        ranged = [jnames[j] for j in root_joints if model.jnt_limited[j]]
        if ranged:
            notes.append(f"the range of root joint(s) {', '.join(ranged)} ignored (the base moves freely; "
                         "--height-band bounds its height)")

    # --- the tree -----------------------------------------------------------------------------
    effort = _effort_limits(model, mujoco, jnames)
    links: dict[str, RawInertial | None] = {}
    order: list[str] = []
    joints: list[RawJoint] = []
    # the base frame: the root's, turned to world axes, but for a free root keeping the heading the file
    # gives it in the world (Menagerie's ANYmal C stands turned 180 degrees: planned in world axes, it
    # walked backwards); the plan then moves along the robot's own forward direction
    yaw = _heading(R_root) if types in ([FREE], []) else 0.0
    if abs(yaw) > 1e-9:
        notes.append(f"root body '{bnames[rb]}' is turned {math.degrees(yaw):+.0f} degrees about the vertical in "
                     "the file's world: planned along its own x axis")
    offset: dict[int, np.ndarray] = {rb: _T(anchor) @ _T(rot=R_root.T @ _rot_z(yaw))}  # link frame in the body frame
    ignored: dict[str, list[str]] = {"frictionloss": []}
    shifted = []
    # a joint no actuator drives is passive (torque 0), when the file's actuators all act on joints: one on
    # a tendon or a site may drive any joint, and then the joints are planned as driven (said below)
    on_joints = [a for a in range(model.nu) if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)]
    driven = {int(model.actuator_trnid[a, 0]) for a in on_joints}
    by_joint = model.nu > 0 and len(on_joints) == model.nu
    undriven = [j for j in range(model.njnt) if j not in root_joints and j not in driven
                and int(model.jnt_type[j]) in (HINGE, SLIDE) and not model.jnt_actfrclimited[j]]
    for b in subtree(rb):
        bname = bnames[b]
        if b != rb:
            parent = int(model.body_parentid[b])
            T_pb = np.linalg.inv(offset[parent]) @ _T(model.body_pos[b], _quat_mat(model.body_quat[b]))
            adr, num = int(model.body_jntadr[b]), int(model.body_jntnum[b])
            prev_link, prev_anchor = bnames[parent], None
            if num == 0:
                joints.append(_fixed(f"{bname}_weld", prev_link, bname, T_pb))
                offset[b] = np.eye(4)
            for k, j in enumerate(range(adr, adr + num)):
                child = bname if k == num - 1 else f"{bname}/{jnames[j]}"
                a = np.asarray(model.jnt_pos[j], dtype=float)
                origin = T_pb @ _T(a) if prev_anchor is None else _T(a - prev_anchor)
                joints.append(_moving(model, mujoco, j, jnames[j], prev_link, child, origin, effort.get(j),
                                      ignored, shifted, file, passive=by_joint and j in undriven))
                if child != bname:
                    links[child] = None
                    order.append(child)
                prev_link, prev_anchor = child, a
                offset[b] = _T(a)
        links[bname] = _inertial(model, b, offset[b])
        order.append(bname)
    for what, names in ignored.items():
        if names:
            notes.append(f"joint {what} ignored (not part of the model): {', '.join(names)}")
    if shifted:
        notes.append(f"joint ref: angles count from the model pose, so the ranges move by minus the ref (rad or m): "
                     f"{', '.join(shifted)}")
    names = [jnames[j] for j in undriven]
    listed = f"{', '.join(names[:6])}{', ...' if len(names) > 6 else ''}"
    if by_joint and undriven:
        chains = (f"; the file's {model.neq} equality constraint(s), not modelled, may be what moves them (a closed "
                  "chain): without them they hang free, so drive those in a character file") if model.neq else ""
        notes.append(f"{len(names)} joint(s) no actuator of the file drives, planned as passive (torque 0; "
                     f"[joints.NAME] passive = false in a character file drives one){chains}: {listed}")
    elif model.nu and undriven:
        notes.append(f"{len(names)} joint(s) no joint actuator of the file drives, planned as if driven (the file's "
                     f"tendon or site actuators are not modelled): {listed}")
    free = [jt.name for jt in joints if jt.type == "continuous"]
    if free:
        notes.append(f"{len(free)} hinge joint(s) without a range, planned as turning freely: {', '.join(free[:6])}"
                     f"{', ...' if len(free) > 6 else ''} (give the real stops: range=\"lo hi\" in the file, or "
                     "[joints.NAME] lower = ..., upper = ... in a character file)")
    start, key, k = _home(model, {jt.name: jt for jt in joints}, jnames)
    raw = RawRobot(name=name, file=file, links=links, link_order=tuple(order), joints=tuple(joints),
                   root=bnames[rb], notes=tuple(notes), planar_root=types not in ([FREE], []))
    return MJCFRobot(raw=raw, guessed=tuple(_guess_contacts(model, mujoco, rb, kids, bnames, offset, subtree, k)),
                     start=start, start_key=key)


def _home(model, moving: dict, jnames: list[str]) -> tuple[tuple[tuple[str, float], ...], str, int | None]:
    """The joint angles (counted from the model pose, as the ranges are) of the keyframe named 'home', or
    of the file's only keyframe, its name and index; nothing when there is none or one joint of it is
    outside its range."""
    names = [model.key(i).name for i in range(model.nkey)]
    k = names.index("home") if "home" in names else (0 if model.nkey == 1 else None)
    if k is None:
        return (), "", None
    out = []
    for j, name in enumerate(jnames):
        jt = moving.get(name)
        if jt is None or jt.type not in ("revolute", "continuous", "prismatic"):
            continue
        adr = int(model.jnt_qposadr[j])
        v = float(model.key_qpos[k, adr]) - float(model.qpos0[adr])
        if (jt.lower is not None and v < jt.lower - 1e-9) or (jt.upper is not None and v > jt.upper + 1e-9):
            return (), "", None
        out.append((name, v))
    return tuple(out), names[k] or f"key{k}", k


def _fixed(name: str, parent: str, child: str, origin: np.ndarray) -> RawJoint:
    return RawJoint(name=name, type="fixed", parent=parent, child=child, origin=origin, axis=np.array([1.0, 0, 0]),
                    lower=None, upper=None, velocity=None, effort=None, damping=0.0, mimic=False)


def _moving(model, mujoco, j: int, name: str, parent: str, child: str, origin, effort, ignored, shifted,
            file: str, passive: bool = False) -> RawJoint:
    slide = int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE)
    axis = np.asarray(model.jnt_axis[j], dtype=float)
    dof = int(model.jnt_dofadr[j])
    ref = float(model.qpos0[model.jnt_qposadr[j]])
    if float(model.dof_frictionloss[dof]) != 0.0:
        ignored["frictionloss"].append(name)
    lower = upper = None
    lo, hi = (float(v) for v in model.jnt_range[j])
    if not model.jnt_limited[j] and lo > hi:
        # autolimits reads an inverted range as none at all, and the joint would turn freely
        raise E.LimitError(file, f"joint '{name}'", f"range=\"{lo:g} {hi:g}\": its lower end is above its upper end")
    if model.jnt_limited[j]:
        lower, upper = lo - ref, hi - ref
    if ref != 0.0:
        shifted.append(f"{name} by {-ref:+.4g}")
    damping = float(model.dof_damping[dof])
    return RawJoint(name=name, type="prismatic" if slide else ("revolute" if model.jnt_limited[j] else "continuous"),
                    parent=parent, child=child, origin=origin, axis=axis / np.linalg.norm(axis),
                    lower=lower, upper=upper, velocity=None, effort=effort, damping=damping, mimic=False,
                    armature=float(model.dof_armature[dof]), passive=passive,
                    stiffness=float(model.jnt_stiffness[j]),
                    spring_ref=float(model.qpos_spring[model.jnt_qposadr[j]]) - ref)


def _inertial(model, b: int, offset: np.ndarray) -> RawInertial | None:
    m = float(model.body_mass[b])
    if m <= 0:
        return None
    T = np.linalg.inv(offset) @ _T(model.body_ipos[b], _quat_mat(model.body_iquat[b]))
    return RawInertial(mass=m, origin=T, inertia=np.diag(np.asarray(model.body_inertia[b], dtype=float)))


def _lowest_points(model, mujoco, data, g: int) -> list[np.ndarray]:
    """Candidates for the lowest point of geom ``g`` in world coordinates at the model pose: both
    ends of a capsule or cylinder, every corner of a box (none for planes and height fields)."""
    G = mujoco.mjtGeom
    t = int(model.geom_type[g])
    p = data.geom_xpos[g].copy()
    R = data.geom_xmat[g].reshape(3, 3)
    s = model.geom_size[g]
    down = np.array([0.0, 0.0, 1.0])
    if t in (int(G.mjGEOM_PLANE), int(G.mjGEOM_HFIELD)):
        return []
    if t == int(G.mjGEOM_SPHERE):
        return [p - s[0] * down]
    if t in (int(G.mjGEOM_CAPSULE), int(G.mjGEOM_CYLINDER)):
        return [p + R[:, 2] * s[1] - s[0] * down, p - R[:, 2] * s[1] - s[0] * down]
    if t == int(G.mjGEOM_ELLIPSOID):
        A = R @ np.diag(np.asarray(s) ** 2) @ R.T
        return [p - A[:, 2] / math.sqrt(A[2, 2])]
    if t == int(G.mjGEOM_BOX):
        return [p + R @ (np.array([sx, sy, sz]) * s) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    return [p - float(model.geom_rbound[g]) * down]


def _guess_contacts(model, mujoco, rb, kids, bnames, offset, subtree, key: int | None = None):
    """Leaf bodies below the root: the lowest point of their geoms (collision geoms where they have
    any), kept where it is within a quarter of the way from the lowest such point up to the COM; at the
    model pose, or at keyframe ``key``'s (the start pose)."""
    data = mujoco.MjData(model)
    if key is not None:
        data.qpos[:] = model.key_qpos[key]
    mujoco.mj_forward(model, data)
    cands = []
    for b in subtree(rb):
        if b == rb or kids.get(b):
            continue
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
        solid = [g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]]
        pts = [(pt, g) for g in (solid or geoms) for pt in _lowest_points(model, mujoco, data, g)
               if np.all(np.isfinite(pt))]
        if not pts:
            continue
        body_pos = data.xpos[b]
        low = min(pt[2] for pt, _ in pts)
        # ties (a horizontal capsule): the point farthest from the body's own frame, the limb's end
        pt, g = max(((q, g) for q, g in pts if q[2] <= low + 1e-9 * max(1.0, abs(low))),
                    key=lambda qg: float(np.linalg.norm(qg[0] - body_pos)))
        Tw = _T(data.xpos[b], data.xmat[b].reshape(3, 3)) @ offset[b]
        sole = _sole(model, mujoco, data, g)
        named = [(f"{bnames[b]}_heel", sole[0]), (f"{bnames[b]}_toe", sole[1])] if sole else [(bnames[b], pt)]
        for name, q in named:
            local = np.linalg.inv(Tw) @ np.append(q, 1.0)
            cands.append((name, bnames[b], tuple(float(x) for x in local[:3]), float(q[2])))
    if not cands:
        return []
    z_com = float(data.subtree_com[rb][2])
    z_min = min(c[3] for c in cands)
    if z_min >= z_com - 1e-6:
        return []
    limit = z_min + 0.25 * (z_com - z_min)
    return [(n, l, p) for n, l, p, z in cands if z <= limit]


def _sole(model, mujoco, data, g: int):
    """For a box foot (geom ``g``): the mid-points of the back and front edges of its face that looks most
    downward, in world coordinates (heel, toe along the world's x): a flat foot stands on both, and
    one corner, picked by a tie, stood a biped on the inner toe of one foot and the outer of the other.
    None for other shapes, or a box that is no longer than it is wide along x."""
    if int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_BOX):
        return None
    R = data.geom_xmat[g].reshape(3, 3)
    size = np.asarray(model.geom_size[g], dtype=float)
    c = data.geom_xpos[g]
    down = int(np.argmax(np.abs(R[2, :])))             # the box axis closest to vertical
    sgn = -np.sign(R[2, down]) or -1.0
    face = c + R[:, down] * size[down] * sgn           # centre of the face that looks down
    others = [i for i in range(3) if i != down]
    along = max(others, key=lambda i: abs(R[0, i]) * size[i])     # the face's axis most along world x
    across = next(i for i in others if i != along)
    if size[along] <= size[across]:
        return None
    half = R[:, along] * size[along] * (1.0 if R[0, along] >= 0 else -1.0)
    return face - half, face + half
