"""Where a replay's contacts part from the plan's.

A replay that falls usually parts from its plan at a contact first: a foot the plan loads that the
replay leaves in the air (it touched down late, or was flung off), or a foot the plan swings that the
replay puts on the ground (it struck early: a toe stubbed, a body sitting low). This module compares,
sample by sample, the normal force the plan gives each contact (its step's, in body weights) with the
one MuJoCo gave it, and names the first lasting disagreement of each kind.

A contact is loaded at or above ``LOADED_BW`` and unloaded at or below ``UNLOADED_BW``; between the two
nothing is decided (loading and unloading ramps). A disagreement counts when it lasts ``HOLD_S``.
Pure functions on arrays; ``sim_playback.replay`` calls them on every replay.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOADED_BW = 0.3        # body weights: a contact at or above this is loaded
UNLOADED_BW = 0.05     # ... at or below this, unloaded
HOLD_S = 0.01          # s: a disagreement must last this long to count


@dataclass(frozen=True)
class ContactMismatch:
    """One lasting disagreement: ``kind`` "missing" (the plan loads the contact, the replay does not) or
    "unplanned" (the replay loads a contact the plan keeps unloaded), from ``t`` s for ``duration`` s,
    with the mean planned and replayed normal forces over it (body weights)."""

    kind: str
    contact: str
    t: float
    duration: float
    planned_bw: float
    replay_bw: float

    def describe(self) -> str:
        what = "planned loaded, replay unloaded" if self.kind == "missing" else "planned unloaded, replay loaded"
        return (f"{self.contact} at {self.t:.3f} s for {1e3 * self.duration:.0f} ms ({what}: planned "
                f"{self.planned_bw:.2f} bw, replay {self.replay_bw:.2f} bw)")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "contact": self.contact, "t_s": float(self.t), "duration_s": float(self.duration),
                "planned_bw": float(self.planned_bw), "replay_bw": float(self.replay_bw)}


def planned_at(t: np.ndarray, t_nodes: np.ndarray, fn_plan: np.ndarray) -> np.ndarray:
    """(M, nc) the plan's normal force at sample times ``t`` (M,): that of the step containing each
    (``fn_plan`` (N, nc) per step over nodes ``t_nodes`` (N+1,); held over the step, as planned)."""
    k = np.clip(np.searchsorted(t_nodes, t, side="right") - 1, 0, len(fn_plan) - 1)
    return fn_plan[k]


def mismatches(t: np.ndarray, fn_replay: np.ndarray, fn_planned: np.ndarray, names, *, until: float | None = None,
               hold: float = HOLD_S) -> tuple[ContactMismatch, ...]:
    """Every lasting disagreement, in time order, between the replay's normal forces ``fn_replay`` and the
    plan's ``fn_planned`` (both (M, nc) body weights at the sample times ``t`` (M,)), up to ``until`` s."""
    t = np.asarray(t, dtype=float)
    keep = t <= until if until is not None else np.ones(len(t), dtype=bool)
    t, fr, fp = t[keep], np.asarray(fn_replay, float)[keep], np.asarray(fn_planned, float)[keep]
    out = []
    if len(t) < 2:
        return ()
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    for kind, bad in (("missing", (fp >= LOADED_BW) & (fr <= UNLOADED_BW)),
                      ("unplanned", (fp <= UNLOADED_BW) & (fr >= LOADED_BW))):
        for c, name in enumerate(names):
            run = np.flatnonzero(bad[:, c])
            if not len(run):
                continue
            # split into runs of consecutive samples
            for seg in np.split(run, np.flatnonzero(np.diff(run) > 1) + 1):
                dur = float(dt[seg].sum())
                if dur + 1e-12 >= hold:
                    out.append(ContactMismatch(kind, str(name), float(t[seg[0]]), dur, float(fp[seg, c].mean()),
                                               float(fr[seg, c].mean())))
    return tuple(sorted(out, key=lambda m: m.t))


def agreement(fn_replay: np.ndarray, fn_planned: np.ndarray) -> float:
    """Share of (sample, contact) pairs where plan and replay agree: both loaded or both unloaded, among
    those where both are decided (outside the ramps between the two thresholds); nan if none are."""
    fr, fp = np.asarray(fn_replay, float), np.asarray(fn_planned, float)
    dec = ((fr >= LOADED_BW) | (fr <= UNLOADED_BW)) & ((fp >= LOADED_BW) | (fp <= UNLOADED_BW))
    if not dec.any():
        return float("nan")
    same = (fr >= LOADED_BW) == (fp >= LOADED_BW)
    return float(same[dec].mean())
