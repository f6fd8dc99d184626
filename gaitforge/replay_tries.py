"""Plans checked in physics before they are kept (``gaitforge plan --tries N``).

A converged plan is one local optimum of a non-convex problem; whether physics can follow it is
partly a lottery (bench/NOTES.md, twenty-sixth session: the same tasks solved with a mathematically
equivalent linear-solver ordering gave other optima, and 5 of 7 of them passed where 7 of 7 had).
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
from dataclasses import dataclass, replace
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
    """(seed_stride, seed_amplitude) of each try: the settings' own first, then a reach's other stride
    frequencies or a cycle's other swings."""
    first = (s.seed_stride, s.seed_amplitude)
    if s.task == "cycle":
        more = [(s.seed_stride, a) for a in SEED_AMPLITUDES if not math.isclose(a, s.seed_amplitude)]
    else:
        more = [(f, s.seed_amplitude) for f in SEED_STRIDES if not math.isclose(f, s.seed_stride)]
    return ([first] + more)[:max(1, tries)]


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

    def rank(self) -> tuple:
        """Larger is better: verified, then converged and standing, then the replay's distance nearest
        the plan's, then falling later."""
        d = self.distance_pct if self.distance_pct is not None and math.isfinite(self.distance_pct) else -1e9
        return (bool(self.verifies), self.converged, self.converged and self.fell_at_s is None,
                -abs(100.0 - d), self.fell_at_s or 0.0)

    def describe(self) -> str:
        if self.interrupted:
            return f"interrupted ({self.status})"
        if not self.converged:
            return f"did not converge ({self.status}; {self.iterations} iterations)"
        if self.error:
            return f"converged; its replay could not run ({self.error})"
        rep = (f"{self.distance_pct:.1f}% of the distance"
               + (f", fell at {self.fell_at_s:.2f} s ({self.fell_reason})" if self.fell_at_s is not None else ", no fall"))
        return (f"converged ({self.iterations} iterations, {self.wall_s:.0f} s); replay under its law: {rep}; "
                + ("verifies" if self.verifies else "does NOT verify: " + ", ".join(self.failed)))

    @classmethod
    def from_dict(cls, d: dict) -> "TryOutcome":
        """The inverse of :meth:`to_dict` (a report.json ``replay_tries`` entry)."""
        d = dict(d)
        d["distance_pct"] = d.pop("replay_distance_pct", None)
        d["failed"] = tuple(d.get("failed") or ())
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})

    def to_dict(self) -> dict:
        return {"seed_stride": self.seed_stride, "seed_amplitude": self.seed_amplitude, "converged": self.converged, "interrupted": self.interrupted,
                "status": self.status, "iterations": self.iterations, "wall_s": self.wall_s,
                "verifies": self.verifies, "failed": list(self.failed), "replay_distance_pct": self.distance_pct,
                "fell_at_s": self.fell_at_s, "fell_reason": self.fell_reason, "check_s": self.check_s,
                "error": self.error}


def describe_seed(stride: float, amplitude: float) -> str:
    """A gait seed in words, with the options that plan from it."""
    return (f"strides at {stride:g} sqrt(g/L), swing x {amplitude:g} (--seed-stride {stride:g}"
            + (f" --seed-amplitude {amplitude:g}" if amplitude != 1.0 else "") + ")")


def check_plan(plan_dir: Path) -> dict:
    """``gaitforge verify PLAN_DIR`` with its defaults, as data: verifies, failed checks, the checked
    replay's distance (%) and fall. Needs the sim extra (MuJoCo)."""
    from gaitforge.cmd_sim import with_armature
    from gaitforge.plan_character import plan_character
    from planner.gains import Gains
    from planner.trajectory import Trajectory, load_report
    from sim_playback.replay import verify
    from urdf_io import load_character

    path = Path(plan_dir) / "trajectory.npz"
    traj, report = Trajectory.load(path), load_report(path)
    morph = with_armature(load_character(plan_character(traj.character, path)), report)
    gains = Gains.load(path.with_name("gains.npz")) if path.with_name("gains.npz").exists() else None
    v = verify(traj, morph, report, gains=gains)
    return {"verifies": bool(v.verifies), "failed": tuple(v.failed), "distance_pct": 100.0 * v.replay.distance_ratio,
            "fell_at_s": v.replay.fell_at, "fell_reason": v.replay.fell_reason}


