"""Robustness over many morphologies: random legged creatures, planned with the defaults.

At least 30 random morphologies (1 to 6 legs, 1 to 3 segments per leg, lengths and masses varied
over a decade, with or without neck and tail) are written as URDF + character files, loaded back
through urdf_io like any user's files, and planned with the default settings except fewer nodes
(60) and a distance fitted to the creature's size (a Froude number of 0.5 kept for 80% of the horizon).
Reports the fraction that converge and verify (MuJoCo replay), and the failures by cause.

    .venv/bin/python -m bench.sweep [--count 30] [--seed 0] [--nodes 60] [--plane 3d] [--jobs 2]
    .venv/bin/python -m bench.sweep --only 0-4,10 --set landed_end=True --name lever   # a lever on five creatures
"""
from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from bench.common import RESULTS, write
from gaitforge.replay_tries import DEFAULT_TRIES, MAX_TRIES, can_check, plan_until_it_replays, seed_variants
from planner.errors import PlannerInputError
from planner.nlp import METHOD_BAND
from planner.plan import (body_band, body_grf, body_length, body_step, plan, plan_free_if_mirror_fails,
                          plan_to_step_target)
from planner.settings import PlanSettings
from urdf_io import load_character, write_character
from urdf_io.morphology import PlanningDefaults
from urdf_io.skeleton import Skeleton


def random_creature(rng: np.random.Generator, idx: int):
    """A random legged creature and its initial pose."""
    n_legs = int(rng.integers(1, 7))
    n_seg = int(rng.integers(1, 4))
    scale = 10 ** rng.uniform(-1, 0)             # body length 0.1 .. 1 m (x a base size)
    body_len = 0.6 * scale * rng.uniform(0.7, 1.4)
    body_m = 20.0 * scale**3 * 10 ** rng.uniform(-0.5, 0.5)
    leg_len = body_len * rng.uniform(0.5, 1.5)
    seg_lens = leg_len * rng.dirichlet(np.ones(n_seg) * 3)
    seg_mass = body_m * rng.uniform(0.03, 0.1)
    sk = Skeleton(f"creature{idx:02d}").base("body", mass=body_m, size=(body_len, 0.4 * body_len, 0.25 * body_len))
    # leg attachment points: spread along x, alternating sides
    if n_legs == 1:
        spots = [(0.0, 0.0)]
    else:
        pairs = math.ceil(n_legs / 2)
        xs = np.linspace(0.4, -0.4, pairs) * body_len if pairs > 1 else [0.0]
        spots = []
        for x in xs:
            spots += [(x, 0.2 * body_len), (x, -0.2 * body_len)]
        spots = spots[:n_legs]
    total_m = body_m + n_legs * n_seg * seg_mass
    tau = 1.5 * total_m * 9.81 * leg_len
    init = {}
    for i, (x, y) in enumerate(spots):
        parent = "body"
        front = x > 0
        for s_ in range(n_seg):
            name = f"leg{i}_s{s_}"
            last = s_ == n_seg - 1
            kind = "plain" if s_ == 0 else ("elbow" if front else "knee")
            sk.segment(name, parent, f"leg{i}_j{s_}", at=(x, y, -0.125 * body_len) if s_ == 0 else None,
                       length=float(seg_lens[s_]), mass=float(seg_mass), kind=kind,
                       lower=-1.6 if kind == "plain" else None, upper=1.6 if kind == "plain" else None,
                       effort=float(tau), contact=f"foot{i}" if last else None)
            if kind != "plain":
                init[f"leg{i}_j{s_}"] = 0.4 if kind == "knee" else -0.4
            parent = name
    if rng.random() < 0.5:
        sk.segment("neck", "body", "neck_joint", at=(body_len / 2, 0.0, 0.0), length=0.5 * body_len,
                   mass=0.1 * body_m, direction=(0.6, 0, 0.8), lower=-1.0, upper=1.0, effort=float(tau) / 2)
    if rng.random() < 0.5:
        sk.segment("tail", "body", "tail_joint", at=(-body_len / 2, 0.0, 0.0), length=0.6 * body_len,
                   mass=0.03 * body_m, direction=(-0.8, 0, -0.6), lower=-1.0, upper=1.0, effort=float(tau) / 4)
    m = sk.build(initial=init, planning=PlanningDefaults())
    return m, {"legs": n_legs, "segments": n_seg, "mass_kg": total_m, "leg_m": leg_len}


