"""Plans checked in physics before they are kept (``gaitforge plan --tries N``).

A converged plan is one local optimum of a non-convex problem; whether physics can follow it is
partly a lottery (bench/NOTES.md, twenty-sixth session: the seven default tasks solved with a
mathematically equivalent linear-solver ordering gave other optima; the Humanoid's reach fell, and
the Giraffe's failed three perturbations, where all seven had passed).
So ``plan_until_it_replays`` checks each converged plan as ``gaitforge verify`` does by default
(residuals, steps against continuous time, and a MuJoCo replay under the plan's own feedback law:
90-110% of the distance, no fall) and, when it fails or does not converge, plans again from another
gait seed (``seed_variants``: a reach's stride frequency, a cycle's leg swing), keeping the first plan
that verifies, else the best of the tries. Every try is recorded in report.json ``replay_tries``.
"""
from __future__ import annotations

import math
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from planner.plan import PlanResult, replace_plan_files, write_report
from planner.settings import PlanSettings

# the gait seeds tried after the first: a reach's stride frequencies, in sqrt(g / L); a cycle's leg swing,
# x its default (a mirrored cycle's seed has a whole odd number of strides per period, so a nearby stride
# frequency is the same seed)
SEED_STRIDES = (0.22, 0.4, 0.26, 0.35)
SEED_AMPLITUDES = (0.7, 1.4, 0.85, 1.2)
DEFAULT_TRIES = 3
MAX_TRIES = 1 + len(SEED_STRIDES)


def seed_variants(s: PlanSettings, tries: int) -> list[tuple[float, float]]:
    """(seed_stride, seed_amplitude) of each try, at most ``tries``: the settings' own first, the default
    seed next if that was another, then a reach's other stride frequencies or a cycle's other swings."""
    d = (PlanSettings.seed_stride, PlanSettings.seed_amplitude)
    if s.task == "cycle":
        more = [(s.seed_stride, a) for a in (d[1],) + SEED_AMPLITUDES]
    else:
        more = [(f, s.seed_amplitude) for f in (d[0],) + SEED_STRIDES]
    out = [(s.seed_stride, s.seed_amplitude)]
    for v in more:
        if not any(math.isclose(v[0], o[0]) and math.isclose(v[1], o[1]) for o in out):
            out.append(v)
    return out[:max(1, tries)]


@dataclass(frozen=True)
class TryOutcome:
    """One try: the seed it started from, how its solve ended and how its replay went (None: not replayed)."""

    seed_stride: float
    seed_amplitude: float
    converged: bool
    interrupted: bool
    status: str
    iterations: int
    wall_s: float
    verifies: bool | None = None
    failed: tuple[str, ...] = ()
    distance_pct: float | None = None
    fell_at_s: float | None = None
    fell_reason: str | None = None
    check_s: float = 0.0
    error: str | None = None          # the check could not run (then the plan counts as not verified)

    @property
    def replayed(self) -> bool:
        return self.verifies is not None and self.error is None and self.distance_pct is not None

    def rank(self) -> tuple:
        """Larger is better: verified, then converged, then replayed without a fall, then the replay's
        distance nearest the plan's, then falling later."""
        d = self.distance_pct if self.replayed and math.isfinite(self.distance_pct) else -1e9
        return (bool(self.verifies), self.converged, self.replayed and self.fell_at_s is None,
                -abs(100.0 - d), self.fell_at_s or 0.0)

    def replay_text(self) -> str:
        """The replay in words."""
        if self.interrupted:
            return "not replayed (interrupted)"
        if not self.converged:
            return "not replayed (not converged)"
        if self.error:
            return f"could not run ({self.error})"
        return (f"{self.distance_pct:.1f}% of the distance, "
                + (f"fell at {self.fell_at_s:.2f} s ({self.fell_reason})" if self.fell_at_s is not None else "no fall")
                + ("; verifies" if self.verifies else "; does NOT verify: " + ", ".join(self.failed)))

    def describe(self) -> str:
        if self.interrupted:
            return f"interrupted ({self.status})"
        if not self.converged:
            return f"did not converge ({self.status}; {self.iterations} iterations)"
        return f"converged ({self.iterations} iterations, {self.wall_s:.0f} s); replay under its law: {self.replay_text()}"

    @classmethod
    def from_dict(cls, d: dict) -> "TryOutcome":
        """The inverse of :meth:`to_dict` (a report.json ``replay_tries`` entry)."""
        d = dict(d)
        d["distance_pct"] = d.pop("replay_distance_pct", None)
        d["failed"] = tuple(d.get("failed") or ())
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})

    def to_dict(self) -> dict:
        d = asdict(self)
        d["replay_distance_pct"] = d.pop("distance_pct")
        d["failed"] = list(self.failed)
        return d


def describe_seed(stride: float, amplitude: float) -> str:
    """A gait seed in words, with the options that plan from it."""
    return (f"strides at {stride:g} sqrt(g/L), swing x {amplitude:g} (--seed-stride {stride:g}"
            + (f" --seed-amplitude {amplitude:g}" if amplitude != 1.0 else "") + ")")


