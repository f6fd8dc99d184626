"""Pre-flight: everything checked before any torque is enabled.

Commands per mode: ``position`` sends Profile Velocity (the speed the frame needs x 1.25, at least 1
unit) and Goal Position (with ``torque_feedforward``: Profile Velocity 0 = unlimited, and Goal Position
offset by :func:`hw_export.actuator.feedforward_offset` of the frame's torque and rate); ``current_position`` adds Goal Current as the current limit, 1.5 x the
current the frame's torque needs plus 10 % of the Current Limit; ``current`` sends the signed Goal
Current of the frame's torque only.

:func:`plan_playback` checks a schedule against a servo map without touching a port and returns the
:class:`PlaybackPlan` (servo units per frame and the wire-time budget); :func:`check_bus` then pings
each servo and checks its model number and configured limits, and :func:`check_timing` times real
feedback reads (a bus whose replies come late, from a USB adapter's latency timer, say, would play the
schedule in slow motion). Each refusal is a
:class:`~hw_export.errors.PreflightError` naming the joint and, where one is at fault, the frame.
"""
from __future__ import annotations

import difflib
import math
import statistics
import time
from dataclasses import dataclass

import numpy as np

from hw_export.actuator import ActuatorParams, feedforward_offset
from hw_export.errors import PreflightError, ServoNotResponding
from hw_export.models import model_by_number
from hw_export.servomap import ServoMap, ServoSpec
from hw_export.units import (current_units_to_a, profile_velocity_units, rad_to_ticks, to_bytes,
                             torque_to_current_units)
from planner.schedule import Schedule

PROFILE_MARGIN = 1.25          # Profile Velocity = margin x the speed a frame needs
CURRENT_MARGIN = 1.5           # current_position: Goal Current (a limit) = margin x |I(tau)| + floor
CURRENT_FLOOR = 0.1            # ... with a floor of this fraction of the Current Limit
EXTENDED_RANGE = 1_048_575     # position range of current-based position mode (pulses)
CURRENT_START_TOL_RAD = 0.1   # rad: in mode "current" every joint must stand this close to frame 0 (no ramp)
NO_RAMP_START_TOL_RAD = 0.1   # rad: with a ramp time of 0 every joint must stand this close to frame 0
FEEDBACK_ADDR, FEEDBACK_SIZE = 126, 10   # present current/load, velocity, position
STATUS_OVERHEAD = 11           # bytes of a status packet besides its data
TORQUE_CHECK_BYTES = 14 + STATUS_OVERHEAD + 1   # a READ of Torque Enable (64) and its reply, on some ticks
SYNC_OVERHEAD = 14             # bytes of a sync instruction besides its per-servo data
TORQUE_CHECK_S = 0.25          # s: during play each servo's Torque Enable is read back about this often
TIMING_SAMPLES = 7             # check_timing: feedback reads timed before torque (their median counts)
TIMING_SHARE = 0.9             # ... the bus may take at most this share of a period per tick on average
SUGGEST_SHARE = 0.75           # ... and a refusal names a rate that keeps it within this share (room to spare)


def _read_bytes(n: int) -> int:
    """Wire bytes of a SYNC READ of the feedback block from ``n`` servos (request + n status packets)."""
    return SYNC_OVERHEAD + n + n * (STATUS_OVERHEAD + FEEDBACK_SIZE) if n else 0


@dataclass(frozen=True)
class WireBudget:
    """Bytes and seconds on the wire per tick (10 bits per byte at ``baudrate``).

    Feedback is read round-robin: the servos are split into ``feedback_every`` groups and tick ``k``
    reads group ``k % feedback_every``, so each servo is read at the feedback rate while the bus load
    is spread evenly over the ticks. ``read_bytes`` is the largest group's read.
    """

    baudrate: int
    period_s: float
    write_bytes: int
    read_bytes: int
    feedback_every: int
    mean_read_bytes: float = 0.0
    check_bytes: int = TORQUE_CHECK_BYTES    # the player's occasional Torque Enable read-back (one servo)

    @property
    def byte_s(self) -> float:
        return 10.0 / self.baudrate

    @property
    def write_s(self) -> float:
        return self.write_bytes * self.byte_s

    @property
    def read_s(self) -> float:
        return self.read_bytes * self.byte_s

    @property
    def mean_tick_s(self) -> float:
        return self.write_s + self.mean_read_bytes * self.byte_s

    @property
    def feedback_tick_s(self) -> float:
        """The busiest tick: the write, the largest group's read and a Torque Enable read-back."""
        return self.write_s + self.read_s + self.check_bytes * self.byte_s