def run(count: int = 30, seed: int = 0, nodes: int = 60, verify: bool = True,
        integrator: str = PlanSettings.integrator, hm: float | None = None, no_slide: bool = PlanSettings.no_slide,
        land_first: bool = PlanSettings.contact_at_start, energy: bool = PlanningDefaults.energy,
        max_loading_rate: float | None = PlanSettings.max_loading_rate, mode: str = PlanSettings.mode,
        standing_start: bool = PlanSettings.standing_start, landed_end: bool = PlanSettings.landed_end,
        done: dict[str, dict] | None = None, on_row=None, overrides: dict | None = None,
        band_per_length: float | None = None, only: set[int] | None = None, jobs: int = 1,
        keep: Path | None = None, control: str | None = None, cycle: bool = False, tries: int = 1) -> list[dict]:
    """Plan (and verify) ``count`` random creatures (``only``: those indices of them); rows of ``done`` (by
    creature name, from an earlier run of the same settings) are kept instead of planned again, and
    ``on_row(rows)`` is called after each new row, so an interrupted sweep loses at most the creatures it
    was planning. ``overrides``: PlanSettings fields set on every plan (a lever to measure);
    ``band_per_length``: the base height band as this share of each creature's length scale (at most the
    method's 0.4 m; None: planner.plan.body_band, as gaitforge plan). ``jobs`` > 1 plans that many
    creatures at once, each in its own process (one BLAS thread each). ``keep``: write each planned
    creature's files and plan in keep/NAME (to replay them again later; creatures kept from ``done``
    are not planned, so not written); ``control``: the verify's control (None: the
    plan's feedback law, as gaitforge verify); ``cycle``: plan each creature's loopable cycle instead, at the
    reach's mean speed, mirror-symmetric when its body is its own mirror image (as ``gaitforge plan --cycle``);
    ``tries`` > 1: plan again from other gait seeds while a plan does not verify (as ``gaitforge plan
    --tries``; ``gaitforge.replay_tries``), the row's ``tries`` and ``kept_try`` say how many and which."""
    config = dict(seed=seed, nodes=nodes, verify=verify, integrator=integrator, hm=hm, no_slide=no_slide,
                  land_first=land_first, energy=energy, max_loading_rate=max_loading_rate, mode=mode,
                  standing_start=standing_start, landed_end=landed_end, overrides=dict(overrides or {}),
                  band_per_length=band_per_length, keep=str(keep) if keep else None, control=control, cycle=cycle,
                  tries=tries)
    rng = np.random.default_rng(seed)
    names = [random_creature(rng, i)[0].name for i in range(count)]   # the stream as drawn, creature by creature
    todo = [i for i in range(count) if (only is None or i in only) and names[i] not in (done or {})]
    rows = {i: done[names[i]] for i in range(count) if (only is None or i in only) and names[i] in (done or {})}

    def finished(i, row):
        rows[i] = row
        _print_row(row)
        if on_row is not None:
            on_row([rows[k] for k in sorted(rows)])

    if jobs <= 1:
        for i in todo:
            finished(i, plan_creature(i, config))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_one_thread) as pool:
            futures = {pool.submit(plan_creature, i, config): i for i in todo}
            for f in as_completed(futures):
                finished(futures[f], f.result())
    return [rows[k] for k in sorted(rows)]


