"""Measure one lever at a time on one character: iterations and wall time per variant.

    .venv/bin/python -m bench.levers finger_runner "coarse_factor=1" "tol=1e-6" ...
    .venv/bin/python -m bench.levers --perturb finger_runner "ipopt_options=(('mu_init', 1e-2),)"

Each argument is a semicolon-separated list of PlanSettings overrides (Python literals); the first row
is always the defaults. Prints a Markdown table; used to write bench/NOTES.md. IPOPT's path on these
problems changes with rounding, so ``--perturb`` runs each variant at five distances around the
setting (x 0.9875 ... 1.0125) and reports the median and the range: compare medians, not single runs.
"""
from __future__ import annotations

import ast
import sys
import tempfile
import time

from bench.common import markdown
from planner.plan import plan
from planner.settings import PlanSettings
from urdf_io import load_character


def parse(spec: str) -> dict:
    out = {}
    for part in filter(None, (p.strip() for p in spec.split(";"))):
        k, v = part.split("=", 1)
        try:
            out[k.strip()] = ast.literal_eval(v.strip())
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    perturb = "--perturb" in argv
    argv = [a for a in argv if a != "--perturb"]
    name, variants = argv[0], [""] + argv[1:]
    m = load_character(name)
    rows = []
    for spec in variants:
        base = PlanSettings(**parse(spec))
        factors = PERTURB if perturb else (1.0,)
        runs = []
        for f in factors:
            s = base.with_(distance=base.distance * f)
            t0 = time.perf_counter()
            with tempfile.TemporaryDirectory() as d:
                r = plan(m, s, d, quiet=True)
            st = r.report["stages"]
            runs.append({"converged": r.converged, "iterations": [x["iterations"] for x in st],
                         "solve_s": sum(x["wall_s"] for x in st), "setup_s": sum(x.get("t_setup_s", 0) for x in st),
                         "total_s": time.perf_counter() - t0, "eps": r.report["eps"],
                         "compl": r.report["residuals"]["max_complementarity"],
                         "cot": r.report["cost_of_transport"]})
            print(spec or "defaults", f, runs[-1], flush=True)
        rows.append(_summary(spec or "defaults", runs))
        print(rows[-1], flush=True)
    print(markdown(rows, list(rows[0])))


PERTURB = (0.9875, 0.99375, 1.0, 1.00625, 1.0125)


def _summary(variant: str, runs: list[dict]) -> dict:
    if len(runs) == 1:
        r = runs[0]
        return {"variant": variant, "converged": r["converged"],
                "iterations": " + ".join(map(str, r["iterations"])), "solve_s": r["solve_s"],
                "setup_s": r["setup_s"], "total_s": r["total_s"], "eps": r["eps"], "compl": r["compl"],
                "cot": r["cot"]}
    solve = sorted(r["solve_s"] for r in runs)
    its = sorted(sum(r["iterations"]) for r in runs)
    return {"variant": variant, "converged": f"{sum(r['converged'] for r in runs)}/{len(runs)}",
            "median iterations": its[len(its) // 2], "median solve_s": solve[len(solve) // 2],
            "solve_s range": f"{solve[0]:.1f}-{solve[-1]:.1f}",
            "max compl": max(r["compl"] for r in runs), "median cot": sorted(r["cot"] for r in runs)[len(runs) // 2]}


if __name__ == "__main__":
    main()