@dataclass(frozen=True, eq=False)
class PlaybackPlan:
    """What the player streams. Per-frame arrays are (M, ns) in ``servos`` order."""

    schedule: Schedule
    servos: tuple[ServoSpec, ...]
    columns: tuple[int, ...]                 # schedule joint index of each servo
    mode: str
    goal_ticks: np.ndarray | None            # position modes
    profile_velocity: np.ndarray | None      # position modes
    goal_current: np.ndarray | None          # current modes
    write_address: int
    write_size: int
    budget: WireBudget
    start_ticks: np.ndarray | None = None    # (ns,) frame 0's positions, pulses (every mode)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(s.id for s in self.servos)

    def feedback_group(self, k: int) -> tuple[int, ...]:
        """Indices (into ``servos``) of the servos whose feedback is read at frame ``k``."""
        every = self.budget.feedback_every
        return tuple(range(k % every, len(self.servos), every))

    def frame_bytes(self, k: int) -> dict[int, list[int]]:
        """The sync-write data of frame ``k`` per servo id."""
        return {s.id: self.row_bytes(i, k) for i, s in enumerate(self.servos)}

    def row_bytes(self, i: int, k: int) -> list[int]:
        if self.mode == "position":
            return to_bytes(int(self.profile_velocity[k, i]), 4) + to_bytes(int(self.goal_ticks[k, i]), 4)
        if self.mode == "current_position":
            return (to_bytes(int(self.goal_current[k, i]), 2) + [0] * 8
                    + to_bytes(int(self.profile_velocity[k, i]), 4) + to_bytes(int(self.goal_ticks[k, i]), 4))
        return to_bytes(int(self.goal_current[k, i]), 2)


