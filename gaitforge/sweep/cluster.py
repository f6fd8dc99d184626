"""The Dask client of a sweep: a LocalCluster of single-threaded worker processes, or a running
scheduler (``--scheduler tcp://HOST:PORT``) whose workers may be on many machines.

Processes, not threads, by default: IPOPT (with MUMPS) and CasADi do not document thread safety, the
planner's per-iteration Python callback holds the GIL, and a solver that crashes takes down only its
own worker process, whose task the scheduler then runs again elsewhere (bench/results/sweep_throughput.md
has what two threads in one process measured).
"""
from __future__ import annotations

import logging
import os
from contextlib import contextmanager

from gaitforge.sweep.errors import SchedulerError, SweepExtraMissingError

EXTRA_HINT = "pip install 'gaitforge[sweep]'"


def require_dask() -> None:
    """Raise SweepExtraMissingError (one line naming the extra) unless Dask distributed and tqdm import."""
    try:
        import distributed  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError as e:
        raise SweepExtraMissingError(f"sweeps run on Dask distributed, which is not installed ({e.name} is "
                                     f"missing): {EXTRA_HINT}") from None


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, threads_per_worker: int = 1,
                dashboard_address: str = ":8787"):
    """Yield a connected ``distributed.Client``: to ``scheduler`` when given, else to a new LocalCluster
    of ``workers`` processes (default one per core) with ``threads_per_worker`` threads each. Closed on
    exit (the LocalCluster's worker processes end with it)."""
    require_dask()
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler)      # waits dask's distributed.comm.timeouts.connect (30 s)
        except (OSError, TimeoutError) as e:
            raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({' '.join(str(e).split()) or type(e).__name__})") from None
        except (ValueError, TypeError) as e:      # a malformed address: dask's own parse error
            raise SchedulerError(f"--scheduler {scheduler}: not a scheduler address, expected tcp://HOST:PORT "
                                 f"({' '.join(str(e).split())})") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=threads_per_worker,
                           processes=True, silence_logs=logging.ERROR, dashboard_address=dashboard_address,
                           preload=["gaitforge.sweep.worker_setup"])
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def dashboard(client) -> str:
    """The dashboard's address, or why there is none."""
    try:
        link = client.dashboard_link
    except Exception:
        link = ""
    return link or "(no dashboard: the scheduler serves none; it needs bokeh)"
