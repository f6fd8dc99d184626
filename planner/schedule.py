"""Schedules: a Trajectory resampled at a uniform rate, for servos.

A :class:`Schedule` holds, per joint, position (rad), velocity (rad/s) and torque (N m) at frame times
``t = k / rate_hz`` (s). It is built from a :class:`~planner.trajectory.Trajectory` by
:func:`from_trajectory`:

- positions and velocities come from the cubic Hermite interpolant of the plan's node values ``q`` and
  rates ``qd`` on each (variable) step, so ``vel`` is the exact time derivative of ``pos``;
- on a step where that cubic would exceed the joint's velocity limit ``joint_vel_max`` (a cubic
  through node slopes can overshoot them between nodes; with a backward-Euler plan, where each node's
  rate is the secant of the step before it, it does so whenever the joint accelerates), the step is
  interpolated linearly instead: velocity = the step's secant, still the derivative of position;
- positions are clamped into ``[joint_lower, joint_upper]`` so interpolation never overshoots a joint
  limit; where a position is clamped its velocity is set to 0 (the derivative of the clamped curve);
- torques are a zero-order hold of the plan's per-step torques: a frame at time ``t`` in step
  ``[t_i, t_i+1)`` gets ``tau[i]`` (the final node gets the last step's torque), exactly as the planner
  applies them. They are not interpolated.

A ``cycle`` plan can be repeated ``loops`` times: frame ``k`` samples the cycle at phase
``(k / rate_hz) mod T``, so spacing stays uniform across a seam and no frame is duplicated there; the
last frame is the end of the last loop when it falls on the grid.

CSV contract (DESIGN.md): header ``t`` then ``NAME.pos, NAME.vel, NAME.tau`` per joint; every value is
written with ``repr`` (shortest round-trip form of a double), so :meth:`Schedule.read_csv` returns
exactly the arrays written.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.trajectory import Trajectory

DEFAULT_RATE_HZ = 100.0
_FIELDS = ("pos", "vel", "tau")
_UNIFORM_RTOL = 1e-6


class ScheduleError(ValueError):
    """A schedule cannot be built or read (the message says why)."""


class ScheduleFileError(ScheduleError):
    """A schedule CSV is missing, malformed, or breaks the contract (the message names the row/column)."""


@dataclass(frozen=True, eq=False)
class Schedule:
    """Uniform-rate joint commands. ``t`` (M,) s; ``pos``/``vel``/``tau`` (M, nj) rad, rad/s, N m."""

    t: np.ndarray
    joint_names: tuple[str, ...]
    pos: np.ndarray
    vel: np.ndarray
    tau: np.ndarray

    def __post_init__(self):
        m, nj = len(self.t), len(self.joint_names)
        if m < 2:
            raise ScheduleError(f"a schedule needs at least 2 frames, got {m}")
        if len(set(self.joint_names)) != nj:
            raise ScheduleError(f"duplicate joint names in {self.joint_names}")
        for name in ("pos", "vel", "tau"):
            a = getattr(self, name)
            if np.shape(a) != (m, nj):
                raise ScheduleError(f"'{name}' has shape {np.shape(a)}, expected {(m, nj)}")
            if not np.all(np.isfinite(a)):
                raise ScheduleError(f"'{name}' holds NaN or inf")
        dt = np.diff(self.t)
        if not np.all(np.isfinite(self.t)) or np.any(dt <= 0):
            raise ScheduleError("frame times 't' are not finite and strictly increasing")
        if np.max(np.abs(dt - dt.mean())) > _UNIFORM_RTOL * dt.mean() + 1e-12:
            raise ScheduleError(f"frame times are not uniform (steps {dt.min():.9g}..{dt.max():.9g} s)")

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        """Frame period in s."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    def header(self) -> list[str]:
        return ["t"] + [f"{j}.{f}" for j in self.joint_names for f in _FIELDS]

    def as_array(self) -> np.ndarray:
        """(M, 1 + 3 nj) in CSV column order."""
        cols = [self.t[:, None]]
        for i in range(len(self.joint_names)):
            cols += [self.pos[:, i:i + 1], self.vel[:, i:i + 1], self.tau[:, i:i + 1]]
        return np.hstack(cols)

    def write_csv(self, path: str | Path) -> Path:
        """Write atomically (``.part`` then rename) to a regular file, through a symlink to its target;
        a device or pipe (``/dev/stdout``) is written in place, never replaced. Returns the path."""
        path = Path(path)
        target = path.resolve() if path.is_symlink() else path
        data = self.as_array()

        def dump(fh):
            csv.writer(fh, lineterminator="\n").writerow(self.header())   # quotes a joint name with a comma
            for row in data:
                fh.write(",".join(repr(float(v)) for v in row) + "\n")

        if target.exists() and not target.is_file():
            if target.is_dir():
                raise ScheduleFileError(f"{path}: is a folder, not a file")
            with open(target, "w", newline="") as fh:
                dump(fh)
            return path
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".part")
        with open(tmp, "w", newline="") as fh:
            dump(fh)
        tmp.replace(target)
        return path

    @classmethod
    def read_csv(cls, path: str | Path) -> "Schedule":
        path = Path(path)
        if not path.is_file():
            raise ScheduleFileError(f"{path}: no such schedule file")
        try:
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as e:
            raise ScheduleFileError(f"{path}: unreadable ({e})") from None
        if not rows:
            raise ScheduleFileError(f"{path}: empty file, expected a header row")
        header = [h.strip() for h in rows[0]]
        if not header or header[0] != "t" or (len(header) - 1) % 3:
            raise ScheduleFileError(
                f"{path}: header must be 't' then NAME.pos,NAME.vel,NAME.tau per joint; got {header[:4]}...")
        names = []
        for c in range(1, len(header), 3):
            trio = header[c:c + 3]
            joint = trio[0].rsplit(".", 1)[0]
            if trio != [f"{joint}.{f}" for f in _FIELDS]:
                raise ScheduleFileError(
                    f"{path}: columns {c + 1}-{c + 3} are {trio}, expected {joint}.pos,{joint}.vel,{joint}.tau")
            names.append(joint)
        body = [r for r in rows[1:] if r]
        data = np.empty((len(body), len(header)))
        for i, r in enumerate(body):
            if len(r) != len(header):
                raise ScheduleFileError(f"{path}: row {i + 2} has {len(r)} values, header has {len(header)}")
            try:
                data[i] = [float(v) for v in r]
            except ValueError as e:
                raise ScheduleFileError(f"{path}: row {i + 2}: {e}") from None
        try:
            return cls.from_array(data, tuple(names))
        except ScheduleFileError:
            raise
        except ScheduleError as e:
            raise ScheduleFileError(f"{path}: {e}") from None

    @classmethod
    def from_array(cls, data: np.ndarray, joint_names: tuple[str, ...]) -> "Schedule":
        """Inverse of :meth:`as_array`."""
        data = np.asarray(data, dtype=float)
        nj = len(joint_names)
        if data.ndim != 2 or data.shape[1] != 1 + 3 * nj:
            raise ScheduleError(f"array shape {data.shape} does not fit {nj} joints")
        return cls(t=data[:, 0].copy(), joint_names=tuple(joint_names),
                   pos=data[:, 1::3].copy(), vel=data[:, 2::3].copy(), tau=data[:, 3::3].copy())


