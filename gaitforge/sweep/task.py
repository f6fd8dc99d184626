"""One design, run where a Dask worker (or the caller) runs it: build the variant, plan it, optionally
verify it in MuJoCo, and hand back its results row and its plan folder's files.

``run_design`` is pure and idempotent: it reads only its task, writes only into a temporary folder it
removes, and a re-run of the same task (a worker that died) gives the same row. A plan that fails or
is refused is a row with ``converged = False`` and its reason, never an exception.
"""
from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaitforge.plan_character import CHARACTER_DIR   # in a plan folder: the design as URDF + character file
from gaitforge.sweep.design import build_variant, design_key
from gaitforge.sweep.spec import Vary
from gaitforge.sweep.store import RETRY_REASON
from planner.settings import PlanSettings
from sim_playback.errors import PhysicsEngineMissing
from urdf_io.morphology import Morphology


@dataclass(frozen=True)
class DesignTask:
    """What a worker needs: the base character, the base settings, the varies and this design's values."""

    key: str
    base: Morphology
    settings: PlanSettings
    varies: tuple[Vary, ...]
    values: tuple[tuple[str, object], ...]
    verify: bool
    plan_dir: str                  # relative to the sweep's output folder


@dataclass(frozen=True)
class DesignResult:
    """``row``: (column, value) of results.csv; ``files``: (name, bytes) of the plan folder."""

    key: str
    row: tuple[tuple[str, object], ...]
    files: tuple[tuple[str, bytes], ...]


def worker_address() -> str:
    """The address of the Dask worker running this, or '' outside one."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except Exception:
        return ""


def peak_torque_ratio(traj, report: dict) -> float:
    """Largest |tau| / effort limit over the plan, of the worst joint (moving joints from the
    trajectory; in sagittal mode also the held joints' inverse-dynamics torques)."""
    ratios = [0.0]
    act = np.asarray(traj.joint_active, dtype=bool)
    lim = np.asarray(traj.joint_effort_max, dtype=float)
    ok = act & np.isfinite(lim) & (lim > 0)
    if ok.any() and len(traj.tau):
        ratios.append(float((np.abs(traj.tau[:, ok]) / lim[ok]).max()))
    for j in (report.get("held_joints") or {}).get("joints", {}).values():
        if j.get("peak_ratio") is not None:
            ratios.append(float(j["peak_ratio"]))
    return max(ratios)


def _one_line(e: BaseException) -> str:
    return f"{type(e).__name__}: {' '.join(str(e).split())}"


def _verify(m: Morphology, folder: Path) -> dict:
    """MuJoCo replay under the plan's feedback law (as `gaitforge verify`); writes verify.json."""
    import json

    from planner.gains import Gains
    from planner.trajectory import Trajectory, load_report
    from sim_playback.replay import verify

    gains = Gains.load(folder / "gains.npz") if (folder / "gains.npz").exists() else None
    v = verify(Trajectory.load(folder / "trajectory.npz"), m, load_report(folder / "trajectory.npz"), gains=gains)
    (folder / "verify.json").write_text(json.dumps(v.to_dict(), indent=2, allow_nan=False) + "\n")
    return {"verified": bool(v.verifies), "reason": "" if v.verifies else "not verified: " + ", ".join(v.failed)}


def run_design(task: DesignTask, worker: str | None = None) -> DesignResult:
    """Plan one design (see the module docstring). ``worker`` names who ran it (default: the Dask
    worker's address)."""
    from planner.errors import PlannerInputError
    from planner.plan import plan
    from urdf_io.writer import write_character

    row: dict = dict(task.values)
    row.update(converged=False, solve_s=math.nan, cost_of_transport=math.nan, peak_torque_ratio=math.nan,
               peak_grf_bw=math.nan, verified=None, worker=worker if worker is not None else worker_address(),
               plan_dir=task.plan_dir, design=task.key, reason="", iterations=0, mass_kg=math.nan,
               distance_m=math.nan)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="gaitforge-sweep-") as tmp:
        folder = Path(tmp)
        try:
            m, s = build_variant(task.base, task.settings, task.varies, task.values)
            key = design_key(m, s, task.verify)
            if key != task.key:
                raise RuntimeError(f"the worker built design {key}, the client asked for {task.key} "
                                   "(are both running the same gaitforge?)")
            row["mass_kg"] = m.total_mass
            write_character(m, folder / CHARACTER_DIR, m.name)
            r = plan(m, s, folder, quiet=True)
            rep = r.report
            row.update(converged=bool(r.converged), solve_s=float(rep["wall_s"]["total"]),
                       cost_of_transport=float(rep["cost_of_transport"]),
                       peak_torque_ratio=peak_torque_ratio(r.trajectory, rep),
                       peak_grf_bw=float(rep["loads"]["peak_normal_bw"]), iterations=int(rep["iterations"]),
                       distance_m=float(rep["distance_m"]))
            if not r.converged:
                bad = [k for k, ok in rep["within_tolerance"].items() if not ok]
                row["reason"] = (f"IPOPT: {r.status}" + (f"; residuals over tolerance: {', '.join(bad)}" if bad else ""))
            elif task.verify:
                try:
                    row.update(_verify(m, folder))
                except (ImportError, PhysicsEngineMissing) as e:   # no MuJoCo on this worker: a re-run plans it again
                    row.update(verified=False, reason=f"{RETRY_REASON} {_one_line(e)}")
                except Exception as e:  # a replay that cannot run is a failed verification, said so
                    row.update(verified=False, reason=f"verify error: {_one_line(e)}")
        except PlannerInputError as e:
            row["reason"] = f"refused: {' '.join(str(e).split())}"
        except Exception as e:  # a design that breaks is a row with its reason, never a crashed sweep
            row["reason"] = f"error: {_one_line(e)}"
        if not math.isfinite(row["solve_s"]):
            row["solve_s"] = time.monotonic() - t0
        files = tuple((str(p.relative_to(folder)), p.read_bytes()) for p in sorted(folder.rglob("*")) if p.is_file())
    return DesignResult(key=task.key, row=tuple(row.items()), files=files)
