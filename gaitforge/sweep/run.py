"""Run a sweep: designs that DIR/results.csv lacks go to Dask, each row is saved as it arrives, and
at the end DIR gets results.parquet (with pyarrow) and the plots."""
from __future__ import annotations

import sys
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from gaitforge.sweep.design import Design, base_settings, check_targets, designs
from gaitforge.sweep.errors import SweepSpecError
from gaitforge.sweep.spec import RESULT_COLUMNS, SweepSpec, load_spec
from gaitforge.sweep.store import ResultStore, check_header, done_keys, finished, parse_row, write_parquet
from gaitforge.sweep.task import DesignResult, DesignTask
from planner.settings import PlanSettings
from urdf_io import load_character
from urdf_io.morphology import Morphology

PLANS_DIR = "plans"


@dataclass(frozen=True)
class Prepared:
    """A checked spec, its base character and settings, and every design."""

    spec: SweepSpec
    base: Morphology
    settings: PlanSettings
    designs: tuple[Design, ...]

    @property
    def columns(self) -> list[str]:
        return list(self.spec.names) + list(RESULT_COLUMNS)

    def task(self, d: Design) -> DesignTask:
        return DesignTask(key=d.key, base=self.base, settings=self.settings, varies=self.spec.varies,
                          values=d.values, verify=self.spec.verify, plan_dir=f"{PLANS_DIR}/{d.key}")


@dataclass(frozen=True)
class SweepOutcome:
    total: int
    skipped: int                    # already in results.csv
    planned: int                    # rows written by this run
    converged: int                  # of all the spec's designs with rows
    lost: tuple[str, ...] = ()      # designs whose task Dask gave up on (workers died repeatedly)
    interrupted: bool = False
    files: tuple[Path, ...] = ()    # parquet and plots written


def prepare(spec_path: str | Path) -> Prepared:
    """Parse the spec, load its character, check every vary against it, enumerate the designs."""
    spec = load_spec(spec_path)
    base = load_character(spec.character)
    check_targets(spec, base)
    settings = base_settings(spec, base)
    if spec.verify:
        try:
            import sim_playback.replay  # noqa: F401
        except ImportError:
            raise SweepSpecError(f"{spec.path}: verify: true needs MuJoCo: pip install 'gaitforge[sim]'") from None
    return Prepared(spec=spec, base=base, settings=settings, designs=tuple(designs(spec, base, settings)))


def _fmt(row: dict) -> str:
    if row["converged"]:
        ver = "" if row["verified"] is None else (", verified" if row["verified"] else f", {row['reason']}")
        what = (f"converged, cost of transport {row['cost_of_transport']:.3f}, torque {row['peak_torque_ratio']:.2f} "
                f"of its limit{ver}")
    else:
        what = f"NOT converged ({row['reason']})"
    where = f" on {row['worker']}" if row["worker"] else ""
    return f"{what} ({row['solve_s']:.1f} s{where})"


def typed_rows(p: Prepared, store: ResultStore) -> list[dict]:
    """This spec's rows of results.csv, typed, in the spec's design order."""
    numeric = {v.name for v in p.spec.varies if v.numeric}
    by_key = {r["design"]: parse_row(r, numeric) for r in store.rows()}
    return [by_key[d.key] for d in p.designs if d.key in by_key]