def _one_thread() -> None:
    """A worker process's BLAS and OpenMP threads: one (set before IPOPT's MUMPS is loaded). Two plans
    on two cores with the default threads each ran 10% slower than with one (fourteenth session)."""
    import os

    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"


def plan_creature(i: int, config: dict) -> dict:
    """Draw creature ``i`` of the seed's stream, write and load it as a user's files, plan and verify it:
    its results row."""
    rng = np.random.default_rng(config["seed"])
    for j in range(i + 1):
        m0, info = random_creature(rng, j)
    mode, hm = config["mode"], config["hm"]
    with tempfile.TemporaryDirectory() as tmp:
        # with keep, the creature is written and planned in keep/NAME itself (so its trajectory names
        # its character file there), after whatever an earlier run left in it is removed
        folder = (Path(config["keep"]) if config.get("keep") else Path(tmp)) / m0.name
        if config.get("keep") and folder.exists():
            import shutil

            shutil.rmtree(folder)
        toml = write_character(m0, folder, m0.name)
        m = load_character(toml)
        h = hm if hm is not None else body_step(m, mode)     # as gaitforge plan: the step for its size
        T = config["nodes"] * h * 0.9
        dist = round(0.8 * T * math.sqrt(0.5 * 9.81 * info["leg_m"]), 2)
        row = {"creature": m.name, **info, "distance_m": dist, "hm_s": h, "dof": m.n_joints + 3}
        t0 = time.perf_counter()
        try:
            s = PlanSettings(nodes=config["nodes"], hm=h, distance=dist, integrator=config["integrator"],
                             no_slide=config["no_slide"], contact_at_start=config["land_first"],
                             energy_stage=config["energy"], max_loading_rate=config["max_loading_rate"], mode=mode,
                             standing_start=config["standing_start"], landed_end=config["landed_end"],
                             max_grf=body_grf(m))                  # as gaitforge plan: the cap for its limbs
            if config["band_per_length"] is not None:
                s = s.with_(height_band=min(METHOD_BAND, config["band_per_length"] * body_length(m, mode)))
            else:                                            # as gaitforge plan: the band for its size
                s = s.with_(height_band=body_band(m, mode))
            if config.get("cycle"):          # the reach's mean speed, mirrored as gaitforge plan --cycle mirrors
                from planner.symmetry import can_mirror

                s = s.with_(task="cycle", speed=dist / (config["nodes"] * h), nodes=CYCLE_NODES,
                            symmetric=can_mirror(m, mode), distance=PlanSettings.distance)
                row["distance_m"] = None
            s = s.with_(**config["overrides"]).validate()
            planner = plan if hm is not None else plan_to_step_target
            if config.get("cycle") and s.symmetric and "symmetric" not in config["overrides"]:
                # the mirror is the default there, not asked for: a stalled one gets the free cycle too
                def once(m, s, out, **kw):
                    return plan_free_if_mirror_fails(m, s, out, planner=planner, **kw)
            else:
                once = planner
            tries = config.get("tries", 1) if config["verify"] and can_check() else 1
            if tries > 1:
                r = plan_until_it_replays(m, s, folder / "plan", planner=once, tries=tries, quiet=True,
                                          log=lambda msg: None)
                row.update(tries=len(r.report["replay_tries"]), kept_try=r.report["replay_kept"] + 1)
            else:
                r = once(m, s, folder / "plan", quiet=True)
            row["symmetric"] = bool(r.report["settings"]["symmetric"])
            row.update(converged=r.converged, status=r.status, iterations=r.report["iterations"],
                       solve_s=time.perf_counter() - t0,
                       step_err_p90=r.report["step_accuracy"]["joint_error_rad"]["p90"],
                       peak_grf_bw=r.report["loads"]["peak_normal_bw"],
                       airborne=r.report["loads"]["airborne_fraction"])
            if not r.converged:
                bad = [k for k, ok in r.report["within_tolerance"].items() if not ok]
                row["cause"] = r.status if not bad else "residual: " + ",".join(bad)
            elif config["verify"] and can_check():
                row.update(_verify(m, folder / "plan", config.get("control")))
        except PlannerInputError as e:
            row.update(converged=False, status="refused", cause=f"refused: {e}", solve_s=time.perf_counter() - t0)
        if config.get("keep"):
            (folder / "row.json").write_text(json.dumps(row, indent=1, default=str))
    return row


