"""The designs of a sweep: its grid (or random draws), each design's variant Morphology and plan
settings, and the content hash that keys it in results.csv. Pure functions."""
from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass

import numpy as np

from gaitforge.sweep.errors import SweepSpecError
from gaitforge.sweep.spec import SweepSpec, Vary
from planner.errors import PlannerInputError
from planner.errors import TerrainError
from planner.plan import body_band, body_grf, body_step
from planner.settings import PlanSettings
from urdf_io import variants
from urdf_io.errors import VariantError
from urdf_io.morphology import Morphology

# a servo vary plans within 80% of its stall torque and 90% of its no-load speed, as `plan --servos` does
from gaitforge.cmd_plan import SPEED_DERATE, TORQUE_DERATE, _froude, loading_rate, speed_limit_fit, terrain_of  # noqa: E402


@dataclass(frozen=True)
class Design:
    """One design: ``values`` (vary name, value) in the spec's order; ``key`` its content hash."""

    values: tuple[tuple[str, object], ...]
    key: str

    def label(self) -> str:
        return " ".join(f"{n}={v:g}" if isinstance(v, float) else f"{n}={v}" for n, v in self.values)


def base_settings(spec: SweepSpec, m: Morphology) -> PlanSettings:
    """The character's planning defaults, overridden by the spec's [plan] (cycle: 40 nodes by default,
    as `gaitforge plan --cycle`; a character file without hm gets the base character's step for its size,
    planner.plan.body_step, for every design, one without height_band its band, planner.plan.body_band, and
    one without max_grf its force cap, planner.plan.body_grf;
    max_loading_rate 0 is no limit, and none by default with solver fatrop, as on the command line). The contact rules are the settings' defaults, also for a servo
    vary (`gaitforge plan --servos` keeps the first round's; give them in [plan] to match it)."""
    d = m.planning
    plan = dict(spec.plan)
    plan["max_loading_rate"] = loading_rate(plan.get("max_loading_rate"), d.max_loading_rate,
                                            plan.get("solver", PlanSettings.solver))
    froude = plan.pop("max_froude", d.max_froude)
    try:
        terrain = terrain_of(m, None)            # the character file's, as gaitforge plan without --terrain
    except TerrainError as e:
        raise SweepSpecError(f"{spec.path}: character: {e}") from None
    hm = d.hm if d.hm is not None else body_step(m, d.plane, terrain)
    band = d.height_band if d.height_band is not None else body_band(m, d.plane, terrain)
    s = PlanSettings(distance=d.distance, speed=d.speed, nodes=d.nodes, hm=hm, mu=d.mu,
                     friction_directions=d.friction_directions, mode=d.plane, height_band=band,
                     max_grf=d.max_grf if d.max_grf is not None else body_grf(m), load_share=d.load_share,
                     swing_clearance=d.swing_clearance, energy_stage=d.energy, terrain=terrain,
                     max_froude=_froude(froude))
    if plan.get("task") == "cycle" and "nodes" not in plan:
        plan["nodes"] = 40
    try:
        s = s.with_(**plan).validate()
        # the speed limit, as gaitforge plan fits it
        s, _ = speed_limit_fit(m, s, nodes_given="nodes" in plan, froude_given="max_froude" in spec.plan,
                               way_out="plan a shorter distance, or give [plan] nodes, or max_froude = 0 for no "
                                       "speed limit")
        return s
    except PlannerInputError as e:
        raise SweepSpecError(f"{spec.path}: plan: {e}") from None


def check_targets(spec: SweepSpec, m: Morphology) -> None:
    """Every vary's bodies and joints exist in the base character (one-line error naming the vary)."""
    for i, v in enumerate(spec.varies):
        try:
            if v.kind in ("scale_length", "scale_mass", "payload"):
                variants.body_names_for(m, v.targets, v.kind)
            elif v.kind in ("effort_scale", "servo"):
                variants.joint_names_for(m, v.targets, v.kind)
        except VariantError as e:
            field = {"payload": "link", "effort_scale": "joints", "servo": "joints"}.get(v.kind, "links")
            raise SweepSpecError(f"{spec.path}: vary[{i}] ({v.name}).{field}: {e.detail}") from None


def apply(m: Morphology, s: PlanSettings, v: Vary, value) -> tuple[Morphology, PlanSettings]:
    """One vary's value applied to a Morphology and settings."""
    k = v.kind
    if k == "scale_length":
        return variants.scale_length(m, value, v.targets), s
    if k == "scale_mass":
        return variants.scale_mass(m, value, v.targets), s
    if k == "payload":
        return variants.add_payload(m, v.targets[0], value), s
    if k == "effort_scale":
        return variants.scale_effort(m, value, v.targets), s
    if k == "servo":
        from hw_export.models import get_model

        sm = get_model(value)
        return variants.set_joint_limits(m, effort=TORQUE_DERATE * sm.stall_torque_nm,
                                         velocity=SPEED_DERATE * sm.max_velocity_rad_s, joints=v.targets), s
    if k == "mu":
        return m, s.with_(mu=float(value))
    if k == "speed":
        return m, s.with_(speed=float(value))
    raise ValueError(f"unknown vary kind {k!r}")


def build_variant(base: Morphology, settings: PlanSettings, varies: tuple[Vary, ...],
                  values: tuple[tuple[str, object], ...]) -> tuple[Morphology, PlanSettings]:
    """The design's Morphology and settings: each vary applied in the spec's order."""
    m, s = base, settings
    by_name = dict(values)
    for v in varies:
        m, s = apply(m, s, v, by_name[v.name])
    return m, s.validate()


UNKEYED_DEFAULTS = ("seed_stride", "seed_amplitude")


def design_key(m: Morphology, s: PlanSettings, verify: bool) -> str:
    """Content hash of a design's Morphology, its plan settings and whether it is verified. Settings
    added since sweeps were first keyed (``UNKEYED_DEFAULTS``) count only when not at their defaults, so a
    sweep resumed after an upgrade keeps its designs."""
    settings = {k: v for k, v in s.to_dict().items()
                if not (k in UNKEYED_DEFAULTS and v == getattr(PlanSettings, k))}
    text = json.dumps({"morphology": variants.content_key(m), "settings": settings, "verify": bool(verify)},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def grid_values(spec: SweepSpec) -> list[tuple[tuple[str, object], ...]]:
    """The values of every design: the product of the varies' values (grid), or ``samples`` draws from a
    generator seeded with ``seed`` (random: uniform in a range, or one of the values)."""
    if spec.mode == "grid":
        return [tuple(zip(spec.names, combo)) for combo in itertools.product(*(v.values for v in spec.varies))]
    rng = np.random.default_rng(spec.seed)
    out = []
    for _ in range(spec.samples):
        row = []
        for v in spec.varies:
            if v.range is not None:
                row.append((v.name, float(rng.uniform(*v.range))))
            else:
                row.append((v.name, v.values[int(rng.integers(len(v.values)))]))
        out.append(tuple(row))
    return out


def designs(spec: SweepSpec, base: Morphology, settings: PlanSettings) -> list[Design]:
    """Every design of the spec, keyed; a design that repeats another (the same Morphology and settings)
    is listed once."""
    out, seen = [], set()
    for values in grid_values(spec):
        m, s = build_variant(base, settings, spec.varies, values)
        key = design_key(m, s, spec.verify)
        if key not in seen:
            seen.add(key)
            out.append(Design(values=values, key=key))
    return out
