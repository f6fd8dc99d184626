"""Running IPOPT: options, a progress line every few iterations, clean Ctrl-C and --max-time stops."""
from __future__ import annotations

import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from planner.nlp import NLP

_ITER_LINE = re.compile(r"^\s*(\d+)r?\s+([-+0-9.eE]+)\s+([-+0-9.eE]+)\s+([-+0-9.eE]+)\s+")
# "Stopped_Within_Tolerance": our own stop at the first iterate whose eps and every constraint row
# are within the asked-for tolerances (IPOPT would go on lowering eps, the objective, below them)
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Stopped_Within_Tolerance")
ACCEPT_VIOL = 10.0    # an accept test is tried at iterates whose rows are within this x constr_viol_tol ...
ACCEPT_EVERY = 5      # ... at most every this many iterations (it costs a residual check)


@dataclass
class SolveOutcome:
    x: np.ndarray
    status: str
    success: bool
    iterations: int
    wall: float
    interrupted: bool
    t_eval: float = 0.0
    t_ipopt: float = 0.0
    t_setup: float = 0.0
    lam_g: np.ndarray | None = None
    lam_x: np.ndarray | None = None
    stats: dict = field(default_factory=dict)
    t_first: float | None = None      # time.monotonic() of the first iterate (None: there was none)

    @property
    def halted(self) -> bool:
        """Stopped from outside (Ctrl-C, stop event) or by its wall-clock limit: the plan ends here."""
        return self.interrupted or self.status == "Maximum_WallTime_Exceeded"

    @property
    def lam(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lam_x, lam_g) to warm-start a nearby solve (``solve(lam=...)``), None if the solver gave none."""
        return None if self.lam_x is None or self.lam_g is None else (self.lam_x, self.lam_g)


class _Monitor(ca.Callback):
    """IPOPT iteration callback: keeps the latest iterate, stops on Ctrl-C or a wall-clock limit."""

    def __init__(self, nx: int, ng: int, stop: threading.Event, deadline: float | None, eps_index: int,
                 report, target: tuple | None = None, accept=None):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.stop, self.deadline = nx, ng, stop, deadline
        self.eps_index, self.report = eps_index, report
        self.target = target          # (eps, lbg, ubg, constraint tolerance): stop once an iterate meets it
        self.accept = accept          # x -> bool: also stop at an iterate with eps on target, rows within
        self.last_accept_try = -ACCEPT_EVERY   # ACCEPT_VIOL x the tolerance, that it accepts
        self.x = None
        self.iters = 0
        self.timed_out = False
        self.reached = False
        self.t_first = None           # time.monotonic() at the first iterate
        self.construct("monitor", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.x = np.array(arg[0]).ravel()
        if self.t_first is None:
            self.t_first = time.monotonic()
        self.iters += 1
        self.report.eps = float(self.x[self.eps_index])
        if self.deadline is not None and time.monotonic() > self.deadline:
            self.timed_out = True
            return [1]
        if self.target is not None:
            eps, lbg, ubg, tol = self.target
            g = np.array(arg[2]).ravel()
            viol = max(float(np.max(lbg - g, initial=0.0)), float(np.max(g - ubg, initial=0.0)))
            if self.report.eps <= eps and viol <= tol:
                self.reached = True
                return [1]
            if (self.accept is not None and self.report.eps <= eps and viol <= ACCEPT_VIOL * tol
                    and self.iters - self.last_accept_try >= ACCEPT_EVERY):
                # rows not yet within constr_viol_tol, but perhaps the plan already passes its check
                self.last_accept_try = self.iters
                if self.accept(self.x):
                    self.reached = True
                    return [1]
        return [1 if self.stop.is_set() else 0]


class _Progress:
    """Tails IPOPT's log file and prints one line per ``every`` iterations."""

    def __init__(self, log: Path, label: str, every: int = 10, stream=sys.stderr):
        self.log, self.label, self.every, self.stream = log, label, every, stream
        self.eps = float("nan")
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)

    def _run(self):
        pos = 0
        while not self._stop.is_set():
            time.sleep(0.25)
            try:
                with open(self.log, "r", errors="replace") as fh:
                    fh.seek(pos)
                    chunk = fh.read()
                    pos = fh.tell()
            except OSError:
                continue
            for line in chunk.splitlines():
                m = _ITER_LINE.match(line)
                if m and self.stream is not None and int(m.group(1)) % self.every == 0:
                    it, obj, inf_pr, inf_du = int(m.group(1)), float(m.group(2)), float(m.group(3)), float(m.group(4))
                    print(f"  [{self.label}] iter {it:5d}  objective {obj:10.4e}  inf_pr {inf_pr:8.2e}  "
                          f"inf_du {inf_du:8.2e}  eps {self.eps:8.2e}  {time.monotonic() - self.t0:7.1f} s",
                          file=self.stream, flush=True)


