"""Physical truth of the default plans (issue 11): the four characters' 8 m plans and default cycles.

Each plan is made with the command-line defaults (`gaitforge plan NAME` and `gaitforge plan NAME
--cycle`), then checked as `gaitforge verify DIR --perturb` does: each 20 ms step integrated in
MuJoCo's dynamics under its held torque and force, a MuJoCo replay under the plan's feedback law, and
the same replay with every mass +10% and -10%, friction at 0.8, torque limits at 90% and a push.
Writes bench/results/physics.md and .json.

    .venv/bin/python -m bench.physics [--only NAME ...] [--tasks reach cycle] [--out DIR]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bench.common import write
from planner.gains import Gains
from planner.plan import plan
from planner.settings import PlanSettings
from urdf_io import load_character

CHARACTERS = ("finger_runner", "canine", "humanoid", "giraffe")


def settings(m, task: str) -> PlanSettings:
    """What `gaitforge plan NAME [--cycle]` uses: the command's own defaults (gaitforge.cmd_plan), its
    speed limit's horizon included."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import fit_speed_limit, settings_from_args

    args = build_parser().parse_args(["plan", m.name, "--quiet"] + (["--cycle"] if task == "cycle" else []))
    return fit_speed_limit(m, settings_from_args(m, args), args)


def one(name: str, task: str, folder: Path) -> dict:
    from sim_playback.replay import verify

    m = load_character(name)
    t0 = time.perf_counter()
    r = plan(m, settings(m, task), folder, quiet=True)
    row = {"character": name, "task": task, "converged": r.converged, "wall_s": time.perf_counter() - t0,
           "solve_s": sum(st["wall_s"] for st in r.report["stages"]), "iterations": r.report["iterations"]}
    acc = r.report["step_accuracy"]["joint_error_rad"]
    loads = r.report["loads"]
    row.update(step_median=acc["median"], step_p90=acc["p90"], step_worst=acc["max"],
               peak_grf_bw=loads["peak_normal_bw"], loading_rate_bw_s=loads["peak_loading_rate_bw_per_s"],
               airborne=loads["airborne_fraction"],
               duty=min(c["duty_factor"] for c in loads["contacts"].values()),
               distance_m=r.report["distance_m"])
    if r.gains is None:
        return row | {"verified": False, "cause": "no feedback law (interrupted)"}
    v = verify(r.trajectory, m, r.report, gains=Gains.load(folder / "gains.npz"), perturb=True)
    row.update(replay_pct=100 * v.replay.distance_ratio, fell_at=v.replay.fell_at if v.replay.fell else "",
               verified=v.verifies and not any(c.name.startswith("perturb:") and not c.ok for c in v.checks),
               unperturbed=all(c.ok for c in v.checks if c.gate and not c.name.startswith("perturb:")),
               mujoco_step_p90=v.steps.p90)
    for p in v.perturbed:
        c = next(c for c in v.checks if c.name == f"perturb:{p.perturbation.name}")
        row[p.perturbation.name] = f"{100 * p.replay.distance_ratio:.0f}%{'' if c.ok else ' FAIL'}"
    row["failed"] = ",".join(v.failed)
    return row


COLUMNS = ["character", "task", "converged", "solve_s", "iterations", "step_median", "step_p90", "step_worst",
           "mujoco_step_p90", "peak_grf_bw", "loading_rate_bw_s", "airborne", "duty", "replay_pct", "fell_at",
           "unperturbed", "mass+10%", "mass-10%", "friction-20%", "torque-limit-90%", "push-0.2bw", "verified",
           "failed"]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", default=list(CHARACTERS))
    ap.add_argument("--tasks", nargs="*", default=["reach", "cycle"])
    ap.add_argument("--out", type=Path, help="keep the plans here (default: a temporary folder)")
    ap.add_argument("--name", default="physics", help="results file stem under bench/results/")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = a.out or Path(tmp)
        for name in a.only:
            for task in a.tasks:
                row = one(name, task, root / f"{name}-{task}")
                rows.append(row)
                print(f"  {name} {task}: {'converged' if row['converged'] else 'NOT converged'} in {row['solve_s']:.1f} s; "
                      f"step error p90 {row['step_p90']:.1e} rad; peak {row['peak_grf_bw']:.2f} bw; replay "
                      f"{row.get('replay_pct', float('nan')):.0f}%; {'verified' if row.get('verified') else 'NOT verified: ' + row.get('failed', row.get('cause', ''))}",
                      flush=True)
    n_unp = sum(bool(r.get("unperturbed")) for r in rows)
    n_all = sum(bool(r.get("verified")) for r in rows)
    notes = (f"Replay under the feedback law (90-110% of the distance, no fall, steps within 1e-3 / 1e-2 rad): "
             f"{n_unp}/{len(rows)}; with every perturbation as well: {n_all}/{len(rows)}.\n"
             "step_*: each 20 ms step integrated finely under its held torque and force against the next node, "
             "joint error in rad (median, 90th percentile, worst; mujoco_step_p90 the same in MuJoCo's dynamics). "
             "peak_grf_bw: largest normal force of one contact, body weights; airborne: share of the time with no "
             "contact loaded; duty: the smallest duty factor of the contacts. solve_s: both IPOPT stages, without "
             "set-up. Perturbation columns: the replay's share of the planned distance (FAIL when it fell or left "
             "the band).")
    print(write(a.name, "Default plans in MuJoCo under their feedback law", rows, COLUMNS, notes))
    return rows


if __name__ == "__main__":
    main()