def check_plan(plan_dir: Path) -> dict:
    """``gaitforge verify PLAN_DIR`` with its defaults, as data: verifies, failed checks, the checked
    replay's distance (%) and fall. Needs the sim extra (MuJoCo)."""
    from gaitforge.cmd_sim import plan_morph
    from planner.gains import Gains
    from planner.trajectory import Trajectory, load_report
    from sim_playback.replay import verify

    path = Path(plan_dir) / "trajectory.npz"
    traj, report = Trajectory.load(path), load_report(path)
    morph = plan_morph(traj, path, report)
    gains = Gains.load(path.with_name("gains.npz")) if path.with_name("gains.npz").exists() else None
    v = verify(traj, morph, report, gains=gains)
    return {"verifies": bool(v.verifies), "failed": tuple(v.failed), "distance_pct": 100.0 * v.replay.distance_ratio,
            "fell_at_s": v.replay.fell_at, "fell_reason": v.replay.fell_reason}


def can_check() -> bool:
    """Whether plans can be replayed here: the sim extra (MuJoCo) is installed."""
    try:
        import mujoco  # noqa: F401

        import sim_playback.replay  # noqa: F401
    except (ImportError, OSError):
        return False
    return True


# a try whose nested stage (a finer step, the free cycle) was interrupted: the user stopped it
NESTED_INTERRUPTS = ("step_refinement_interrupted", "free_cycle_interrupted")


def _stopped(r: PlanResult, stop: threading.Event | None) -> bool:
    return r.interrupted or any(r.report.get(k) for k in NESTED_INTERRUPTS) or bool(stop is not None and stop.is_set())


def _outcome(s: PlanSettings, r: PlanResult, wall: float, check, stopped: bool) -> TryOutcome:
    base = dict(seed_stride=s.seed_stride, seed_amplitude=s.seed_amplitude, converged=r.converged,
                interrupted=stopped, status=r.status, iterations=int(r.report.get("iterations", 0)), wall_s=wall)
    if not r.converged or stopped or r.out_dir is None:
        return TryOutcome(**base)
    t0 = time.monotonic()
    try:
        c = check(r.out_dir)
        fields = {k: c.get(k) for k in ("verifies", "failed", "distance_pct", "fell_at_s", "fell_reason")}
        fields["failed"] = tuple(fields["failed"] or ())
        return TryOutcome(**base, **fields, check_s=time.monotonic() - t0)
    except Exception as e:      # a replay that cannot run is reported, and the plan counts as not verified
        return TryOutcome(**base, verifies=False, error=f"{type(e).__name__}: {e}", check_s=time.monotonic() - t0)


def plan_until_it_replays(m, s: PlanSettings, out_dir: str | Path, *, planner, tries: int = DEFAULT_TRIES,
                          check=check_plan, quiet: bool = False, stop: threading.Event | None = None,
                          log=print) -> PlanResult:
    """``planner(m, s, out_dir)`` from the gait seed; while the plan does not converge or does not verify
    (``check``, default :func:`check_plan`) and tries are left, plan again from the next gait seed of
    ``seed_variants`` (the first try uses ``s``'s own), in a temporary folder. The first plan that
    verifies is kept, else the best by :meth:`TryOutcome.rank`; its files end up in ``out_dir`` and its
    report.json has ``replay_tries`` (every try, in order) and ``replay_kept`` (the kept try's index).
    A check that cannot run (no MuJoCo, a replay error) ends the tries: another seed would not mend it.
    ``s.max_time`` covers all tries; an interrupted try (``stop`` set, also during a replay) ends them
    and keeps the best plan so far (report ``replay_tries_interrupted``); an interrupted first try is
    returned as ``planner`` left it."""
    out = Path(out_dir)
    t_start = time.monotonic()
    seeds = seed_variants(s, tries)
    outcomes: list[TryOutcome] = []
    best: tuple[int, PlanResult] | None = None
    ended = ""
    with tempfile.TemporaryDirectory(prefix="gaitforge-try-") as tmp_root:
        for i, (stride, amp) in enumerate(seeds):
            left = None if s.max_time is None else s.max_time - (time.monotonic() - t_start)
            if i and left is not None and left <= 0:
                ended = f"--max-time {s.max_time:g} s spent after {i} of {len(seeds)} tries"
                break
            si = s.with_(seed_stride=stride, seed_amplitude=amp, max_time=left).validate()
            if i:
                log(f"  try {i} {outcomes[-1].describe()}: planning again from another gait seed, "
                    f"{describe_seed(stride, amp)} (try {i + 1} of {len(seeds)}; --tries 1 keeps the first plan)")
            t0 = time.monotonic()
            r = planner(m, si, out if i == 0 else Path(tmp_root) / f"try{i + 1}", quiet=quiet, stop=stop)
            stopped = _stopped(r, stop)
            o = _outcome(si, r, time.monotonic() - t0, check, stopped)
            outcomes.append(o)
            if i == 0 and stopped:                # the first try stopped: as planner left it
                return r
            if not stopped and (best is None or o.rank() > outcomes[best[0]].rank()):
                best = (i, r)
            stopped = stopped or bool(stop is not None and stop.is_set())    # Ctrl-C during the replay
            if stopped or o.verifies or o.error:
                if o.error:
                    ended = "the replay could not run"
                break
        k, r = best
        if k and r.out_dir is not None:          # a later try won: its files replace the first's
            replace_plan_files(Path(r.out_dir), out)
            r = replace(r, out_dir=out)
        r.report["replay_tries"] = [o.to_dict() for o in outcomes]
        r.report["replay_kept"] = k
        if stopped:
            r.report["replay_tries_interrupted"] = True
        if ended:
            r.report["replay_tries_ended"] = ended
        write_report(out, r.report)
    if len(outcomes) > 1:
        log(f"  kept try {k + 1} of {len(outcomes)}" + (f" ({ended})" if ended else "") + f": {outcomes[k].describe()}")
    return r
