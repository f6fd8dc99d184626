"""The feedback-law contract: ``gains.npz`` beside a plan's ``trajectory.npz``.

A time-varying linear state feedback that stabilises the plan on a robot or in a simulator that
measures the full state (arrays, N intervals, N+1 nodes):

- ``t`` (N+1,) the plan's node times, s
- ``x_names`` (nx,) state coordinates: a name of the plan's ``q_names`` (its position, m or rad) or
  ``NAME.vel`` (its rate, m/s or rad/s); a sagittal base is ``base_x``, ``base_z``, ``base_pitch``
- ``x_ref`` (N+1, nx) the planned state at the nodes
- ``u_names`` (nu,) the actuated joints (a passive joint, effort limit 0, is not one); ``u_ref`` (N, nu)
  feed-forward torques, N m
- ``K`` (N, nu, nx) gains, N m per unit of state
- ``u_max`` (nu,) each joint's effort limit, N m (inf where the URDF gives none)

Law over interval k (t[k] <= t < t[k+1]): u = sat(u_ref[k] + K[k] (x(t) - x_ref(t))), with x_ref(t)
linear in time between nodes k and k+1 and sat the clip at +-u_max. Joints the plan holds still are
held at their planned value by the consumer, not by ``K``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.trajectory import TrajectoryFileError, loop_nodes, npz_error_text

_ARRAYS = ("t", "x_names", "x_ref", "u_names", "u_ref", "K", "u_max")


class GainsFileError(TrajectoryFileError):
    """A gains file is missing, unreadable, or breaks the contract (the message says which)."""


@dataclass(frozen=True, eq=False)
class Gains:
    t: np.ndarray
    x_names: tuple[str, ...]
    x_ref: np.ndarray
    u_names: tuple[str, ...]
    u_ref: np.ndarray
    K: np.ndarray
    u_max: np.ndarray

    @property
    def n_intervals(self) -> int:
        return len(self.t) - 1

    def validate(self) -> "Gains":
        N, nx, nu = len(self.t) - 1, len(self.x_names), len(self.u_names)
        want = {"t": (N + 1,), "x_ref": (N + 1, nx), "u_ref": (N, nu), "K": (N, nu, nx), "u_max": (nu,)}
        if N < 1:
            raise GainsFileError("gains: t needs at least two node times")
        for name, shape in want.items():
            a = getattr(self, name)
            if a.shape != shape:
                raise GainsFileError(f"gains: {name} has shape {a.shape}, expected {shape}")
            bad = ~np.isfinite(a) if name != "u_max" else np.isnan(a)
            if bad.any():
                raise GainsFileError(f"gains: {name} has {int(bad.sum())} non-finite entries")
        if np.any(np.diff(self.t) <= 0):
            raise GainsFileError("gains: t must increase strictly")
        if np.any(self.u_max <= 0):
            raise GainsFileError("gains: u_max must be positive")
        return self

    def interval(self, t: float) -> int:
        """Index k of the interval with t[k] <= t < t[k+1] (clipped to the plan)."""
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.n_intervals - 1))

    def reference(self, t: float) -> tuple[int, np.ndarray]:
        """(k, x_ref(t)) with x_ref linear in time within interval k."""
        k = self.interval(t)
        s = float(np.clip((t - self.t[k]) / (self.t[k + 1] - self.t[k]), 0.0, 1.0))
        return k, self.x_ref[k] + s * (self.x_ref[k + 1] - self.x_ref[k])

    def control(self, t: float, x: np.ndarray) -> np.ndarray:
        """The law's torque (nu,) N m at time ``t`` s for the measured state ``x`` (nx,), saturated."""
        k, xr = self.reference(t)
        u = self.u_ref[k] + self.K[k] @ (np.asarray(x, dtype=float) - xr)
        return np.clip(u, -self.u_max, self.u_max)

    def looped(self, loops: int) -> "Gains":
        """A cycle's law over ``loops`` periods on end (with ``Trajectory.looped``): the reference moves on by
        its advance (x_ref[N] - x_ref[0]) each period, the feed-forward and gains repeat (the law is
        periodic: its gains depend on deviations, which the advance does not change)."""
        if loops <= 1:
            return self
        d = self.x_ref[-1] - self.x_ref[0]
        T = float(self.t[-1] - self.t[0])
        k1, r1 = loop_nodes(self.n_intervals, loops)
        return Gains(self.t[k1] + T * r1, self.x_names, self.x_ref[k1] + r1[:, None] * d, self.u_names,
                     np.tile(self.u_ref, (loops, 1)), np.tile(self.K, (loops, 1, 1)), self.u_max)

    def scaled(self, factor: float) -> "Gains":
        """The same law with every gain multiplied by ``factor`` (0: feed-forward only)."""
        return Gains(self.t, self.x_names, self.x_ref, self.u_names, self.u_ref, self.K * factor, self.u_max)

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (plain arrays) atomically: nothing is lost if the write is interrupted."""
        path = Path(path)
        tmp = path.with_name(path.name + ".part.npz")
        np.savez(tmp, t=self.t, x_names=np.array(self.x_names, dtype=str), x_ref=self.x_ref,
                 u_names=np.array(self.u_names, dtype=str), u_ref=self.u_ref, K=self.K, u_max=self.u_max)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Gains":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [a for a in _ARRAYS if a not in z.files]
                if missing:
                    raise GainsFileError(f"{path}: not a gains file (missing {', '.join(missing)})")
                d = {a: z[a] for a in _ARRAYS}
        except GainsFileError:
            raise
        except FileNotFoundError:
            raise GainsFileError(f"{path}: no such file") from None
        except Exception as e:  # zipfile (a truncated archive), ValueError for objects, EOFError, ...
            raise GainsFileError(f"{path}: not a readable gains .npz: {npz_error_text(e)}") from None
        g = cls(t=d["t"].astype(float), x_names=tuple(str(s) for s in d["x_names"]), x_ref=d["x_ref"].astype(float),
                u_names=tuple(str(s) for s in d["u_names"]), u_ref=d["u_ref"].astype(float),
                K=d["K"].astype(float), u_max=d["u_max"].astype(float))
        try:
            return g.validate()
        except GainsFileError as e:
            raise GainsFileError(f"{path}: {e}") from None
