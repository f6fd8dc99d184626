"""Character files (NAME.toml beside a URDF or an MJCF) and the one entry point: ``load_character``.

Schema (every key optional except ``urdf`` or ``mjcf``; without ``contacts`` they are guessed as for the
bare model file, and an MJCF's 'home' keyframe is the start pose unless ``[initial]`` gives one)::

    urdf = "finger_runner.urdf"          # relative to the .toml; or mjcf = "hopper.xml" (MuJoCo MJCF;
                                         # urdf = "hopper.xml" works too: an .xml is read as MJCF,
                                         # or as a URDF when its root element is <robot>)
    name = "finger_runner"
    planar_root = true                   # the model moves only in x, z and pitch: sagittal plans only
                                         # (an MJCF's slide x, slide z, hinge y root is read as one)
    [[contacts]]
    link = "left_tip"                    # a URDF link (may be one a fixed joint attaches)
    point = [0.0, 0.0, -0.05]            # m in that link's frame (default origin)
    name = "left_foot"                   # default: the link name
    [joints.left_knee]
    kind = "knee"                        # knee | elbow | plain
    bend = "positive"                    # which way a knee bends about its axis (default positive)
    lower = 0.0; upper = 2.4; effort = 3.0; velocity = 20.0; damping = 0.01   # override the URDF
    [joints.toe]
    passive = true                       # no actuator: torque 0 (an MJCF joint no actuator drives is one)
    stiffness = 2.0; spring_ref = 0.0    # N m/rad about rad: a spring on the joint (MJCF's stiffness, springref)
    armature = 0.01                      # kg m^2: a drive's reflected rotor inertia (MJCF's armature)
    [initial]
    joints = { left_knee = 0.4 }         # rad (m for prismatic)
    base_height = 0.12                   # m; default: lowered until the lowest contact touches z = 0
    base_pitch = 0.0                     # rad
    [planning]
    plane = "sagittal"; height_band = 0.4; mu = 5.0; distance = 8.0; speed = 1.0   # height_band m; without it
                                         # half the base's height above its feet, at most 0.4 m
    nodes = 150; hm = 0.02; friction_directions = 10   # hm s; without it 20 ms for a body whose base stands
                                         # 0.4 m or more above its feet, less for a smaller one (sqrt of the size)
    max_grf = 3.0; max_loading_rate = 60.0   # body weights, body weights per second (0: no limit);
                                         # without max_grf 3 on one or two limbs, else 5 shared
    load_share = 0.5                     # every contact carries >= 0.5 of an equal split (default 0: no rule)
    max_froude = 0.4                     # a reach's mean speed at most sqrt(0.4 g L), L its base height (0: no limit)
    swing_clearance = 1.0                # feet lift off and touch down at least at this slope (default 0: no rule)
    energy = false                       # no second stage lowering the effort at the first stage's eps (default true)
    symmetric = false                    # cycles: not mirrored (default: the second half period mirrors the
                                         # first whenever the body is its own mirror image)
"""
from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from urdf_io import errors as E
from urdf_io.build import ContactSpec, JointOverride, base_link, build_morphology
from urdf_io.morphology import Morphology, PlanningDefaults
from urdf_io.urdf_reader import RawRobot, read_robot

MODEL_SUFFIXES = (".urdf", ".xml")  # URDF, MuJoCo MJCF


def _head(path: Path) -> bytes:
    """The first 4 kB of a file (b"" if it cannot be read): enough to see its root element."""
    try:
        with open(path, "rb") as fh:
            return fh.read(4096)
    except OSError:
        return b""


def _urdf_in_xml(path: Path) -> bool:
    """Whether an .xml file is a URDF (its root element <robot>, no <mujoco>): read as one."""
    head = _head(path)
    return b"<robot" in head and b"<mujoco" not in head


def _as_mjcf(path: Path) -> bool:
    return path.suffix.lower() == ".xml" and not _urdf_in_xml(path)