def _print_row(row: dict) -> None:
    print(f"  {row['creature']}: {row['legs']} legs x {row['segments']} seg, {row['mass_kg']:.2f} kg, "
          f"{row['distance_m']} m: {'converged' if row['converged'] else 'FAILED ' + row.get('cause', '')} "
          f"({row['solve_s']:.1f} s){'' if 'verified' not in row else ', verified' if row['verified'] else ', NOT verified: ' + row.get('verify_cause', '')}"
          + (f" (fell at {row['fell_at_s']:.3f} s: {row['fell_reason']})" if row.get("fell_at_s") is not None else ""),
          flush=True)


def _verify(m, plan_dir: Path, control: str | None = None) -> dict:
    from dataclasses import replace

    from planner.gains import Gains
    from planner.trajectory import Trajectory, load_report
    from sim_playback.replay import ReplaySettings, plan_settings, verify

    try:
        gains = Gains.load(plan_dir / "gains.npz") if (plan_dir / "gains.npz").exists() else None
        traj, report = Trajectory.load(plan_dir / "trajectory.npz"), load_report(plan_dir / "trajectory.npz")
        settings = None
        if control is not None:
            settings = replace(ReplaySettings(mu=plan_settings(traj, report, m)[1]), control=control)
        rep = verify(traj, m, report, settings, gains=gains)
        loc = rep.local.summary()
        return {"verified": bool(rep.verifies), "verify_cause": ",".join(rep.failed), "control": rep.control,
                "replay_distance_pct": 100 * rep.replay.distance_ratio, "locally_consistent": rep.locally_consistent,
                "local_base_err_L": loc.get("base_error_per_L", {}).get("median", float("nan")),
                "local_joint_err_rad": loc.get("joint_error", {}).get("median", float("nan")),
                "fell_at_s": rep.replay.fell_at, "fell_reason": rep.replay.fell_reason,
                "contact_agreement": rep.replay.contact_agreement,
                **({"wbc_replay_pct": 100 * rep.replays["wbc"].distance_ratio,
                    "wbc_fell_at_s": rep.replays["wbc"].fell_at} if "wbc" in rep.replays else {})}
    except Exception as e:  # report, never hide
        return {"verified": False, "verify_cause": f"replay error: {e}"}


CYCLE_NODES = 40   # a --cycle creature's steps, as gaitforge plan --cycle

