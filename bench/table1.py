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
import tempfile
import time

from bench.common import write
from planner.dynamics import build_dynamics
from planner.nlp import build_nlp
from planner.plan import plan
from planner.settings import PlanSettings
from urdf_io import load_character

PAPER = {  # name: (DOF, contacts, EOM derivation s, IPOPT solve s) on an Apple M1
    "finger_runner": (5, 2, 18 * 60 + 55, 68),
    "canine": (11, 4, 126 * 60 + 20, 24 * 60 + 34),
    "humanoid": (11, 2, 133 * 60 + 10, 10 * 60 + 20),
    "giraffe": (13, 4, 277 * 60 + 3, 38 * 60 + 29),
}
TARGET_SOLVE = {"finger_runner": 7.0, "canine": 150.0, "humanoid": 60.0, "giraffe": 230.0}


def nlp_size(m, s: PlanSettings) -> dict:
    """Sizes of the fine-stage NLP as IPOPT sees it (the Jacobian and upper-triangle Hessian it gets)."""
    dyn = build_dynamics(m, s.mode)
    nlp = build_nlp(m, dyn, s)
    d = nlp.derivatives(nlp.f)
    return {"variables": nlp.vars.n, "constraints": int(nlp.g.shape[0]),
            "jac_nnz": int(d["jac_g"].sparsity_out(1).nnz()), "hess_nnz": int(d["hess_lag"].sparsity_out(0).nnz())}


PERTURBED = (7.9, 7.95, 8.05, 8.1)


def run(only: list[str] | None = None, settings: PlanSettings | None = None, perturb: bool = True) -> list[dict]:
    rows = []
    for name, (pdof, pcont, peom, psolve) in PAPER.items():
        if only and name not in only:
            continue
        m = load_character(name)
        s = settings or PlanSettings()
        t0 = time.perf_counter()
        nq = build_dynamics(m, s.mode).layout.nq
        t_dyn = time.perf_counter() - t0
        size = nlp_size(m, s)
        with tempfile.TemporaryDirectory() as d:
            r = plan(m, s, d, quiet=True)
        rep = r.report
        fine = [st for st in rep["stages"]]
        solve_wall = sum(st["wall_s"] for st in fine)
        t_eval = sum(st["t_eval_s"] for st in fine)
        res = rep["residuals"]
        solves, n_conv = [solve_wall], int(r.converged)
        for dist in (PERTURBED if perturb else ()):
            with tempfile.TemporaryDirectory() as d:
                rp = plan(m, s.with_(distance=dist), d, quiet=True)
            solves.append(sum(st["wall_s"] for st in rp.report["stages"]))
            n_conv += int(rp.converged)
            print(f"    {name} at {dist} m: {'converged' if rp.converged else 'NOT converged'} in {solves[-1]:.1f} s",
                  flush=True)
        med = sorted(solves)[len(solves) // 2]
        rows.append({
            "character": name, "DOF (links)": pdof, "coordinates": nq, "contacts": len(m.contacts), **size,
            "dynamics_build_s": t_dyn,
            "nlp_build_s": rep["wall_s"]["nlp_build"] + sum(st.get("t_setup_s", 0.0) for st in fine),
            "solve_s": solve_wall,
            "iterations": rep["iterations"], "stages": " + ".join(f"{st['iterations']}" for st in fine),
            "eval_s": t_eval, "ipopt_linalg_s": solve_wall - t_eval, "converged": r.converged,
            "status": r.status, "defect": res["max_dynamics_defect"], "complementarity": res["max_complementarity"],
            "min_height": res["min_contact_height"], "distance_m": rep["distance_m"],
            "paper_eom_s": peom, "paper_solve_s": psolve, "eom_ratio": peom / max(t_dyn, 1e-9),
            "solve_ratio": psolve / max(solve_wall, 1e-9), "median_solve_s": med,
            "solve_range_s": f"{min(solves):.1f}-{max(solves):.1f}", "converged_of": f"{n_conv}/{len(solves)}",
            "median_ratio": psolve / max(med, 1e-9), "target_solve_s": TARGET_SOLVE[name],
            "meets_target": bool(n_conv == len(solves) and med <= TARGET_SOLVE[name]),
        })
        print(f"  {name}: {'converged' if r.converged else 'NOT converged'} in {solve_wall:.1f} s "
              f"({rep['iterations']} it), paper {psolve} s -> x{psolve / solve_wall:.1f}", flush=True)
    return rows


COLUMNS = ["character", "DOF (links)", "coordinates", "contacts", "variables", "constraints", "jac_nnz", "hess_nnz",
           "dynamics_build_s", "nlp_build_s", "solve_s", "iterations", "stages", "eval_s", "ipopt_linalg_s",
           "converged", "defect", "complementarity", "distance_m", "paper_eom_s", "eom_ratio", "paper_solve_s",
           "solve_ratio", "median_solve_s", "solve_range_s", "converged_of", "median_ratio", "target_solve_s",
           "meets_target"]


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--single", action="store_true", help="only the 8 m run per character")
    ap.add_argument("--integrator", default=PlanSettings.integrator,
                    help="transcription (default: the planner's; table1.md of the second round used backward)")
    ap.add_argument("--name", default="table1", help="results file stem under bench/results/")
    a = ap.parse_args(argv)
    rows = run(a.only, settings=PlanSettings(integrator=a.integrator), perturb=not a.single)
    md = write(a.name, f"Table 1 of the method, reproduced (150 nodes, hm 0.02 s, mu 5, 8 m, sagittal, +-0.4 m; "
               f"{a.integrator})",
               rows, COLUMNS, notes="Times in seconds, wall clock. `stages` = iterations of the coarse (N/3 nodes) "
               "and fine stages. `eval_s` = time in CasADi function evaluations, `ipopt_linalg_s` = the rest of "
               "IPOPT (mostly MUMPS factorisations). Ratios are the paper's time over ours. `median_solve_s`, "
               "`solve_range_s` and `converged_of`: the 8 m run and four more at 7.9, 7.95, 8.05 and 8.1 m; "
               "`meets_target` needs all five converged and the median under the target.")
    print(md)
    return rows


if __name__ == "__main__":
    main()