def read_model(path: Path, *, guess: bool = True,
               start: bool = True) -> tuple[RawRobot, list[ContactSpec], dict[str, float]]:
    """A URDF, or an MJCF (.xml, compiled by MuJoCo; an .xml whose root is <robot> is a URDF), as a
    RawRobot; with ``guess``, the contacts guessed for it (else []); with ``start``, the start pose its
    file gives (an MJCF's home keyframe, said in the RawRobot's notes; else {})."""
    if not _as_mjcf(path):
        raw = read_robot(path)
        return raw, guess_contacts(raw) if guess else [], {}

    from urdf_io.mjcf_reader import read_mjcf

    mj = read_mjcf(path)
    raw = mj.raw
    if start and mj.start_key:
        raw = replace(raw, notes=raw.notes + (f"start pose from keyframe '{mj.start_key}' (contacts guessed in "
                                              "that pose)",))
    return (raw, [ContactSpec(link=l, point=p, name=n) for n, l, p in mj.guessed] if guess else [],
            dict(mj.start) if start else {})

TOP_KEYS = {"urdf", "mjcf", "name", "contacts", "joints", "initial", "planning", "planar_root"}
CONTACT_KEYS = {"link", "point", "name"}
JOINT_KEYS = {"kind", "bend", "lower", "upper", "effort", "velocity", "damping", "passive", "stiffness", "spring_ref",
              "armature"}
INITIAL_KEYS = {"joints", "base_height", "base_pitch"}
PLANNING_TYPES = {"plane": str, "height_band": float, "mu": float, "distance": float, "speed": float,
                  "nodes": int, "hm": float, "friction_directions": int, "max_grf": float,
                  "max_loading_rate": float, "load_share": float, "max_froude": float, "swing_clearance": float,
                  "energy": bool, "symmetric": bool, "terrain": dict}
TERRAIN_KINDS = ("flat", "slope", "stairs", "heightmap")
POSITIVE_PLANNING = {"mu": "a friction coefficient", "hm": "the nominal step, s",
                     "max_grf": "body weights per contact; leave it out for the default",
                     "height_band": "m the base may move up or down; leave it out for the default"}


def characters_dir() -> Path:
    """Where bundled characters live: ``$GAITFORGE_CHARACTERS`` if set, else ``characters/`` of a
    checkout, else the copy an installed wheel carries as ``gaitforge/characters``."""
    env = os.environ.get("GAITFORGE_CHARACTERS")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[1] / "characters"
    if checkout.is_dir():
        return checkout
    import importlib.util

    spec = importlib.util.find_spec("gaitforge")
    for loc in (spec.submodule_search_locations or []) if spec else []:
        if (Path(loc) / "characters").is_dir():
            return Path(loc) / "characters"
    return checkout


def bundled_characters() -> list[str]:
    d = characters_dir()
    return sorted(p.name for p in d.iterdir() if (p / f"{p.name}.toml").is_file()) if d.is_dir() else []


def resolve(character: str | Path) -> Path:
    """A bundled name, a .toml, a .urdf, an MJCF .xml or a folder -> the file to load.

    A folder gives its NAME.toml, else its one .toml, else its one model file; a folder holding several
    candidates and no NAME.toml is refused with their names (which one is meant is the user's call)."""
    p = Path(character)
    if p.suffix.lower() in (".toml", *MODEL_SUFFIXES) and p.is_file():
        return p
    if p.is_dir():
        if (p / f"{p.name}.toml").is_file():
            return p / f"{p.name}.toml"
        tomls = [c for c in p.glob("*.toml") if c.name != "servos.toml"]      # a servo map is no character
        for found in (tomls, list(p.glob("*.urdf")), [c for c in p.glob("*.xml") if _is_mjcf(c)]):
            found = sorted(c for c in found if c.is_file())
            if len(found) == 1:
                return found[0]
            if found:
                names = ", ".join(c.name for c in found[:6]) + (", ..." if len(found) > 6 else "")
                raise E.CharacterNotFoundError(character, "character", f"the folder holds {len(found)} candidates "
                                               f"({names}) and no {p.name}.toml: name the file")
    d = characters_dir() / str(character)
    if (d / f"{d.name}.toml").is_file():
        return d / f"{d.name}.toml"
    known = ", ".join(bundled_characters()) or "none"
    env = os.environ.get("GAITFORGE_CHARACTERS")
    where = "" if not env else (f"; GAITFORGE_CHARACTERS={env} names the bundled set" + ("" if Path(env).is_dir()
                                                                                          else ", and is no folder"))
    raise E.CharacterNotFoundError(character, "character", f"no such file, folder or bundled character "
                                   f"(bundled: {known}{where})")