def _where(spec: ServoSpec, frame: int | None = None, schedule: Schedule | None = None) -> str:
    s = f"joint '{spec.joint}' (id {spec.id}, {spec.model.name})"
    if frame is not None and schedule is not None:
        s += f" frame {frame} (t = {schedule.t[frame]:.3f} s)"
    return s


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def plan_playback(schedule: Schedule, smap: ServoMap) -> PlaybackPlan:
    """Static pre-flight (no port). Raises :class:`PreflightError` naming joint and frame."""
    rate = schedule.rate_hz
    if smap.rate_hz is not None and abs(rate - smap.rate_hz) > 1e-6 * smap.rate_hz:
        raise PreflightError(f"the schedule runs at {rate:.6g} Hz but {smap.source} sets rate_hz = "
                             f"{smap.rate_hz:g}; re-make it with `gaitforge schedule --rate {smap.rate_hz:g}`")
    if smap.feedback_hz > rate * (1 + 1e-9):
        raise PreflightError(f"feedback_hz = {smap.feedback_hz:g} exceeds the schedule rate {rate:.6g} Hz")
    # mapping, both ways
    mapped = {s.joint: s for s in smap.servos}
    for j in schedule.joint_names:
        if j not in mapped and j not in smap.ignore:
            strays = [s.joint for s in smap.servos if s.joint not in schedule.joint_names]
            near = difflib.get_close_matches(j, strays, n=1)
            hint = (f"; it maps [servos.{near[0]}], which is not a joint of the schedule: a typo for '{j}'?"
                    if near else "")
            raise PreflightError(f"joint '{j}' is in the schedule but not mapped in {smap.source} "
                                 f"(add [servos.{j}] or list it in 'ignore'){hint}", joint=j)
    for s in smap.servos:
        if s.joint not in schedule.joint_names:
            raise PreflightError(f"joint '{s.joint}' (id {s.id}) is mapped in {smap.source} but not in the "
                                 f"schedule (joints: {', '.join(schedule.joint_names)})", joint=s.joint,
                                 servo_id=s.id)
    seen: dict[int, ServoSpec] = {}
    for s in smap.servos:
        if s.id in seen:
            raise PreflightError(f"id {s.id} is given to both joint '{seen[s.id].joint}' and joint "
                                 f"'{s.joint}'", joint=s.joint, servo_id=s.id)
        seen[s.id] = s
    servos = tuple(mapped[j] for j in schedule.joint_names if j in mapped)
    cols = tuple(schedule.joint_index(s.joint) for s in servos)
    dt = schedule.dt
    mode = smap.mode
    m = schedule.n_frames
    ticks = np.zeros((m, len(servos)), dtype=np.int64)
    prof = np.zeros_like(ticks)
    cur = np.zeros_like(ticks)
    for i, (s, c) in enumerate(zip(servos, cols)):
        q, qd, tau = schedule.pos[:, c], schedule.vel[:, c], schedule.tau[:, c]
        model = s.model
        if mode != "position" and not model.has_current_control:
            raise PreflightError(f"{_where(s)}: {model.name} has no current control; mode '{mode}' refused",
                                 joint=s.joint, servo_id=s.id)
        if s.limits_rad is not None:
            lo, hi = s.limits_rad
            k = _first((q < lo) | (q > hi))
            if k is not None:
                raise PreflightError(f"{_where(s, k, schedule)}: position {q[k]:.4f} rad is outside the "
                                     f"joint's limits [{lo:g}, {hi:g}] rad", joint=s.joint, frame=k, servo_id=s.id)
        if smap.torque_feedforward:        # the servo's P gain turns this offset into the frame's torque
            a = ActuatorParams.for_model(model, smap.supply_v)
            off = s.direction * feedforward_offset(a, s.direction * tau, s.direction * qd,
                                                   model.initial("position_p_gain"))
            t = np.asarray(rad_to_ticks(q + off, s.offset_deg, s.direction))
        else:
            t = np.asarray(rad_to_ticks(q, s.offset_deg, s.direction))
        if mode == "current":
            lo_t, hi_t = -math.inf, math.inf
        elif mode == "current_position":
            lo_t, hi_t = -EXTENDED_RANGE, EXTENDED_RANGE
        else:
            lo_t, hi_t = model.position_min, model.position_max
        k = _first((t < lo_t) | (t > hi_t))
        if k is not None:
            raise PreflightError(f"{_where(s, k, schedule)}: position {q[k]:.4f} rad = {t[k]} pulses is "
                                 f"outside the servo's range {lo_t}..{hi_t} (check offset_deg/direction)",
                                 joint=s.joint, frame=k, servo_id=s.id)
        k = _first(np.abs(tau) > model.stall_torque_nm)
        if k is not None:
            raise PreflightError(f"{_where(s, k, schedule)}: torque {tau[k]:.3f} N m exceeds the "
                                 f"{model.name} stall torque {model.stall_torque_nm:g} N m",
                                 joint=s.joint, frame=k, servo_id=s.id)
        vmax = model.max_velocity_rad_s
        k = _first(np.abs(qd) > vmax)
        if k is not None:
            raise PreflightError(f"{_where(s, k, schedule)}: velocity {qd[k]:.3f} rad/s exceeds the "
                                 f"{model.name} maximum {vmax:.3f} rad/s (no-load speed "
                                 f"{model.no_load_speed_rpm:g} rev/min at {model.rated_voltage_v:g} V)",
                                 joint=s.joint, frame=k, servo_id=s.id)
        step = np.abs(np.diff(q)) / dt
        k = _first(step > vmax * 1.05)
        if k is not None:
            raise PreflightError(f"{_where(s, k + 1, schedule)}: the step from frame {k} moves "
                                 f"{abs(q[k + 1] - q[k]):.4f} rad in {dt * 1e3:.3g} ms ({step[k]:.3f} rad/s), "
                                 f"over the {model.name} maximum {vmax:.3f} rad/s", joint=s.joint,
                                 frame=k + 1, servo_id=s.id)
        ticks[:, i] = t
        need = np.maximum(np.abs(qd), np.concatenate([[0.0], step]))
        # with feed-forward the goal jumps with the torque: no profile (0 = unlimited), or it would smear them
        prof[:, i] = 0 if smap.torque_feedforward else [profile_velocity_units(v * PROFILE_MARGIN) for v in need]
        if model.has_current_control:
            cu = np.asarray(torque_to_current_units(tau, model, s.direction))
            limit = model.initial("current_limit")
            k = _first(np.abs(cu) > limit)
            if k is not None and mode != "position":
                raise PreflightError(f"{_where(s, k, schedule)}: torque {tau[k]:.3f} N m needs "
                                     f"{current_units_to_a(abs(cu[k]), model):.3f} A, over the Current Limit "
                                     f"{current_units_to_a(limit, model):.3f} A", joint=s.joint, frame=k,
                                     servo_id=s.id)
            if mode == "current_position":    # Goal Current is the magnitude the position loop may use
                cur[:, i] = np.clip(np.rint(np.abs(cu) * CURRENT_MARGIN + CURRENT_FLOOR * limit), 0, limit)
            else:
                cur[:, i] = np.clip(cu, -limit, limit)
    if mode == "position":
        addr, size = 112, 8
    elif mode == "current_position":
        addr, size = 102, 18
    else:
        addr, size = 102, 2
    ns = len(servos)
    every = max(1, int(round(rate / smap.feedback_hz)))
    groups = [len(range(g, ns, every)) for g in range(every)]
    budget = WireBudget(baudrate=smap.baudrate, period_s=dt, write_bytes=SYNC_OVERHEAD + ns * (1 + size),
                        read_bytes=_read_bytes(max(groups)), feedback_every=every,
                        mean_read_bytes=sum(_read_bytes(n) for n in groups) / every)
    if budget.feedback_tick_s > dt:
        raise PreflightError(f"timing: {ns} servos at {rate:.6g} Hz need up to {budget.feedback_tick_s * 1e3:.3f} "
                             f"ms of bus time per tick at {smap.baudrate} baud but the period is {dt * 1e3:.3f} ms "
                             f"(lower the rate or feedback_hz, or raise baudrate)")
    return PlaybackPlan(schedule=schedule, servos=servos, columns=cols, mode=mode,
                        goal_ticks=None if mode == "current" else ticks,
                        profile_velocity=None if mode == "current" else prof,
                        goal_current=None if mode == "position" else cur,
                        write_address=addr, write_size=size, budget=budget, start_ticks=ticks[0].copy())