def can_check() -> bool:
    """Whether the sim extra (MuJoCo) is installed, so plans can be replayed."""
    try:
        import sim_playback.replay  # noqa: F401
    except Exception:
        return False
    return True


def _outcome(s: PlanSettings, r: PlanResult, wall: float, plan_dir: Path | None, check) -> TryOutcome:
    base = dict(seed_stride=s.seed_stride, seed_amplitude=s.seed_amplitude, converged=r.converged, interrupted=r.interrupted, status=r.status,
                iterations=int(r.report.get("iterations", 0)), wall_s=wall)
    if not r.converged or r.interrupted or plan_dir is None:
        return TryOutcome(**base)
    t0 = time.monotonic()
    try:
        c = check(plan_dir)
    except Exception as e:      # a replay that cannot run is reported, and the plan counts as not verified
        return TryOutcome(**base, verifies=False, error=f"{type(e).__name__}: {e}", check_s=time.monotonic() - t0)
    return TryOutcome(**base, **c, check_s=time.monotonic() - t0)


def plan_until_it_replays(m, s: PlanSettings, out_dir: str | Path, *, planner, tries: int = DEFAULT_TRIES,
                          check=check_plan, quiet: bool = False, stop: threading.Event | None = None,
                          log=print) -> PlanResult:
    """``planner(m, s, out_dir)`` from the gait seed; while the plan does not converge or does not verify
    (``check``, default :func:`check_plan`) and tries are left, plan again from the next gait seed of
    ``seed_variants`` (the first try uses ``s``'s own), in a temporary folder.
    The first plan that verifies is kept, else the best by :meth:`TryOutcome.rank`; its files end up in
    ``out_dir`` and its report.json has ``replay_tries`` (every try, in order) and ``replay_kept`` (the
    kept try's index). ``--max-time`` (``s.max_time``) covers all tries; an interrupted try stops the
    tries and keeps the best plan so far (report ``replay_tries_interrupted``)."""
    out = Path(out_dir)
    t_start = time.monotonic()
    outcomes: list[TryOutcome] = []
    best: tuple[int, PlanResult] | None = None
    with tempfile.TemporaryDirectory(prefix="gaitforge-try-") as tmp_root:
        for i, (stride, amp) in enumerate(seed_variants(s, tries)):
            left = None if s.max_time is None else s.max_time - (time.monotonic() - t_start)
            if left is not None and left <= 0:
                break
            si = s.with_(seed_stride=stride, seed_amplitude=amp, max_time=left).validate()
            where = out if i == 0 else Path(tmp_root) / f"try{i + 1}"
            if i:
                o = outcomes[-1]
                log(f"  try {i} {o.describe()}: planning again from another gait seed, {describe_seed(stride, amp)} "
                    f"(try {i + 1} of {tries}; --tries 1 keeps the first plan)")
            t0 = time.monotonic()
            r = planner(m, si, where, quiet=quiet, stop=stop)
            o = _outcome(si, r, time.monotonic() - t0, r.out_dir if r.converged else None, check)
            outcomes.append(o)
            if r.interrupted:
                if best is None:          # the first try: its iterate, where plan left it
                    return r
                break
            if best is None or o.rank() > outcomes[best[0]].rank():
                best = (i, r)
            if o.verifies:
                break
        k, r = best
        if k and r.out_dir is not None:          # a later try won: its files replace the first's
            replace_plan_files(Path(r.out_dir), out)
            r = replace(r, out_dir=out)
        kept = _recorded(r, outcomes, k, out)
    if len(outcomes) > 1 or not outcomes[k].verifies:
        log(f"  kept try {k + 1} of {len(outcomes)}: {outcomes[k].describe()}")
    return kept


def _recorded(r: PlanResult, outcomes: list[TryOutcome], kept: int, out: Path | None) -> PlanResult:
    r.report["replay_tries"] = [o.to_dict() for o in outcomes]
    r.report["replay_kept"] = kept
    if outcomes[-1].interrupted and len(outcomes) > 1:
        r.report["replay_tries_interrupted"] = True
    if out is not None and (out / "report.json").exists():
        write_report(out, r.report)
    return r
