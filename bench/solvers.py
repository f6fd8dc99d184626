"""IPOPT (MUMPS) and FATROP side by side on the same stage-wise-able NLPs, from the same seeds.

Each case is a reach plan in the default transcription (radau3) without the coarse stage, seeded by
the gait guess, solved by IPOPT and by FATROP (``planner/fatrop.py``), then FATROP again warm-started
from IPOPT's optimum with IPOPT's multipliers. Reports iterations, wall time, time per iteration,
whether each converged and the final eps.

    .venv/bin/python -m bench.solvers [--quick]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from bench.common import write
from planner.dynamics import get_dynamics
from planner.fatrop import solve_fatrop
from planner.ipopt import solve
from planner.nlp import build_nlp
from planner.plan import _guess
from planner.settings import PlanSettings
from urdf_io import load_character

CASES = [("finger_runner", 0.5, 20), ("finger_runner", 1.0, 40), ("canine", 0.5, 20)]


def run(cases, max_iter: int) -> list[dict]:
    rows = []
    for name, dist, nodes in cases:
        m = load_character(name)
        # FATROP cannot hold the loading-rate rows (they tie neighbouring steps' forces)
        s = PlanSettings(distance=dist, nodes=nodes, coarse_factor=1, max_iter=max_iter, max_loading_rate=None)
        nlp = build_nlp(m, get_dynamics(m, s.mode), s)
        x0 = np.clip(nlp.vars.pack(_guess(nlp, m)), nlp.lbw, nlp.ubw)
        with tempfile.TemporaryDirectory() as d:
            ip = solve(nlp, x0, log_path=Path(d) / "solver.log", label="ipopt", quiet=True)
        runs = [("ipopt", ip), ("fatrop", solve_fatrop(nlp, x0, max_iter=max_iter)),
                ("fatrop, warm from IPOPT's optimum", solve_fatrop(nlp, ip.x, lam_g0=ip.lam_g, lam_x0=ip.lam_x,
                                                                   mu_init=1e-8, max_iter=max_iter,
                                                                   options={"bound_push": 1e-8}))]
        for solver, o in runs:
            rows.append({"case": f"{name} {dist} m, {nodes} nodes", "variables": nlp.vars.n, "solver": solver,
                         "converged": o.success, "status": o.status, "iterations": o.iterations, "wall_s": o.wall,
                         "ms_per_iteration": 1e3 * o.wall / max(o.iterations, 1), "setup_s": o.t_setup,
                         "eps": float(nlp.vars.unpack(o.x)["eps"][0])})
            print(f"  {rows[-1]['case']}, {solver}: {o.status} after {o.iterations} iterations, {o.wall:.1f} s",
                  flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the first case only, at most 300 iterations")
    a = ap.parse_args(argv)
    rows = run(CASES[:1] if a.quick else CASES, 300 if a.quick else 1000)
    md = write("solvers", "IPOPT (MUMPS) and FATROP on the same NLPs (radau3, reach, gait seed, no coarse stage)", rows,
               ["case", "variables", "solver", "converged", "status", "iterations", "wall_s", "ms_per_iteration",
                "setup_s", "eps"],
               notes="FATROP gets the stage-wise form of planner/fatrop.py (state q, v, eps; the end node "
                     "substituted). Warm start: IPOPT's primal and dual solution, mu_init 1e-8, bound_push 1e-8.")
    print(md)


if __name__ == "__main__":
    main()