STATUS_RETURN_LEVEL_ADDR = 68   # 0: replies to PING only, 1: to reads too, 2 (default): to every instruction


def check_bus(bus, plan: PlaybackPlan, ramp_s: float | None = None) -> None:
    """Ping each servo, check its model number, that it answers every instruction (Status Return Level
    2) and its configured position/current limits (torque off).

    With ``ramp_s == 0`` in a position mode, frame 0 is sent at once with an unlimited Profile Velocity:
    each joint must then stand within :data:`NO_RAMP_START_TOL_RAD` of frame 0, or it is refused.
    """
    from dynamixel_sdk import COMM_SUCCESS
    for i, s in enumerate(plan.servos):
        for _ in range(bus.retries + 1):
            number, res, _err = bus.ping(s.id)
            if res == COMM_SUCCESS:
                break
        if res != COMM_SUCCESS:
            raise PreflightError(f"{_where(s)}: no answer to PING on {bus.port_name} "
                                 f"({bus.ph.getTxRxResult(res)}); before frame 0", joint=s.joint,
                                 servo_id=s.id)
        if number != s.model.model_number:
            found = model_by_number(number)
            raise PreflightError(f"{_where(s)}: PING reports model number {number}"
                                 f"{f' ({found.name})' if found else ''}, expected {s.model.model_number} "
                                 f"({s.model.name}); before frame 0", joint=s.joint, servo_id=s.id)
        try:
            level = bus.read(s.id, STATUS_RETURN_LEVEL_ADDR, 1)
        except ServoNotResponding as e:
            raise PreflightError(f"{_where(s)}: it answers PING but not a READ of its Status Return Level "
                                 f"(register {STATUS_RETURN_LEVEL_ADDR}: {e}); a level of 0 answers PING only: set it "
                                 "to 2 (the default) in the Dynamixel Wizard; before frame 0", joint=s.joint,
                                 servo_id=s.id) from None
        if level < 2:
            raise PreflightError(f"{_where(s)}: its Status Return Level (register {STATUS_RETURN_LEVEL_ADDR}) is "
                                 f"{level}: it answers {'no instruction but PING' if level == 0 else 'only reads'}, so "
                                 "the player could not confirm a write (torque on or off); set it to 2 (the "
                                 "default) in the Dynamixel Wizard; before frame 0", joint=s.joint, servo_id=s.id)
        if plan.mode == "position":
            hi = bus.read(s.id, 48, 4, signed=True)
            lo = bus.read(s.id, 52, 4, signed=True)
            col = plan.goal_ticks[:, i]
            k = _first((col < lo) | (col > hi))
            if k is not None:
                raise PreflightError(f"{_where(s, k, plan.schedule)}: position {col[k]} pulses is outside the "
                                     f"servo's configured Position Limits {lo}..{hi}", joint=s.joint,
                                     frame=k, servo_id=s.id)
        if plan.mode == "current" and plan.start_ticks is not None:
            # current mode streams torques from where the robot stands: there is no ramp to frame 0
            # (multi-turn counts unfolded, as a host feedback law reads them: a turn away is 2 pi of error)
            present = bus.read(s.id, 132, 4, signed=True)
            off = s.direction * (present - int(plan.start_ticks[i])) * 2 * math.pi / 4096   # joint rad
            if abs(off) > CURRENT_START_TOL_RAD:
                turns = (" (whole turns away: the servo counts turns since it was powered; reboot it to reset the "
                         "count)" if abs(off) > math.pi else "")
                raise PreflightError(f"{_where(s)}: it stands {off:+.3f} rad from frame 0's position{turns} and mode "
                                     f"\"current\" has no ramp to it (it streams torques): pose the robot within "
                                     f"{CURRENT_START_TOL_RAD:g} rad of the first frame, or play in "
                                     "\"current_position\", which ramps; before frame 0", joint=s.joint,
                                     servo_id=s.id)
        if ramp_s == 0 and plan.mode != "current":
            _check_no_ramp_start(bus, plan, i)
        if plan.mode != "position":
            limit = bus.read(s.id, 38, 2)
            col = np.abs(plan.goal_current[:, i])
            k = _first(col > limit)
            if k is not None:
                raise PreflightError(f"{_where(s, k, plan.schedule)}: goal current {col[k]} units is over "
                                     f"the servo's configured Current Limit {limit}", joint=s.joint, frame=k,
                                     servo_id=s.id)


