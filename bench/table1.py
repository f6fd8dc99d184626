"""The method's Table 1, reproduced: each bundled character with the paper's settings.

150 nodes, hm = 0.02 s, 10 friction directions (the two of the plane in sagittal mode), mu = 5,
8 m, sagittal plane, +-0.4 m height band: the defaults a user gets. Reports NLP size, build and
solve times, iterations, where the time went, the residuals and the ratio to the paper's figures.

    .venv/bin/python -m bench.table1 [--only NAME ...] [--single]

IPOPT's path on these non-convex problems changes with rounding: the same task at 7.9 m can take
twice the iterations of 8.0 m. So each character is also solved at four distances around 8 m
(7.9, 7.95, 8.05, 8.1) and the target is judged on the median of the five solve times; the row's
other columns are the 8 m run. ``--single`` skips the extra four.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.common import write
from planner.dynamics import build_dynamics
from planner.nlp import build_nlp
from planner.settings import PlanSettings
from urdf_io import load_character

PAPER = {  # name: (DOF, contacts, EOM derivation s, IPOPT solve s) on an Apple M1
    "finger_runner": (5, 2, 18 * 60 + 55, 68),
    "canine": (11, 4, 126 * 60 + 20, 24 * 60 + 34),
    "humanoid": (11, 2, 133 * 60 + 10, 10 * 60 + 20),
    "giraffe": (13, 4, 277 * 60 + 3, 38 * 60 + 29),
}
# issue 13's targets for the whole command on this machine (34x, 147x, 103x, 288x the paper)
TARGET_COMMAND = {"finger_runner": 2.0, "canine": 10.0, "humanoid": 6.0, "giraffe": 8.0}


def nlp_size(m, s: PlanSettings) -> dict:
    """Sizes of the fine-stage NLP as IPOPT sees it (the Jacobian and upper-triangle Hessian it gets)."""
    dyn = build_dynamics(m, s.mode)
    nlp = build_nlp(m, dyn, s)
    d = nlp.derivatives(nlp.f)
    return {"variables": nlp.vars.n, "constraints": nlp.ng,
            "jac_nnz": int(d["jac_g"].sparsity_out(1).nnz()), "hess_nnz": int(d["hess_lag"].sparsity_out(0).nnz())}


PERTURBED = (7.9, 7.95, 8.05, 8.1)


def cold_plan(name: str, distance: float, integrator: str, out: str,
              max_time: float | None = None) -> tuple[float, dict, bool]:
    """``gaitforge plan NAME`` in a fresh process, as a user times it: (wall s, report.json, converged).
    The method's task: 150 nodes, no speed limit (``--max-froude 0``; the command's default since the
    twelfth session plans a longer horizon where the body would run faster than Froude 0.4)."""
    cmd = [sys.executable, "-m", "gaitforge", "plan", name, "--distance", str(distance), "--integrator", integrator,
           "--max-froude", "0", "--out", out, "--quiet"] + ([] if max_time is None else ["--max-time", str(max_time)])
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rep = json.loads((Path(out) / "report.json").read_text())
    return wall, rep, p.returncode == 0 and bool(rep["converged"])


def run(only: list[str] | None = None, settings: PlanSettings | None = None, perturb: bool = True,
        max_time: float | None = None) -> list[dict]:
    rows = []
    s = settings or PlanSettings()
    for name, (pdof, pcont, peom, psolve) in PAPER.items():
        if only and name not in only:
            continue
        m = load_character(name)
        t0 = time.perf_counter()
        nq = build_dynamics(m, s.mode).layout.nq
        t_dyn = time.perf_counter() - t0
        size = nlp_size(m, s)
        runs = []
        for dist in (8.0,) + (PERTURBED if perturb else ()):
            with tempfile.TemporaryDirectory() as d:
                wall, rep, ok = cold_plan(name, dist, s.integrator, d, max_time)
            runs.append((dist, wall, rep, ok))
            print(f"    {name} at {dist} m: {'converged' if ok else 'NOT converged'}; command {wall:.1f} s, solve "
                  f"{sum(st['wall_s'] for st in rep['stages']):.1f} s", flush=True)
        _, wall, rep, ok = runs[0]
        stages = rep["stages"]
        solve_wall = sum(st["wall_s"] for st in stages)
        t_eval = sum(st["t_eval_s"] for st in stages)
        res = rep["residuals"]
        solves = [sum(st["wall_s"] for st in r[2]["stages"]) for r in runs]
        commands = [r[1] for r in runs]
        n_conv = sum(int(r[3]) for r in runs)
        med = sorted(solves)[len(solves) // 2]
        med_cmd = sorted(commands)[len(commands) // 2]
        rows.append({
            "character": name, "DOF (links)": pdof, "coordinates": nq, "contacts": len(m.contacts), **size,
            "dynamics_build_s": t_dyn, "setup_s": rep["wall_s"].get("setup"),
            "first_iteration_s": rep["wall_s"].get("first_iteration"), "command_s": wall, "solve_s": solve_wall,
            "iterations": rep["iterations"], "stages": " + ".join(f"{st['iterations']}" for st in stages),
            "eval_s": t_eval, "ipopt_linalg_s": solve_wall - t_eval, "converged": ok,
            "status": rep["status"], "defect": res["max_dynamics_defect"], "complementarity": res["max_complementarity"],
            "min_height": res["min_contact_height"], "distance_m": rep["distance_m"],
            "paper_eom_s": peom, "paper_solve_s": psolve, "eom_ratio": peom / max(t_dyn, 1e-9),
            "solve_ratio": psolve / max(solve_wall, 1e-9), "median_solve_s": med, "median_command_s": med_cmd,
            "solve_range_s": f"{min(solves):.1f}-{max(solves):.1f}", "converged_of": f"{n_conv}/{len(solves)}",
            "median_ratio": psolve / max(med, 1e-9), "target_command_s": TARGET_COMMAND[name],
            "meets_target": bool(n_conv == len(solves) and med_cmd <= TARGET_COMMAND[name]),
        })
        print(f"  {name}: {'converged' if ok else 'NOT converged'}: command {wall:.1f} s, solve {solve_wall:.1f} s "
              f"({rep['iterations']} it), paper {psolve} s -> x{psolve / solve_wall:.1f}", flush=True)
    return rows


COLUMNS = ["character", "DOF (links)", "coordinates", "contacts", "variables", "constraints", "jac_nnz", "hess_nnz",
           "dynamics_build_s", "setup_s", "first_iteration_s", "command_s", "solve_s", "iterations", "stages",
           "eval_s", "ipopt_linalg_s", "converged", "defect", "complementarity", "distance_m", "paper_eom_s",
           "eom_ratio", "paper_solve_s", "solve_ratio", "median_solve_s", "median_command_s", "solve_range_s",
           "converged_of", "median_ratio", "target_command_s", "meets_target"]


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--single", action="store_true", help="only the 8 m run per character")
    ap.add_argument("--integrator", default=PlanSettings.integrator,
                    help="transcription (default: the planner's; table1.md of the second round used backward)")
    ap.add_argument("--name", default="table1", help="results file stem under bench/results/")
    ap.add_argument("--max-time", type=float, help="stop each plan after this many seconds (reported not converged)")
    a = ap.parse_args(argv)
    rows = run(a.only, settings=PlanSettings(integrator=a.integrator), perturb=not a.single, max_time=a.max_time)
    md = write(a.name, f"Table 1 of the method, reproduced (150 nodes, hm 0.02 s, mu 5, 8 m, sagittal, +-0.4 m; "
               f"{a.integrator})",
               rows, COLUMNS, notes="Times in seconds, wall clock. `command_s`: the whole `gaitforge plan` command in a "
               "fresh process (start-up, model load, set-up, solves, the feedback law, writing); `setup_s`: dynamics, "
               "NLP build and solver set-ups; `first_iteration_s`: from the start of planning to IPOPT's first "
               "iterate; `solve_s`: the IPOPT stages alone. `stages` = iterations of the coarse (N/3 nodes), fine "
               "(and tighten) stages. `eval_s` = time in CasADi function evaluations, `ipopt_linalg_s` = the rest of "
               "IPOPT (mostly MUMPS factorisations). Ratios are the paper's time over ours. `median_solve_s`, "
               "`solve_range_s` and `converged_of`: the 8 m run and four more at 7.9, 7.95, 8.05 and 8.1 m; "
               "`meets_target` needs all five converged and the median command under issue 13's target.")
    print(md)
    return rows


if __name__ == "__main__":
    main()