def solve(nlp: NLP, x0: np.ndarray, *, f=None, lbw=None, ubw=None, log_path: Path, label: str,
          mu_init: float | None = None, stop: threading.Event | None = None, deadline: float | None = None,
          quiet: bool = False, eps_target: float | None = None, lam: tuple[np.ndarray, np.ndarray] | None = None,
          accept=None) -> SolveOutcome:
    """Solve ``nlp`` (objective ``f`` if given) from ``x0``, writing IPOPT's log to ``log_path``.
    ``eps_target``: stop, successfully, at the first iterate with eps at most this and every
    constraint within ``constr_viol_tol``; with ``accept`` (x -> bool) also at the first with eps at
    most that, every constraint within ``ACCEPT_VIOL`` x ``constr_viol_tol`` and ``accept(x)`` true
    (tried every ``ACCEPT_EVERY`` iterations). ``lam``: (lam_x, lam_g), the
    multipliers of a nearby problem's solution ``x0``: IPOPT starts from them (warm_start_init_point)
    and moves ``x0`` off its bounds by 1e-9 only (its default push of 1e-2 scatters a warm start's
    resting contacts and zero forces; without multipliers a small push stalls it at the bounds)."""
    s = nlp.settings
    stop = stop or threading.Event()
    progress = _Progress(log_path, label, stream=None if quiet else sys.stderr)
    eps_index = nlp.vars.slice("eps").start
    target = None if eps_target is None else (eps_target, nlp.lbg, nlp.ubg, s.constr_viol_tol)
    monitor = _Monitor(nlp.vars.n, nlp.ng, stop, deadline, eps_index, progress, target,
                       accept if eps_target is not None else None)
    opts = {
        "ipopt.linear_solver": s.linear_solver,
        "ipopt.tol": s.tol,
        "ipopt.constr_viol_tol": s.constr_viol_tol,
        "ipopt.acceptable_constr_viol_tol": s.constr_viol_tol,
        "ipopt.max_iter": s.max_iter,
        "ipopt.print_level": 5 if s.verbose else 0,
        "ipopt.output_file": str(log_path),
        "ipopt.file_print_level": 5,
        "ipopt.sb": "yes",
        "ipopt.mu_strategy": "monotone",
        "print_time": False,
        "iteration_callback": monitor,
        "iteration_callback_step": 1,
        "error_on_fail": False,
    }
    if s.linear_solver == "mumps":
        opts["ipopt.mumps_pivot_order"] = s.mumps_pivot_order
    if mu_init is not None:
        opts["ipopt.mu_init"] = mu_init
    warm = {}
    if lam is not None:
        opts["ipopt.warm_start_init_point"] = "yes"
        for name in ("bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac", "mult_bound_push"):
            opts[f"ipopt.warm_start_{name}"] = 1e-9
        warm = {"lam_x0": lam[0], "lam_g0": lam[1]}
    for name, value in s.ipopt_options:
        opts[f"ipopt.{name}"] = value
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log_path.write_text("")
    t_setup = time.monotonic()
    f = nlp.f if f is None else f
    opts.update(nlp.derivatives(f))
    solver = ca.nlpsol("gait", "ipopt", nlp.problem(f), opts)
    t_setup = time.monotonic() - t_setup
    t0 = time.monotonic()
    progress.t0 = t0
    progress.start()
    try:
        res = solver(x0=x0, lbx=nlp.lbw if lbw is None else lbw, ubx=nlp.ubw if ubw is None else ubw,
                     lbg=nlp.lbg, ubg=nlp.ubg, **warm)
        wall = time.monotonic() - t0
    finally:
        progress.close()
    st = solver.stats()
    status = st.get("return_status", "unknown")
    x = np.array(res["x"]).ravel()
    if monitor.reached:
        status = "Stopped_Within_Tolerance"   # at the asked-for eps, every constraint within tolerance
        x = monitor.x
    interrupted = status == "User_Requested_Stop"
    if monitor.timed_out:
        status = "Maximum_WallTime_Exceeded"
    t_eval = sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))
    return SolveOutcome(x=x, status=status, success=status in SUCCESS, iterations=int(st.get("iter_count", 0)),
                        wall=wall, interrupted=interrupted and not monitor.timed_out, t_eval=t_eval, t_setup=t_setup,
                        t_ipopt=max(0.0, wall - t_eval), lam_g=np.array(res["lam_g"]).ravel(),
                        lam_x=np.array(res["lam_x"]).ravel(), t_first=monitor.t_first,
                        stats={k: v for k, v in st.items() if isinstance(v, (int, float, str, bool))})


class StopOnSignal:
    """Context manager: SIGINT (Ctrl-C) and SIGTERM (``timeout``, a batch scheduler) set an event,
    checked at each IPOPT iteration, instead of raising: the solve stops and its iterate is saved.
    ``event``: an outer one's, so that a signal during the set-up before a solve stops that solve at
    its first iterate (a KeyboardInterrupt raised there can be lost: CasADi's conversion of a numpy
    argument, DM_from_array, swallows an exception raised inside it, and the plan ran on)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, event: threading.Event | None = None):
        self.event = event if event is not None else threading.Event()

    def __enter__(self):
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            self._old = {sig: signal.signal(sig, lambda *_: self.event.set()) for sig in self.SIGNALS}
        return self.event

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False