def check_stride(rate_hz: float, n_servos: int) -> int:
    """Frames between two Torque Enable read-backs during play (one servo each, in turn), so that each
    servo is read about every :data:`TORQUE_CHECK_S` seconds."""
    return max(1, int(TORQUE_CHECK_S * rate_hz / max(n_servos, 1)))


@dataclass(frozen=True)
class BusTiming:
    """Measured bus time (s): ``read_s`` the median SYNC READ of the largest feedback group, of which
    ``wait_s`` is beyond its bytes' wire time (latency: the adapter's timer, the servos' Return Delay
    Time, the host); ``check_s`` the median READ of one Torque Enable; ``write_s`` a frame's sync write
    on the wire (it has no reply). ``every_tick_all``: each tick reads every servo (a host feedback law)."""

    read_s: float
    wait_s: float
    check_s: float
    write_s: float
    n_servos: int
    baudrate: int
    feedback_hz: float
    every_tick_all: bool = False

    def mean_tick_s(self, rate_hz: float) -> float:
        """Mean bus time per tick at ``rate_hz``: the write, the feedback reads averaged over the ticks
        (feedback at ``min(feedback_hz, rate_hz)``, in the groups :func:`plan_playback` makes, a tick
        whose group is empty reading nothing) and the Torque Enable read-back's share."""
        every = 1 if self.every_tick_all else max(1, int(round(rate_hz / min(self.feedback_hz, rate_hz))))
        groups = [len(range(g, self.n_servos, every)) for g in range(every)]
        read = sum(self.wait_s + _read_bytes(n) * 10.0 / self.baudrate for n in groups if n) / every
        return self.write_s + read + self.check_s / check_stride(rate_hz, self.n_servos)

    def fits(self, rate_hz: float, share: float | None = None) -> bool:
        return self.mean_tick_s(rate_hz) <= (TIMING_SHARE if share is None else share) / rate_hz

    def max_rate_hz(self, below: float, share: float | None = None) -> int:
        """The highest whole rate up to ``below`` Hz this bus keeps within ``share`` of each period
        (default :data:`TIMING_SHARE`; 0: none)."""
        return next((r for r in range(int(below), 0, -1) if self.fits(r, share)), 0)