def hermite(t_nodes: np.ndarray, q: np.ndarray, qd: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolant of node values ``q`` (n, nj) and slopes ``qd`` at times ``t``.

    Returns (position, velocity), velocity being the exact derivative of position. ``t`` outside the
    node range is clipped to it.
    """
    t_nodes = np.asarray(t_nodes, dtype=float)
    t = np.clip(np.asarray(t, dtype=float), t_nodes[0], t_nodes[-1])
    i = np.clip(np.searchsorted(t_nodes, t, side="right") - 1, 0, len(t_nodes) - 2)
    h = (t_nodes[i + 1] - t_nodes[i])[:, None]
    s = ((t - t_nodes[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    q0, q1, m0, m1 = q[i], q[i + 1], qd[i], qd[i + 1]
    pos = h00 * q0 + h10 * h * m0 + h01 * q1 + h11 * h * m1
    vel = (d00 * q0 + d01 * q1) / h + d10 * m0 + d11 * m1
    return pos, vel


def zero_order_hold(t_nodes: np.ndarray, tau: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per-step values ``tau`` (n-1, nj) held over ``[t_i, t_i+1)``; the last node takes the last step."""
    i = np.clip(np.searchsorted(t_nodes, t, side="right") - 1, 0, len(t_nodes) - 2)
    return tau[i]


MAX_FRAMES = 2_000_000   # 33 min at 1 kHz; keeps a mistyped --rate or --loops from exhausting memory


def from_trajectory(traj: Trajectory, rate_hz: float = DEFAULT_RATE_HZ, loops: int = 1) -> Schedule:
    """Resample ``traj``'s joints at ``rate_hz`` (see the module docstring for the method)."""
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ScheduleError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    if int(loops) != loops or loops < 1:
        raise ScheduleError(f"loops must be a positive integer, got {loops!r}")
    loops = int(loops)
    if loops > 1 and traj.task != "cycle":
        raise ScheduleError(f"--loops needs a 'cycle' plan; this plan's task is '{traj.task}'")
    t_nodes = np.asarray(traj.t, dtype=float) - float(traj.t[0])
    period = float(t_nodes[-1])
    total = period * loops
    dt = 1.0 / float(rate_hz)
    frames = total * float(rate_hz)
    if not math.isfinite(frames) or frames > MAX_FRAMES:
        raise ScheduleError(f"a {total:.4g} s schedule at {rate_hz:g} Hz would have {frames:.3g} frames; at most "
                            f"{MAX_FRAMES:,} (lower the rate or the loops)")
    n = int(math.floor(total / dt + 1e-9)) + 1
    if n < 2:
        raise ScheduleError(f"a {total:.4g} s plan at {rate_hz:g} Hz gives fewer than 2 frames")
    t = np.arange(n) * dt
    phase = t.copy()
    if loops > 1:
        m = np.floor(t / period + 1e-9)
        phase = np.clip(t - m * period, 0.0, period)
        last = abs(t[-1] - total) <= 1e-9 * max(1.0, total)
        if last:
            phase[-1] = period            # end exactly at the last loop's final node
    q, qd = traj.joint_q(), traj.joint_qd()
    pos, vel = hermite(t_nodes, q, qd, phase)
    vmax = np.asarray(traj.joint_vel_max, dtype=float)
    vmax = np.where(np.isfinite(vmax) & (vmax > 0), vmax, np.inf)
    step = np.clip(np.searchsorted(t_nodes, phase, side="right") - 1, 0, len(t_nodes) - 2)
    over = np.abs(vel) > vmax * (1 + 1e-9)
    if over.any():                      # those (step, joint) pairs go linear
        linear = np.zeros((len(t_nodes) - 1, q.shape[1]), dtype=bool)
        rows, cols = np.nonzero(over)
        linear[step[rows], cols] = True
        lin = linear[step]
        h = (t_nodes[step + 1] - t_nodes[step])[:, None]
        frac = ((np.clip(phase, t_nodes[0], t_nodes[-1]) - t_nodes[step])[:, None]) / h
        secant = (q[step + 1] - q[step]) / h
        pos = np.where(lin, q[step] + (q[step + 1] - q[step]) * frac, pos)
        vel = np.where(lin, secant, vel)
    lo = np.asarray(traj.joint_lower, dtype=float)
    hi = np.asarray(traj.joint_upper, dtype=float)
    lo = np.where(np.isnan(lo), -np.inf, lo)      # no limit (continuous joint)
    hi = np.where(np.isnan(hi), np.inf, hi)
    clamped = (pos < lo) | (pos > hi)
    pos = np.clip(pos, lo, hi)
    vel = np.where(clamped, 0.0, vel)
    tau = zero_order_hold(t_nodes, np.asarray(traj.tau, dtype=float), phase)
    return Schedule(t=t, joint_names=tuple(traj.tau_names), pos=pos, vel=vel, tau=tau.copy())
