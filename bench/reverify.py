"""Replay kept plans again under one or more controls: a replay-side lever measured on the same plans.

``python -m bench.sweep --keep DIR`` copies each creature's files and plan to DIR/NAME; this replays
every DIR/NAME/plan (or any folder holding a character file and a ``plan/trajectory.npz``) with
``gaitforge verify``'s checks under each ``--control`` and, with ``--perturb``, its five model errors,
and writes bench/results/NAME.md and .json: per plan and control, the nominal replay's distance (%
of the plan's), where it fell, and how many of the perturbed replays pass.

    python -m bench.reverify /tmp/keep --control feedback --control wbc --perturb --name reverify_wbc
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from bench.common import write

COLUMNS = ["plan", "control", "converged", "verified", "replay_pct", "fell_at_s", "fell_reason", "contacts_as_planned",
           "perturbed_passed", "perturbed", "wall_s"]


def plans_under(root: Path) -> list[tuple[Path, Path]]:
    """(character file, plan folder) pairs under ``root``: each ROOT/NAME/NAME.toml with ROOT/NAME/plan."""
    out = []
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        tomls = sorted(d.glob("*.toml"))
        if tomls and (d / "plan" / "trajectory.npz").exists():
            out.append((tomls[0], d / "plan"))
    return out


def reverify(character: Path, plan_dir: Path, control: str, perturb: bool) -> dict:
    """One plan under one control: its row."""
    from planner.gains import Gains
    from planner.trajectory import Trajectory, load_report
    from sim_playback.replay import ReplaySettings, plan_settings, verify
    from urdf_io import load_character

    from gaitforge.cmd_sim import with_armature

    t0 = time.perf_counter()
    traj = Trajectory.load(plan_dir / "trajectory.npz")
    report = load_report(plan_dir / "trajectory.npz")
    m = with_armature(load_character(character), report)       # as gaitforge verify (servo drives)
    gains = Gains.load(plan_dir / "gains.npz") if (plan_dir / "gains.npz").exists() else None
    row = {"plan": plan_dir.parent.name, "control": control, "converged": (report or {}).get("converged")}
    if control == "feedback" and gains is None:
        return row | {"verified": False, "fell_reason": "no gains.npz"}
    s = replace(ReplaySettings(mu=plan_settings(traj, report, m)[1]), control=control)
    v = verify(traj, m, report, s, gains=gains, perturb=perturb)
    main = v.replay
    row.update(verified=bool(v.verifies), replay_pct=100 * main.distance_ratio, fell_at_s=main.fell_at,
               fell_reason=main.fell_reason, contacts_as_planned=main.contact_agreement)
    if perturb:
        ok = [c for c in v.checks if c.name.startswith("perturb:")]
        row.update(perturbed_passed=sum(c.ok for c in ok), perturbed=" / ".join(
            f"{100 * p.replay.distance_ratio:.1f}{' F' if p.replay.fell else ''}" for p in v.perturbed))
    row["wall_s"] = time.perf_counter() - t0
    return row


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("root", type=Path, help="a folder of kept plans (bench.sweep --keep DIR)")
    ap.add_argument("--control", action="append", choices=("feedback", "pd", "open-loop", "wbc"),
                    help="replay under this control (repeatable; default feedback and wbc)")
    ap.add_argument("--perturb", action="store_true", help="also the five model errors of verify --perturb")
    ap.add_argument("--name", default="reverify", help="results file stem under bench/results/")
    a = ap.parse_args(argv)
    if not a.root.is_dir():
        raise SystemExit(f"bench.reverify: {a.root} is not a folder")
    pairs = plans_under(a.root)
    if not pairs:
        raise SystemExit(f"bench.reverify: no NAME/NAME.toml with NAME/plan/trajectory.npz under {a.root}")
    controls = a.control or ["feedback", "wbc"]
    rows = []
    for toml, plan_dir in pairs:
        for c in controls:
            try:
                row = reverify(toml, plan_dir, c, a.perturb)
            except Exception as e:   # a replay error is a result to report, not a reason to stop the table
                row = {"plan": plan_dir.parent.name, "control": c, "verified": False, "fell_reason": f"error: {e}"}
            rows.append(row)
            print(f"  {row['plan']} {c}: {'verified' if row.get('verified') else 'not verified'}, "
                  f"{row.get('replay_pct', float('nan')):.1f}%"
                  + (f", fell at {row['fell_at_s']:.3f} s ({row['fell_reason']})" if row.get("fell_at_s") else "")
                  + (f", perturbed {row['perturbed']}" if row.get("perturbed") else ""), flush=True)
            by = {}
            for r in rows:
                by.setdefault(r["control"], []).append(bool(r.get("verified")))
            notes = "\n".join(f"- {c}: {sum(v)}/{len(v)} verify" for c, v in by.items())
            write(a.name, f"Kept plans replayed again ({a.root.name}; {', '.join(controls)}"
                  f"{', perturbed' if a.perturb else ''})", rows, COLUMNS, notes)
    return rows


if __name__ == "__main__":
    main()