def check_timing(bus, plan: PlaybackPlan, smap: ServoMap, *, every_tick_all: bool = False,
                 samples: int = TIMING_SAMPLES) -> BusTiming:
    """Time real feedback reads before torque is on (harmless: reads only) and refuse a bus that cannot
    keep the schedule's rate: each tick writes every servo and reads one feedback group (every servo
    with ``every_tick_all``, a host law), so ticks slower than the period would play the gait in slow
    motion, a different gait. Raises PreflightError naming the measured and the needed time and a rate
    that fits with room to spare (:data:`SUGGEST_SHARE` of each period: the measurement varies)."""
    every = plan.budget.feedback_every
    group = (tuple(range(len(plan.servos))) if every_tick_all
             else max((plan.feedback_group(k) for k in range(every)), key=len))
    ids = tuple(plan.servos[i].id for i in group)
    reads, checks = [], []
    for _ in range(max(1, samples)):
        t = time.monotonic()
        bus.sync_read(FEEDBACK_ADDR, FEEDBACK_SIZE, ids)
        reads.append(time.monotonic() - t)
    for _ in range(max(1, samples // 2)):
        t = time.monotonic()
        bus.read(plan.servos[0].id, 64, 1)
        checks.append(time.monotonic() - t)
    read = statistics.median(reads)
    wire = _read_bytes(len(ids)) * 10.0 / plan.budget.baudrate
    timing = BusTiming(read_s=read, wait_s=max(0.0, read - wire), check_s=statistics.median(checks),
                       write_s=plan.budget.write_s, n_servos=len(plan.servos), baudrate=plan.budget.baudrate,
                       feedback_hz=smap.feedback_hz, every_tick_all=every_tick_all)
    rate = plan.schedule.rate_hz
    if not timing.fits(rate):
        cause = (f"; {timing.wait_s * 1e3:.1f} ms of each read is waiting, not bytes: most often a USB adapter's "
                 "latency timer (set it to 1 ms) or the servos' Return Delay Time" if timing.wait_s > 1e-3 else "")
        top = timing.max_rate_hz(rate, SUGGEST_SHARE)
        if not top:
            lower = "no rate of 1 Hz or more fits"
        else:
            keys = ([f"rate_hz = {top}"] if smap.rate_hz is not None else []) + (
                [f"feedback_hz = {top} or less"] if top < smap.feedback_hz else [])
            lower = (f"make the schedule at {top} Hz (gaitforge schedule --rate {top})"
                     + (f" with {' and '.join(keys)} in {smap.source}" if keys else ""))
        raise PreflightError(
            f"timing: a feedback read of {len(ids)} servo{'s' if len(ids) != 1 else ''} took {read * 1e3:.1f} ms on "
            f"{bus.port_name} (median of {len(reads)}; {wire * 1e3:.2f} ms of it on the wire at "
            f"{plan.budget.baudrate} baud){cause}: a tick needs {timing.mean_tick_s(rate) * 1e3:.1f} ms of bus time "
            f"on average, over {TIMING_SHARE:.0%} of the {1e3 / rate:.1f} ms period at {rate:.6g} Hz, so the servos "
            f"would play the gait in slow motion; {lower}, or make the bus faster; before torque was enabled")
    return timing


def _check_no_ramp_start(bus, plan: PlaybackPlan, i: int) -> None:
    """Refuse a ramp time of 0 when servo ``i`` stands more than NO_RAMP_START_TOL_RAD (joint rad) from
    frame 0's position (the schedule's, without a feed-forward offset)."""
    s = plan.servos[i]
    present = bus.read(s.id, 132, 4, signed=True)
    want = rad_to_ticks(float(plan.schedule.pos[0, plan.columns[i]]), s.offset_deg, s.direction)
    off = s.direction * (present - int(want)) * 2 * math.pi / 4096
    if abs(off) > NO_RAMP_START_TOL_RAD:
        raise PreflightError(f"{_where(s)}: it stands {off:+.3f} rad from frame 0's position and the ramp time is "
                             f"0 (--ramp 0 or ramp_s = 0), which sends frame 0 at once at the servo's full speed "
                             f"(refused rather than slammed there): give a ramp time (--ramp 1, say) or pose the "
                             f"robot within {NO_RAMP_START_TOL_RAD:g} rad of the first frame; before frame 0",
                             joint=s.joint, servo_id=s.id)


def usb_latency_warning(port: str) -> str | None:
    """A warning when ``port`` is a USB serial adapter whose latency timer exceeds 1 ms (Linux sysfs).

    FTDI adapters (U2D2, USB2Dynamixel) default to 16 ms, which delays every status packet by up to
    that much and breaks high-rate feedback.
    """
    import os
    name = os.path.basename(os.path.realpath(port))
    path = f"/sys/bus/usb-serial/devices/{name}/latency_timer"
    try:
        with open(path) as fh:
            ms = int(fh.read().strip())
    except (OSError, ValueError):
        return None
    if ms <= 1:
        return None
    return (f"{port}: USB latency timer is {ms} ms; status packets can be delayed that long. Set it to 1 ms: "
            f"echo 1 | sudo tee {path}")