def run_sweep(p: Prepared, out: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              threads_per_worker: int = 1, progress: bool = True, plots: bool = True, echo=print,
              dashboard_address: str = ":8787") -> SweepOutcome:
    """Plan every design of ``p`` that ``out``/results.csv lacks (see the module docstring). Ctrl-C
    stops it cleanly: the rows written stay, and a re-run goes on from there."""
    from gaitforge.sweep.cluster import dashboard, dask_client

    out = Path(out)
    check_header(out, p.columns)
    before = done_keys(out)
    todo = [d for d in p.designs if d.key not in before]
    skipped = len(p.designs) - len(todo)
    echo(f"{p.spec.path}: {len(p.designs)} designs ({p.spec.mode}) of {p.base.name}; {skipped} already in "
         f"{out / 'results.csv'}, {len(todo)} to plan")
    planned, lost, interrupted = 0, [], False
    with ExitStack() as stack:
        # the cluster first: a missing extra or an unreachable scheduler leaves DIR as it was
        client = stack.enter_context(dask_client(scheduler, workers, threads_per_worker, dashboard_address)) \
            if todo else None
        store = stack.enter_context(ResultStore(out, p.columns))
        moved = store.set_aside({d.key for d in p.designs})
        if moved:
            echo(f"  {moved} row{'s' if moved != 1 else ''} of {out / 'results.csv'} {'are' if moved != 1 else 'is'} "
                 "of designs this spec no longer has (its [plan], varies or character changed): moved to "
                 f"{out / 'results-earlier.csv'}")
        n_conv = sum(1 for r in typed_rows(p, store) if r["converged"] and finished(r))   # a row planned again counts once
        if todo:
            from distributed import as_completed
            from tqdm import tqdm

            info = client.scheduler_info()
            nw = len(info.get("workers", {}))
            echo(f"Dask scheduler {info.get('address', scheduler)}, {nw} worker{'s' if nw != 1 else ''}"
                 + (" (none yet: waiting for workers to join)" if nw == 0 else "")
                 + f"; dashboard {dashboard(client)}")
            done = store.done_keys()              # read again under the folder's lock
            todo = [d for d in todo if d.key not in done]
            labels = {d.key: d.label() for d in todo}
            futures = [client.submit(_run, p.task(d), key=f"design-{d.key}", pure=True) for d in todo]
            bar = tqdm(total=len(p.designs), initial=skipped, desc="designs", unit="design", file=sys.stderr,
                       disable=not progress, dynamic_ncols=True, mininterval=0.5, smoothing=0.1)
            bar.set_postfix_str(f"converged {n_conv}")

            def say(line: str) -> None:       # a line per design, above the bar
                if progress:
                    bar.write(line, file=sys.stdout)
                    sys.stdout.flush()
                else:
                    echo(line)
            try:
                for fut in as_completed(futures):
                    key = fut.key[len("design-"):] if isinstance(fut.key, str) else str(fut.key)
                    try:
                        res: DesignResult = fut.result()
                    except Exception as e:      # KilledWorker: Dask ran it on workers that died, and gave up
                        lost.append(key)
                        say(f"  {labels.get(key, key)}: LOST ({type(e).__name__}: {' '.join(str(e).split())[:200]});"
                            " not saved, a re-run tries it again")
                        fut.release()
                        continue
                    row = dict(res.row)
                    store.add(res.key, row, res.files)
                    fut.release()
                    planned += 1
                    n_conv += bool(row["converged"])
                    bar.update(1)
                    bar.set_postfix_str(f"converged {n_conv}")
                    say(f"  [{skipped + planned}/{len(p.designs)}] {labels[res.key]}: {_fmt(row)}")
            except KeyboardInterrupt:
                interrupted = True
                client.cancel(futures)
            finally:
                bar.close()
        files: list[Path] = []
        rows = typed_rows(p, store)
        if write_parquet(rows, out / "results.parquet", p.columns, {v.name for v in p.spec.varies if not v.numeric}):
            files.append(out / "results.parquet")
        if plots and rows and not interrupted:
            from gaitforge.sweep.plots import plot_cost, plot_map

            files.append(plot_cost(rows, p.spec, out / "cost_of_transport.png"))
            m = plot_map(rows, p.spec, out / "map.png")
            if m is not None:
                files.append(m)
    return SweepOutcome(total=len(p.designs), skipped=skipped, planned=planned, converged=n_conv, lost=tuple(lost),
                        interrupted=interrupted, files=tuple(files))


def _run(task: DesignTask) -> DesignResult:
    """The Dask task (a module-level function, so that workers import it rather than unpickle code)."""
    from gaitforge.sweep.task import run_design

    return run_design(task)


def summary(o: SweepOutcome, out: Path) -> str:
    done = o.skipped + o.planned
    line = (f"{done}/{o.total} designs in {out / 'results.csv'} ({o.planned} planned now, {o.skipped} from before); "
            f"{o.converged} converged")
    if o.files:
        line += "; wrote " + ", ".join(str(f) for f in o.files)
    return line