def _is_mjcf(path: Path) -> bool:
    """Whether an .xml file's root element is <mujoco> (a folder's package.xml or launch file is not)."""
    return b"<mujoco" in _head(path)


def _sibling_names(sibling: Path, model: Path) -> bool | None:
    """Whether the character file ``sibling`` names ``model`` as its URDF or MJCF (None: it cannot be read
    here, so ``load_toml`` reports why)."""
    try:
        doc = tomllib.loads(sibling.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None
    ref = doc.get("mjcf", doc.get("urdf"))
    if not isinstance(ref, str):
        return None
    try:
        return (sibling.parent / ref).resolve() == model.resolve()
    except OSError:
        return None


def load_character(character: str | Path) -> Morphology:
    """Load a character by bundled name or path (.toml, or a .urdf or MJCF .xml with or without a
    sibling .toml). A sibling NAME.toml is used only when it names this model file (and the model
    says so in its warnings); one that names another model is ignored, with a warning."""

    path = resolve(character)
    if path.suffix.lower() in MODEL_SUFFIXES:
        sibling = path.with_suffix(".toml")
        note = None
        if sibling.is_file():
            names = _sibling_names(sibling, path)
            if names is None or names:
                m = load_toml(sibling)
                return replace(m, warnings=m.warnings + (f"using the character file {sibling.name} beside "
                                                         f"{path.name}",))
            note = (f"{sibling.name} beside {path.name} describes another model file, so it is not used "
                    f"(name it to load it)")
        m = _load_bare(path)
        if path.suffix.lower() == ".xml" and _urdf_in_xml(path):
            note = " ".join(filter(None, (note, f"{path.name} is a URDF (its root element is <robot>): read as one")))
        return replace(m, warnings=m.warnings + (note,)) if note else m
    return load_toml(path)


def _load_bare(path: str | Path, contacts: list[ContactSpec] | None = None) -> Morphology:
    """A model file without a character file: contacts guessed when not given, the file's start pose."""
    raw, guessed, start = read_model(Path(path), guess=contacts is None)
    return _with_guess_note(build_morphology(raw, name=Path(path).stem, contacts=guessed if contacts is None else contacts,
                                             initial_joints=start or None, source=str(Path(path).resolve())),
                            contacts is None)


def load_mjcf(path: str | Path, contacts: list[ContactSpec] | None = None) -> Morphology:
    """A bare MuJoCo MJCF: contacts are guessed (the lowest ends of leaf bodies' geoms, a box foot's heel
    and toe) when not given; a keyframe named 'home' (or the only one) is the start pose."""
    return _load_bare(path, contacts)


def _with_guess_note(m: Morphology, guessed: bool, why: str = "no character file") -> Morphology:
    if not guessed:
        return m

    w = (f"{why}: contacts guessed at {', '.join(c.name for c in m.contacts)}" if m.contacts else
         f"{why} and no leaf link below the base: no contacts (write a NAME.toml beside it)")
    return replace(m, warnings=m.warnings + (w,))


def load_urdf(path: str | Path, contacts: list[ContactSpec] | None = None) -> Morphology:
    """A bare URDF: contacts are guessed (the far end of each leaf body below the base) when not given."""
    return _load_bare(path, contacts)


def guess_contacts(raw: RawRobot) -> list[ContactSpec]:
    """Leaf links (not rigidly part of the base) whose far end is among the lowest at the zero pose:
    within a quarter of the way from the lowest end up to the centre of mass. The far end is the link
    origin plus twice its COM offset (the end of a uniform segment), or the link origin for a
    massless link (a foot frame)."""
    parents = {j.child: j for j in raw.joints}
    has_kids = {j.parent for j in raw.joints}
    base, dropped, _ = base_link(raw)
    world: dict[str, np.ndarray] = {base: np.eye(4)} | dict(dropped)

    def T(link: str) -> np.ndarray:
        chain = []
        while link not in world:
            chain.append(link)
            j = parents.get(link)
            if j is None:
                world[link] = np.eye(4)
                chain.pop()
                break
            link = j.parent
        for l in reversed(chain):
            world[l] = world[parents[l].parent] @ parents[l].origin
        return world[chain[0]] if chain else world[link]

    def on_base(link: str) -> bool:
        while link != base:
            j = parents.get(link)
            if j is None or j.type != "fixed":
                return False
            link = j.parent
        return True

    cands = []
    for link in raw.link_order:
        if link in has_kids or on_base(link) or link == raw.root or link in dict(dropped):
            continue
        ine = raw.links.get(link)
        point = 2 * ine.origin[:3, 3] if ine is not None else np.zeros(3)
        wz = (T(link)[:3, :3] @ point + T(link)[:3, 3])[2]
        cands.append((link, point, float(wz)))
    if not cands:
        return []
    # the lowest ends: within a quarter of the way from the lowest end up to the centre of mass
    # (feet, not hands hanging at the hips), and below the centre of mass in any case
    masses = [(ine.mass, (T(l) @ ine.origin)[2, 3]) for l, ine in raw.links.items() if ine is not None]
    total = sum(mm for mm, _ in masses)
    z_com = sum(mm * z for mm, z in masses) / total if total > 0 else T(base)[2, 3]
    z_min = min(wz for _, _, wz in cands)
    if z_min >= z_com - 1e-6:
        return []
    limit = z_min + 0.25 * (z_com - z_min)
    return [ContactSpec(link=l, point=tuple(float(x) for x in p), name=l) for l, p, wz in cands if wz <= limit]


def _num(v, file, where) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise E.CharacterFileError(file, where, f"{v!r} is not a number")
    if not math.isfinite(v):
        raise E.CharacterFileError(file, where, f"{v!r} is not finite")
    return float(v)


def _unknown(keys, allowed, file, where):
    bad = sorted(set(keys) - allowed)
    if bad:
        raise E.CharacterFileError(file, where, f"unknown key(s) {', '.join(bad)}; allowed: {', '.join(sorted(allowed))}")


def _terrain_table(v, file, base: Path) -> tuple[tuple[str, object], ...]:
    """``[planning] terrain = {kind = "slope", angle = 10, ...}`` as plain (key, value) pairs: kind one of
    TERRAIN_KINDS, every other value a number or (``file``) a path, made absolute from the character
    file's folder. The planner checks the fields of each kind (planner.terrain)."""
    if not isinstance(v, dict):
        raise E.CharacterFileError(file, "planning.terrain", f"must be a table such as {{kind = \"slope\", angle = 10}}, not {v!r}")
    kind = v.get("kind", "flat")
    if kind not in TERRAIN_KINDS:
        raise E.CharacterFileError(file, "planning.terrain.kind", f"{kind!r} is not one of {', '.join(TERRAIN_KINDS)}")
    out = {"kind": kind}
    for key, val in v.items():
        if key == "kind":
            continue
        if key == "file":
            if not isinstance(val, str) or not val:
                raise E.CharacterFileError(file, "planning.terrain.file", f"{val!r} is not a file name")
            p = Path(val)
            out[key] = str(p if p.is_absolute() else (base / p).resolve())
        else:
            out[key] = _num(val, file, f"planning.terrain.{key}")
    return tuple(sorted(out.items()))


def load_toml(path: str | Path) -> Morphology:
    path = Path(path)
    file = str(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise E.CharacterNotFoundError(file, "file", "no such character file") from None
    except OSError as e:
        raise E.CharacterFileError(file, "file", f"cannot read it: {e.strerror or e}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise E.CharacterFileError(file, "document", f"not valid TOML: {e}") from None
    _unknown(doc, TOP_KEYS, file, "top level")
    if "urdf" in doc and "mjcf" in doc:
        raise E.CharacterFileError(file, "mjcf", "give either 'urdf' or 'mjcf', not both")
    key = "mjcf" if "mjcf" in doc else "urdf"
    if key not in doc or not isinstance(doc[key], str):
        raise E.CharacterFileError(file, "urdf", "the key 'urdf' (path of the URDF, relative to this file) or "
                                   "'mjcf' (path of a MuJoCo MJCF .xml) is required")
    if "\x00" in doc[key]:
        raise E.CharacterFileError(file, key, "the path holds a NUL character")
    urdf_path = (path.parent / doc[key]).resolve()
    if not urdf_path.is_file():
        raise E.CharacterFileError(file, key, f"'{doc[key]}' does not exist ({urdf_path})")
    if key == "mjcf" and urdf_path.suffix.lower() != ".xml":
        raise E.CharacterFileError(file, key, f"'{doc[key]}' is not an MJCF .xml file")
    guess = "contacts" not in doc        # guessed as for the bare model file, and said so
    if not guess and not isinstance(doc["contacts"], list):
        raise E.CharacterFileError(file, "contacts", "must be [[contacts]] tables (link = ..., point = [x, y, z]); "
                                   "leave them out to have them guessed")
    contacts = []
    for i, c in enumerate(doc.get("contacts", [])):
        where = f"contacts[{i}]"
        if not isinstance(c, dict):
            raise E.CharacterFileError(file, where, f"must be a table with link and point, not {c!r}")
        _unknown(c, CONTACT_KEYS, file, where)
        if not isinstance(c.get("link"), str):
            raise E.CharacterFileError(file, where, f"needs link = \"LINK\" (got {c.get('link')!r})")
        pt = c.get("point", [0.0, 0.0, 0.0])
        if not isinstance(pt, list) or len(pt) != 3:
            raise E.ContactError(file, where + ".point", f"{pt!r} must be a list of 3 numbers (m)")
        pt = tuple(_num(v, file, where + ".point") for v in pt)
        cname = c.get("name", c["link"])
        if not isinstance(cname, str) or not cname:
            raise E.CharacterFileError(file, where + ".name", f"{cname!r} is not a non-empty string")
        contacts.append(ContactSpec(link=c["link"], point=pt, name=cname))
    if not contacts and not guess:
        raise E.CharacterFileError(file, "contacts", "at least one contact is required (leave the key out to "
                                   "have them guessed)")
    overrides = {}
    joints = doc.get("joints", {})
    if not isinstance(joints, dict):
        raise E.CharacterFileError(file, "joints", f"must be a table of [joints.NAME] tables, not {joints!r}")
    for jn, spec in joints.items():
        where = f"joints.{jn}"
        if not isinstance(spec, dict):
            raise E.CharacterFileError(file, where, f"must be a table, not {spec!r}")
        _unknown(spec, JOINT_KEYS, file, where)
        kind = spec.get("kind", "plain")
        if kind not in ("knee", "elbow", "plain"):
            raise E.CharacterFileError(file, where + ".kind", f"'{kind}' is not knee, elbow or plain")
        bend = spec.get("bend", "positive")
        if bend not in ("positive", "negative"):
            raise E.CharacterFileError(file, where + ".bend", f"'{bend}' is not positive or negative")
        kw = {k: _num(spec[k], file, f"{where}.{k}")
              for k in ("lower", "upper", "effort", "velocity", "damping", "stiffness", "spring_ref", "armature")
              if k in spec}
        for k in ("effort", "velocity", "damping", "stiffness", "armature"):
            if k in kw and kw[k] < 0:
                raise E.LimitError(file, f"{where}.{k}", f"{kw[k]} is negative")
        if "passive" in spec:
            if not isinstance(spec["passive"], bool):
                raise E.CharacterFileError(file, where + ".passive", f"{spec['passive']!r} is not true or false")
            if spec["passive"] and kw.get("effort"):
                raise E.CharacterFileError(file, where, "a passive joint has no actuator: give passive = true or an "
                                           "effort, not both")
            kw["passive"] = spec["passive"]
        overrides[jn] = JointOverride(kind=kind, bend=1 if bend == "positive" else -1, **kw)
    initial = doc.get("initial", {})
    if not isinstance(initial, dict):
        raise E.CharacterFileError(file, "initial", f"must be a table, not {initial!r}")
    _unknown(initial, INITIAL_KEYS, file, "initial")
    init_joints = initial.get("joints", {})
    if not isinstance(init_joints, dict):
        raise E.CharacterFileError(file, "initial.joints", f"must be a table of joint = angle, not {init_joints!r}")
    init_joints = {k: _num(v, file, f"initial.joints.{k}") for k, v in init_joints.items()}
    base_h = _num(initial["base_height"], file, "initial.base_height") if "base_height" in initial else None
    if base_h is not None and base_h <= 0:
        raise E.CharacterFileError(file, "initial.base_height", f"{initial['base_height']!r}: the base's height above "
                                   "the ground must be positive (m); leave it out to lower the base onto its feet")
    base_p = _num(initial.get("base_pitch", 0.0), file, "initial.base_pitch")
    planning = doc.get("planning", {})
    if not isinstance(planning, dict):
        raise E.CharacterFileError(file, "planning", f"must be a table, not {planning!r}")
    _unknown(planning, set(PLANNING_TYPES), file, "planning")
    pk = {}
    for k, typ in PLANNING_TYPES.items():
        if k not in planning:
            continue
        v = planning[k]
        if typ is dict:
            pk[k] = _terrain_table(v, file, path.parent)
        elif typ is bool:
            if not isinstance(v, bool):
                raise E.CharacterFileError(file, f"planning.{k}", f"{v!r} is not true or false")
            pk[k] = v
        elif typ is str:
            if v not in ("sagittal", "3d"):
                raise E.CharacterFileError(file, f"planning.{k}", f"'{v}' is not sagittal or 3d")
            pk[k] = v
        elif typ is int:
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise E.CharacterFileError(file, f"planning.{k}", f"{v!r} is not a positive integer")
            pk[k] = v
        else:
            pk[k] = _num(v, file, f"planning.{k}")
            if pk[k] < 0:
                raise E.CharacterFileError(file, f"planning.{k}", f"{v!r} is negative")
            if k in POSITIVE_PLANNING and pk[k] == 0:
                raise E.CharacterFileError(file, f"planning.{k}", f"{v!r}: must be positive ({POSITIVE_PLANNING[k]})")
            if k == "swing_clearance" and pk[k] > 10:
                raise E.CharacterFileError(file, f"planning.{k}", f"{v!r} is above 10 (a lift-off slope: rise per "
                                           "metre a foot travels along the ground over a step)")
            if k == "load_share" and pk[k] > 1:
                raise E.CharacterFileError(file, f"planning.{k}", f"{v!r} is above 1 (the share of an equal split "
                                           "of the body weight each contact carries)")
    raw, guessed, start = read_model(urdf_path, guess=guess, start=not init_joints)   # [initial] wins
    if "planar_root" in doc:
        if not isinstance(doc["planar_root"], bool):
            raise E.CharacterFileError(file, "planar_root", f"{doc['planar_root']!r} is not true or false")
        if raw.planar_root and not doc["planar_root"]:
            raise E.CharacterFileError(file, "planar_root", f"the root of '{doc[key]}' moves only in x, z and pitch "
                                       "(a planar root): it cannot be false")
        raw = replace(raw, planar_root=doc["planar_root"])
    if guess:
        contacts = guessed
    init_joints = init_joints or start
    name = doc.get("name", path.stem)
    if "name" in doc and not (isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}", name) and ".." not in name):
        raise E.CharacterFileError(file, "name", f"{name!r} must be a plain name (letters, digits, '_', '-', '.'; "
                                   "no path separators): it names the output folder runs/NAME")
    return _with_guess_note(build_morphology(raw, name=str(name), contacts=contacts, overrides=overrides,
                                             initial_joints=init_joints, initial_base_height=base_h,
                                             initial_base_pitch=base_p, planning=PlanningDefaults(**pk),
                                             source=str(path.resolve()), character_file=file), guess,
                            "no [[contacts]] in the character file")