COLUMNS = ["creature", "legs", "segments", "mass_kg", "leg_m", "distance_m", "symmetric", "hm_s", "converged", "iterations", "solve_s",
           "step_err_p90", "peak_grf_bw", "airborne", "verified", "control", "replay_distance_pct", "locally_consistent", "local_base_err_L", "local_joint_err_rad",
           "verify_cause", "fell_at_s", "fell_reason", "wbc_replay_pct", "wbc_fell_at_s", "tries", "kept_try", "cause"]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nodes", type=int, default=60)
    ap.add_argument("--hm", type=float, default=None,
                    help="nominal step, s (default: each creature's for its size, as gaitforge plan)")
    ap.add_argument("--integrator", default=PlanSettings.integrator)
    ap.add_argument("--slide", action="store_true", help="as gaitforge plan --slide (the first round's rule)")
    ap.add_argument("--no-land-first", action="store_true", help="as gaitforge plan --no-land-first (the first round's)")
    en = ap.add_mutually_exclusive_group()
    en.add_argument("--energy", dest="energy", action="store_true", default=PlanningDefaults.energy,
                    help="as gaitforge plan --energy (the default, as for a character file without energy)")
    en.add_argument("--no-energy", dest="energy", action="store_false", help="as gaitforge plan --no-energy")
    ap.add_argument("--max-loading-rate", type=float, default=PlanSettings.max_loading_rate,
                    help="as gaitforge plan --max-loading-rate (body weights per second; 0: no limit)")
    stand = ap.add_mutually_exclusive_group()
    stand.add_argument("--standing-start", dest="standing_start", action="store_true", default=PlanSettings.standing_start,
                       help="as gaitforge plan --standing-start")
    stand.add_argument("--no-standing-start", dest="standing_start", action="store_false")
    land = ap.add_mutually_exclusive_group()
    land.add_argument("--landed-end", dest="landed_end", action="store_true", default=PlanSettings.landed_end,
                      help="as gaitforge plan --landed-end")
    land.add_argument("--no-landed-end", dest="landed_end", action="store_false")
    ap.add_argument("--plane", choices=("sagittal", "3d"), default=PlanSettings.mode, help="as gaitforge plan --plane")
    ap.add_argument("--name", default="sweep", help="results file stem under bench/results/")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a PlanSettings field for every plan (a Python literal), e.g. --set landed_end=True; repeatable")
    ap.add_argument("--band-per-length", type=float, metavar="F",
                    help="the base height band as F x each creature's length scale, at most 0.4 m (default: the "
                         "band for its size, as gaitforge plan)")
    ap.add_argument("--only", metavar="I,J,K-L", help="plan only these creatures of the stream (indices, ranges)")
    ap.add_argument("--jobs", type=int, default=1, help="plan this many creatures at once (processes)")
    ap.add_argument("--keep", type=Path, metavar="DIR", help="write each planned creature's files and plan in DIR/NAME "
                    "(replaced if there; for bench.reverify)")
    ap.add_argument("--control", choices=("feedback", "pd", "open-loop", "wbc"),
                    help="the verify's control (default: each plan's feedback law, as gaitforge verify)")
    ap.add_argument("--cycle", action="store_true", help="plan each creature's loopable cycle (40 steps, the reach's "
                    "mean speed; mirror-symmetric where its body mirrors, as gaitforge plan --cycle) instead of its reach")
    ap.add_argument("--tries", type=int, default=DEFAULT_TRIES, metavar="N",
                    help="as gaitforge plan --tries: plan again from other gait seeds while a plan does not verify, "
                         f"N plans at most (default {DEFAULT_TRIES}, as gaitforge plan; 1: plan once)")
    ap.add_argument("--resume", action="store_true",
                    help="keep the creatures already in bench/results/NAME.json (the same settings) and plan the rest")
    a = ap.parse_args(argv)
    if not 1 <= a.tries <= MAX_TRIES:
        ap.error(f"--tries {a.tries}: must be a whole number from 1 to {MAX_TRIES}")
    if a.tries > 1 and a.control:
        ap.error("--tries picks plans by their own feedback law's replay (as gaitforge plan); with --control "
                 f"{a.control} the row would report another: add --tries 1")
    rate = a.max_loading_rate or None
    done = {}
    path = RESULTS / f"{a.name}.json"
    if a.resume and path.exists():
        done = {r["creature"]: r for r in json.loads(path.read_text())}
        print(f"resuming {a.name}: {len(done)} creatures kept", flush=True)
    rows = run(a.count, a.seed, a.nodes, integrator=a.integrator, hm=a.hm, no_slide=not a.slide,
               land_first=not a.no_land_first, energy=a.energy, max_loading_rate=rate, mode=a.plane,
               standing_start=a.standing_start, landed_end=a.landed_end, done=done,
               on_row=lambda rows: _write(a, rate, rows), overrides=_overrides(a.set),
               band_per_length=a.band_per_length, only=_indices(a.only), jobs=a.jobs, keep=a.keep,
               control=a.control, cycle=a.cycle, tries=a.tries)
    print(_write(a, rate, rows))
    return rows


