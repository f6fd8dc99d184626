"""MUMPS fill-reducing orderings on the fine stage's KKT systems: the cost of IPOPT's search direction
(MUMPS's factorisations with their inertia corrections, and the back-solves) per iteration.

Each case is a character's default plan as `gaitforge plan` sets it up (a reach gets its nodes for the
speed limit), solved by its fine stage alone from the gait seed (``--coarse 1``, no energy stage) for
``--iterations`` iterations, once per ordering and then again in the same order, so that every ordering
meets the same iterates and the machine's load alike; the table keeps the faster of the two runs and
the ratio to QAMD (6, the planner's default).

    .venv/bin/python -m bench.orderings [--quick] [--iterations N] [--orders 6,0,4,2,5]
"""
from __future__ import annotations

import argparse
import math
import re
import tempfile
from dataclasses import replace
from pathlib import Path

from bench.common import write

ORDER_NAMES = {0: "AMD", 2: "AMF", 3: "SCOTCH", 4: "PORD", 5: "METIS", 6: "QAMD", 7: "auto"}
CASES = ["finger_runner --cycle", "canine --cycle", "humanoid --cycle", "giraffe --cycle",
         "humanoid --cycle --no-symmetric", "canine --cycle --no-symmetric",
         "finger_runner", "canine", "humanoid", "giraffe",
         "humanoid --cycle --plane 3d", "finger_runner --distance 2 --plane 3d"]
_ITS = re.compile(r"Number of Iterations\.+:\s+(\d+)")
_CSD = re.compile(r"ComputeSearchDirection\.+:\s+[\d.]+ \(sys:\s+[\d.]+ wall:\s+([\d.]+)\)")


def settings_for(argv: list[str]):
    """(Morphology, PlanSettings) of ``gaitforge plan ARGV``, its speed limit's horizon included (as
    bench.physics sets them up)."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import fit_speed_limit, settings_from_args
    from urdf_io import load_character

    a = build_parser().parse_args(["plan", *argv, "--quiet"])
    m = load_character(a.character)
    return m, fit_speed_limit(m, settings_from_args(m, a), a)


def ms_per_iteration(m, s, order: int, iterations: int) -> float:
    """Wall ms in IPOPT's search direction per iteration of the first solve's log (NaN if none)."""
    from planner.errors import PlannerError
    from planner.plan import plan

    s = replace(s, mumps_pivot_order=order, coarse_factor=1, max_iter=iterations, energy_stage=False,
                ipopt_options=(("print_timing_statistics", "yes"),))
    with tempfile.TemporaryDirectory() as d:
        try:
            plan(m, s, d, quiet=True)
        except PlannerError:        # a stage stopped at max_iter may leave no plan: the log is what counts
            pass
        logs = sorted(Path(d).rglob("solver.log"))
        txt = logs[0].read_text() if logs else ""
    its, csd = _ITS.findall(txt), _CSD.findall(txt)
    return 1e3 * float(csd[0]) / max(1, int(its[0])) if its and csd else math.nan


def run(cases: list[str], orders: list[int], iterations: int) -> list[dict]:
    rows = []
    for case in cases:
        m, s = settings_for(case.split())
        times = {o: [] for o in orders}
        for _ in range(2):
            for o in orders:
                times[o].append(ms_per_iteration(m, s, o, iterations))
        best = {o: min((x for x in v if math.isfinite(x)), default=math.nan) for o, v in times.items()}
        row = {"case": f"gaitforge plan {case}", "nodes": s.nodes}
        for o in orders:
            row[f"{ORDER_NAMES[o]}_ms"] = best[o]
            if 6 in best and o != 6:
                row[f"{ORDER_NAMES[o]}/QAMD"] = best[o] / best[6]
        rows.append(row)
        print("  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
              flush=True)
    if 6 in orders:
        mean = {"case": "geometric mean of the ratios", "nodes": ""}
        for o in orders:
            if o != 6:
                r = [row[f"{ORDER_NAMES[o]}/QAMD"] for row in rows if math.isfinite(row[f"{ORDER_NAMES[o]}/QAMD"])]
                mean[f"{ORDER_NAMES[o]}/QAMD"] = math.exp(sum(map(math.log, r)) / len(r)) if r else math.nan
        rows.append(mean)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the Finger Runner's cycle only, QAMD and AMD")
    ap.add_argument("--iterations", type=int, default=10, help="fine-stage iterations per run (default 10)")
    ap.add_argument("--orders", default="6,0,4,2,5", help="MUMPS orderings to compare (default 6,0,4,2,5)")
    a = ap.parse_args(argv)
    orders = [6, 0] if a.quick else [int(o) for o in a.orders.split(",")]
    rows = run(CASES[:1] if a.quick else CASES, orders, a.iterations)
    cols = ["case", "nodes"] + [f"{ORDER_NAMES[o]}_ms" for o in orders] + \
           [f"{ORDER_NAMES[o]}/QAMD" for o in orders if o != 6 and 6 in orders]
    md = write("orderings" if not a.quick else "tmp_orderings_quick",
               f"MUMPS orderings on the fine stage: ms of IPOPT's search direction per iteration "
               f"(first {a.iterations} iterations from the gait seed, the faster of two runs)", rows, cols,
               notes="Ratios under 1: cheaper than QAMD. The planner's fine stages keep QAMD (6): another "
                     "ordering rounds differently, IPOPT takes another path and the plan is another local "
                     "optimum, and with AMD the Giraffe's default reach no longer passed its perturbed "
                     "replays (bench/NOTES.md, twenty-sixth session); the coarse stage uses MUMPS's "
                     "automatic choice (7).")
    print(md)


if __name__ == "__main__":
    main()
