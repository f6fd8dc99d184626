"""The sweep spec (SPEC.toml): a base character, plan settings and the axes that vary.

    character = "finger_runner"        # bundled name, or a path (relative to this file)
    mode = "grid"                      # grid: the product of every vary's values | random: `samples` draws
    samples = 20                       # random: number of designs
    seed = 0                           # random: the generator's seed (same seed, same designs)
    verify = false                     # also replay each converged plan in MuJoCo (the 'sim' extra)
    map = ["leg_scale", "payload"]     # the two axes of map.png (default: the first two)
    [plan]                             # plan settings: a character file's [planning] keys (plane, mu,
    task = "reach"                     # distance, nodes, ...) and PlanSettings' (task, integrator,
    distance = 1.0                     # max_iter, max_time, effort_fraction, ...)
    [[vary]]
    name = "leg_scale"                 # its column in results.csv
    kind = "scale_length"              # scale_length | scale_mass | payload | effort_scale | mu | speed | servo
    links = ["left_upper", "left_lower"]   # scale_length / scale_mass: these bodies (default all)
    values = [0.8, 1.0, 1.25]          # grid; random: values to draw from, or range = [lo, hi] (uniform)

payload: ``link`` (required), kg at its frame origin; effort_scale and servo: ``joints`` (default all);
servo: model names of hw_export's table (effort 80% of stall torque, velocity 90% of no-load speed);
speed: the cycle task's speed (m/s), needs ``task = "cycle"``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from gaitforge.sweep.errors import SweepSpecError
from planner.settings import PlanSettings

KINDS = ("scale_length", "scale_mass", "payload", "effort_scale", "mu", "speed", "servo")
TOP_KEYS = {"character", "mode", "samples", "seed", "verify", "map", "plan", "vary"}
VARY_KEYS = {"name", "kind", "values", "range", "links", "link", "joints"}
TARGET_KEY = {"scale_length": "links", "scale_mass": "links", "payload": "link", "effort_scale": "joints",
              "servo": "joints", "mu": None, "speed": None}
# [plan] keys: a character file's [planning] names (plane for PlanSettings.mode, energy for
# PlanSettings.energy_stage) and PlanSettings' fields
# that a TOML value can give; `mode` (the plane) and the debugging ones are left out
_NOT_PLAN = {"mode", "verbose", "ipopt_options", "terrain", "goal"}   # terrain, goal: not TOML scalars
PLAN_FIELDS = {f.name: f for f in fields(PlanSettings) if f.name not in _NOT_PLAN}
OPTIONAL_FLOAT = {"period", "max_grf", "max_loading_rate", "max_time", "max_froude"}
OPTIONAL_STR = {"coarse_integrator"}


@dataclass(frozen=True)
class Vary:
    """One axis of a sweep: ``values`` (grid, or a random draw among them) or ``range`` (random, uniform);
    ``targets``: the bodies (scale_length, scale_mass), the one body (payload) or the joints (effort_scale,
    servo) it acts on, None for all (or for mu and speed)."""

    name: str
    kind: str
    values: tuple = ()
    range: tuple[float, float] | None = None
    targets: tuple[str, ...] | None = None

    @property
    def numeric(self) -> bool:
        return self.kind != "servo"


@dataclass(frozen=True)
class SweepSpec:
    """A parsed spec: ``character`` as load_character takes it; ``plan`` the [plan] items."""

    path: str
    character: str
    plan: tuple[tuple[str, object], ...]
    varies: tuple[Vary, ...]
    mode: str = "grid"
    samples: int = 0
    seed: int = 0
    verify: bool = False
    map_axes: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.varies)


def _err(path, field: str, msg: str) -> SweepSpecError:
    return SweepSpecError(f"{path}: {field}: {msg}")


def _number(v, path, field) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(path, field, f"{v!r} is not a finite number")
    return float(v)


def _names(v, path, field) -> tuple[str, ...]:
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
        raise _err(path, field, f"{v!r} must be a non-empty list of names")
    return tuple(v)


def _check_value(kind: str, v, path, field):
    """A vary value, checked for its kind."""
    if kind == "servo":
        from hw_export.models import MODELS

        if not isinstance(v, str) or v not in MODELS:
            raise _err(path, field, f"{v!r} is not a servo model of hw_export's table ({', '.join(MODELS)})")
        return v
    x = _number(v, path, field)
    if kind == "payload" and x < 0:
        raise _err(path, field, f"{v!r}: a payload must be >= 0 kg")
    if kind != "payload" and x <= 0:
        raise _err(path, field, f"{v!r}: a value of {kind} must be > 0")
    return x


def _vary(i: int, d, path, mode: str, seen: set) -> Vary:
    where = f"vary[{i}]"
    if not isinstance(d, dict):
        raise _err(path, where, f"must be a [[vary]] table, not {d!r}")
    bad = sorted(set(d) - VARY_KEYS)
    if bad:
        raise _err(path, f"{where}.{bad[0]}", f"unknown key; a vary has {', '.join(sorted(VARY_KEYS))}")
    name = d.get("name")
    if not isinstance(name, str) or not name.strip() or any(c in name for c in ',\n"'):
        raise _err(path, f"{where}.name", f"{name!r} must be a column name (no commas, quotes or newlines)")
    where = f"vary[{i}] ({name})"
    if name in seen:
        raise _err(path, f"{where}.name", "two [[vary]] tables have this name")
    seen.add(name)
    kind = d.get("kind")
    if kind not in KINDS:
        raise _err(path, f"{where}.kind", f"{kind!r} is not one of {', '.join(KINDS)}")
    target_key = TARGET_KEY[kind]
    for k in ("links", "link", "joints"):
        if k in d and k != target_key:
            raise _err(path, f"{where}.{k}", f"a {kind} vary takes " + (f"'{target_key}'" if target_key else
                                                                         "no links or joints"))
    targets = None
    if target_key == "link":
        if not isinstance(d.get("link"), str) or not d["link"]:
            raise _err(path, f"{where}.link", "a payload needs link = \"BODY\" (where the mass sits)")
        targets = (d["link"],)
    elif target_key in d:
        targets = _names(d[target_key], path, f"{where}.{target_key}")
    values, rng = (), None
    if "values" in d:
        vs = d["values"]
        if not isinstance(vs, list) or not vs:
            raise _err(path, f"{where}.values", f"{vs!r} must be a non-empty list")
        values = tuple(_check_value(kind, v, path, f"{where}.values[{j}]") for j, v in enumerate(vs))
        if len(set(values)) != len(values):
            raise _err(path, f"{where}.values", f"{vs!r} repeats a value")
    if "range" in d:
        if mode != "random":
            raise _err(path, f"{where}.range", "a range is for mode = \"random\"; a grid takes values = [...]")
        if "values" in d:
            raise _err(path, f"{where}.range", "give values or range, not both")
        r = d["range"]
        if kind == "servo" or not isinstance(r, list) or len(r) != 2:
            raise _err(path, f"{where}.range", f"{r!r} must be [low, high]" + (" (a servo vary takes values)"
                                                                               if kind == "servo" else ""))
        lo, hi = (_check_value(kind, v, path, f"{where}.range") for v in r)
        if not lo < hi:
            raise _err(path, f"{where}.range", f"{r!r}: low must be below high")
        rng = (lo, hi)
    if not values and rng is None:
        raise _err(path, f"{where}.values", "missing: give values = [...]" + (" or range = [low, high]"
                                                                              if mode == "random" else ""))
    return Vary(name=name, kind=kind, values=values, range=rng, targets=targets)


def _plan_items(d, path) -> tuple[tuple[str, object], ...]:
    if not isinstance(d, dict):
        raise _err(path, "plan", f"must be a table, not {d!r}")
    out = []
    for k, v in d.items():
        field = f"plan.{k}"
        if k == "plane":
            if v not in ("sagittal", "3d"):
                raise _err(path, field, f"{v!r} is not sagittal or 3d")
            out.append(("mode", v))
            continue
        if k == "energy":                                # a character file's name for energy_stage
            k = "energy_stage"
        if k not in PLAN_FIELDS:
            hint = " (the plane is plan.plane)" if k == "mode" else ""
            raise _err(path, field, f"unknown plan setting{hint}; known: plane, {', '.join(sorted(PLAN_FIELDS))}")
        default = PLAN_FIELDS[k].default
        if k in OPTIONAL_FLOAT:
            v = _number(v, path, field)
            if k == "max_froude" and v == 0:
                v = None                                 # 0: no speed limit, as in a character file
        elif k in OPTIONAL_STR or isinstance(default, str):
            if not isinstance(v, str):
                raise _err(path, field, f"{v!r} is not a string")
        elif isinstance(default, bool):
            if not isinstance(v, bool):
                raise _err(path, field, f"{v!r} is not true or false")
        elif isinstance(default, int):
            if isinstance(v, bool) or not isinstance(v, int):
                raise _err(path, field, f"{v!r} is not an integer")
        else:
            v = _number(v, path, field)
        out.append((k, v))
    return tuple(out)


def _character(c, path: Path) -> str:
    if not isinstance(c, str) or not c:
        raise _err(path, "character", f"{c!r}: give a bundled name or a path to a .toml, .urdf or .xml")
    rel = path.parent / c
    return str(rel) if (("/" in c or Path(c).suffix) and rel.exists()) else c


def load_spec(path: str | Path) -> SweepSpec:
    """Parse and check SPEC.toml (the character's bodies and joints are checked by ``design.check``)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _err(path, "file", "no such sweep spec") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise _err(path, "document", f"not valid TOML: {e}") from None
    bad = sorted(set(doc) - TOP_KEYS)
    if bad:
        raise _err(path, bad[0], f"unknown key; a spec has {', '.join(sorted(TOP_KEYS))}")
    if "character" not in doc:
        raise _err(path, "character", "missing: the base character (bundled name or path)")
    character = _character(doc["character"], path)
    mode = doc.get("mode", "grid")
    if mode not in ("grid", "random"):
        raise _err(path, "mode", f"{mode!r} is not grid or random")
    samples = doc.get("samples", 0)
    if mode == "random":
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise _err(path, "samples", f"{samples!r}: mode = \"random\" needs samples = N (a positive integer)")
    elif "samples" in doc:
        raise _err(path, "samples", "samples is for mode = \"random\"")
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(path, "seed", f"{seed!r} is not a non-negative integer")
    verify = doc.get("verify", False)
    if not isinstance(verify, bool):
        raise _err(path, "verify", f"{verify!r} is not true or false")
    plan = _plan_items(doc.get("plan", {}), path)
    vs = doc.get("vary")
    if not isinstance(vs, list) or not vs:
        raise _err(path, "vary", "at least one [[vary]] table (name, kind, values) is required")
    seen: set = set()
    varies = tuple(_vary(i, d, path, mode, seen) for i, d in enumerate(vs))
    task = dict(plan).get("task", PlanSettings.task)
    for i, v in enumerate(varies):
        if v.name in RESULT_COLUMNS:
            raise _err(path, f"vary[{i}] ({v.name}).name", "is a results column; choose another name")
        if v.kind == "speed" and task != "cycle":
            raise _err(path, f"vary[{i}] ({v.name}).kind", "speed is the cycle task's: set plan.task = \"cycle\"")
    m = doc.get("map")
    if m is None:
        map_axes = tuple(v.name for v in varies[:2])
    else:
        if not isinstance(m, list) or len(m) != 2 or not all(isinstance(x, str) for x in m) or m[0] == m[1]:
            raise _err(path, "map", f"{m!r} must name two different vary axes")
        for x in m:
            if x not in seen:
                raise _err(path, "map", f"'{x}' is not the name of a [[vary]] (names: {', '.join(v.name for v in varies)})")
        map_axes = tuple(m)
    return SweepSpec(path=str(path), character=character, plan=plan, varies=varies, mode=mode,
                     samples=samples if mode == "random" else 0, seed=seed, verify=verify, map_axes=map_axes)


# results.csv: the vary columns by name, then these (DESIGN.md), then what a reader needs to trace a row
RESULT_COLUMNS = ("converged", "solve_s", "cost_of_transport", "peak_torque_ratio", "peak_grf_bw", "verified",
                  "worker", "plan_dir", "design", "reason", "iterations", "mass_kg", "distance_m")