def _overrides(items: list[str]) -> dict:
    import ast

    out = {}
    for item in items:
        k, _, v = item.partition("=")
        if not _ or k.strip() not in PlanSettings.__dataclass_fields__:
            raise SystemExit(f"--set {item!r}: expected FIELD=VALUE with a PlanSettings field")
        try:
            out[k.strip()] = ast.literal_eval(v.strip())
        except (ValueError, SyntaxError):
            out[k.strip()] = v.strip()
    return out


def _indices(text: str | None) -> set[int] | None:
    if not text:
        return None
    out: set[int] = set()
    for part in text.split(","):
        a_, _, b_ = part.partition("-")
        out.update(range(int(a_), int(b_ or a_) + 1))
    return out


def _tries_text(a) -> str:
    n = getattr(a, "tries", 1)
    if n <= 1 or not can_check():
        return ", one try"
    s = PlanSettings(task="cycle" if getattr(a, "cycle", False) else "reach")
    seeds = ", ".join(f"({f:g}, {m:g})" for f, m in seed_variants(s, n))
    return f", up to {n} tries from gait seeds (stride sqrt(g/L), swing) {seeds}"


def _write(a, rate, rows: list[dict]) -> str:
    """Write bench/results/NAME.md and .json for the rows so far; the Markdown."""
    conv = sum(r["converged"] for r in rows)
    ver = [r for r in rows if "verified" in r]
    causes = Counter(r.get("cause", "") for r in rows if not r["converged"])
    notes = f"Converged: {conv}/{len(rows)} = {conv / len(rows):.0%} (target 90%).\n"
    if ver:
        nv = sum(r["verified"] for r in ver)
        nl = sum(bool(r.get("locally_consistent")) for r in ver)
        law = f"the {a.control} control" if getattr(a, "control", None) else "each plan's feedback law"
        notes += (f"Verified in MuJoCo under {law} (of the converged): {nv}/{len(ver)}.\n"
                  f"Locally consistent in MuJoCo (residuals, and replays of 5 plan steps restarted from the plan's own states "
                  f"agree: median base error <= 0.05 L, median joint error <= 0.03 rad): {nl}/{len(ver)}.\n")
    if causes:
        notes += "\nFailures by cause:\n" + "\n".join(f"- {c}: {n}" for c, n in causes.most_common()) + "\n"
    rules = "".join([f", {a.plane}" if a.plane != "sagittal" else "", ", --slide" if a.slide else "",
                     ", --no-land-first" if a.no_land_first else "",
                     ", energy stage" if a.energy else ", no energy stage", ", standing start" if a.standing_start else "",
                     ", landed end" if a.landed_end else "",
                     f", max loading rate {rate:g} bw/s" if rate else ", no loading-rate limit",
                     f", height band {a.band_per_length:g} L" if a.band_per_length else "",
                     "".join(f", {item}" for item in a.set), f", creatures {a.only}" if a.only else "",
                     _tries_text(a)])
    wanted = len(_indices(a.only) or range(a.count))
    partial = f" (partial: {len(rows)} of {wanted})" if len(rows) < wanted else ""
    step = f"{a.hm} s" if a.hm else "each creature's step for its size"
    task = (f"loopable cycles of {CYCLE_NODES} steps of {step} at the mean speed of a {a.nodes}-node reach, "
            "mirror-symmetric where the body mirrors" if getattr(a, "cycle", False) else f"{a.nodes} nodes of {step}")
    return write(a.name, f"Random morphologies, seed {a.seed}, {task}, {a.integrator} integrator{rules}"
                 f"{partial}", rows, COLUMNS, notes)


if __name__ == "__main__":
    main()
