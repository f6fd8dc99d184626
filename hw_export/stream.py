"""The player: stream a Schedule to Dynamixel servos through ``dynamixel_sdk``.

:func:`play` runs, in order:

1. static pre-flight (:func:`hw_export.preflight.plan_playback`), then opens the port and pings every
   servo (:func:`~hw_export.preflight.check_bus`); any refusal raises PreflightError, torque untouched;
2. setup per servo: Torque Enable 0, Operating Mode (position 3, current-based position 5, current 0),
   Return Delay Time 0, Bus Watchdog, Torque Enable 1;
3. a ramp from the present pose to frame 0 over ``ramp_s`` (smoothstep, at the schedule rate), made
   longer when its peak speed would exceed half of a servo's maximum;
4. one GroupSyncWrite per frame, paced on ``time.monotonic()`` against absolute frame times (sleep until
   ``spin_s`` before the deadline, then spin), then a SYNC READ of present current/velocity/position
   from one round-robin group of servos (each servo at ``feedback_hz``; all of them on the last
   frame), each frame logged to CSV as it happens;
5. at the end torque off (``at_end = "disable"``) or left on at the last frame (``"hold"``).

With ``realtime=True`` (``gaitforge play --realtime``) the whole playback runs under SCHED_FIFO when
the OS permits, with blocking reads so that nothing spins at real-time priority; on a busy machine this
is what keeps the period error in the microseconds (bench/bench_servo.py).

On a bus fault (no reply, CRC error, hardware error status, port failure, a servo whose Torque Enable
reads 0 mid-run) or Ctrl-C, torque is disabled on every mapped servo (reopening the port first if it
failed), the log written so far is closed on disk and a typed error is raised whose message names the
servo, the fault, the frame and the log path. Once that safe stop has begun, SIGINT/SIGTERM no longer
interrupt it (see :class:`StopSignal`). A stop requested before torque is enabled ends the run there,
before this run enables it; the safe stop still releases servos holding torque from an earlier run.
"""
from __future__ import annotations

import csv
import gc
import json
import math
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

from hw_export.errors import (HardwareFault, PlaybackAborted, PlaybackInterrupted, PortFault, PreflightError,
                              TorqueLost)
from hw_export.models import MODE_CURRENT, MODE_CURRENT_POSITION, MODE_POSITION
from hw_export.preflight import (FEEDBACK_ADDR, FEEDBACK_SIZE, PlaybackPlan, check_bus,
                                 check_stride, check_timing, plan_playback)
from hw_export.sdkbus import SdkBus
from hw_export.servomap import ServoMap
from hw_export.units import (current_units_to_torque, from_bytes, profile_velocity_units, ticks_to_rad,
                             to_bytes, torque_to_current_units, velocity_units_to_rad_s)
from planner.schedule import Schedule

RAMP_PEAK = 1.875                  # peak speed of a smoothstep over T is 1.875 x distance / T
RAMP_SPEED_FRACTION = 0.5          # the ramp is lengthened to stay within this fraction of max speed
SLOW_MOTION_SHARE = 0.95         # a playback whose pace fell under this share of the schedule's failed
_MODE_VALUE = {"position": MODE_POSITION, "current_position": MODE_CURRENT_POSITION, "current": MODE_CURRENT}


@dataclass(frozen=True)
class PlaySummary:
    """Outcome of a playback. Times in ms unless named _s; tracking errors in rad."""

    frames: int
    frames_sent: int
    ramp_frames: int
    rate_hz: float
    achieved_rate_hz: float
    period_error_p50_ms: float
    period_error_p99_ms: float
    period_error_max_ms: float
    lateness_mean_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float
    tick_work_p50_ms: float
    tick_work_p99_ms: float
    feedback_reads: int
    retries: int
    tracking_rms_rad: dict[str, float] = field(default_factory=dict)
    tracking_max_rad: dict[str, float] = field(default_factory=dict)
    wire_ms_per_tick: float = 0.0
    at_end: str = "disable"
    log_path: str | None = None
    completed: bool = True
    fault: str | None = None
    realtime: bool = False
    preflight_tick_ms: float | None = None   # the bus time per tick pre-flight measured (mean, ms)
    pace: float = 1.0                        # schedule time per wall-clock time, fitted over the frames sent

    def to_dict(self) -> dict:
        return asdict(self) | {"behind_schedule": self.behind_schedule, "slow_motion": self.slow_motion}

    @property
    def slow_motion(self) -> bool:
        """The motion as a whole ran slow: its pace (the slope of the frames' scheduled times against
        their send times, fitted over all of them) under :data:`SLOW_MOTION_SHARE`. A late frame or two,
        caught up, is not slow motion (``behind_schedule`` is), even the last one."""
        return bool(self.frames_sent > 2 and self.pace < SLOW_MOTION_SHARE)

    @property
    def behind_schedule(self) -> bool:
        """The motion ran slow: a frame went out more than two periods late, or the rate fell 2% short."""
        period_ms = 1e3 / self.rate_hz if self.rate_hz > 0 else 0.0
        return bool(self.frames_sent > 1 and (self.lateness_max_ms > 2 * period_ms
                                              or self.achieved_rate_hz < 0.98 * self.rate_hz))

    def text(self) -> str:
        lines = [
            f"played {self.frames_sent}/{self.frames} frames at {self.rate_hz:.6g} Hz "
            f"(+{self.ramp_frames} ramp frames): achieved {self.achieved_rate_hz:.3f} Hz",
            f"period error |dt - T|: p50 {self.period_error_p50_ms:.3f} ms, p99 {self.period_error_p99_ms:.3f} ms, "
            f"max {self.period_error_max_ms:.3f} ms; lateness mean {self.lateness_mean_ms:.3f} ms, "
            f"p99 {self.lateness_p99_ms:.3f} ms, max {self.lateness_max_ms:.3f} ms; work per frame (write, "
            f"feedback, log) p50 {self.tick_work_p50_ms:.3f} ms, p99 {self.tick_work_p99_ms:.3f} ms",
            f"bus: {self.feedback_reads} feedback reads, {self.retries} retries, "
            f"wire time {self.wire_ms_per_tick:.3f} ms/tick (mean)",
        ]
        if self.tracking_rms_rad:
            lines.append("tracking error (rad, rms / max): " + ", ".join(
                f"{j} {self.tracking_rms_rad[j]:.4f} / {self.tracking_max_rad[j]:.4f}" for j in self.tracking_rms_rad))
        lines.append(f"end: {'torque held' if self.at_end == 'hold' else 'torque disabled'}"
                     + ("; streamed under SCHED_FIFO" if self.realtime else "")
                     + (f"; log: {self.log_path}" if self.log_path else ""))
        if self.slow_motion:
            lines.append(f"FAILED: the servos played the gait in slow motion (at {self.pace:.0%} of the schedule's "
                         f"pace, under {SLOW_MOTION_SHARE:.0%}; {self.achieved_rate_hz:.2f} of {self.rate_hz:.6g} Hz), "
                         "a different gait from the plan's; "
                         "check the bus load (dry run), the baud rate and the adapter's latency timer, or play a "
                         "schedule at a lower rate (gaitforge schedule --rate)")
        elif self.behind_schedule:
            lines.append(f"WARNING: playback fell behind the schedule (latest frame {self.lateness_max_ms:.1f} ms late, "
                         f"{self.achieved_rate_hz:.2f} of {self.rate_hz:.6g} Hz): the servos moved slower than "
                         "planned; check the bus load (dry run), the baud rate and the adapter's latency timer")
        if self.fault:
            lines.append(f"fault: {self.fault}")
        return "\n".join(lines)


@dataclass(frozen=True)
class DryRunReport:
    """Pre-flight and timing, no port opened."""

    frames: int
    duration_s: float
    rate_hz: float
    servos: int
    mode: str
    write_bytes: int
    read_bytes: int
    feedback_every: int
    read_servos: int
    wire_ms_per_tick: float
    wire_ms_feedback_tick: float
    period_ms: float
    ramp_s: float

    def text(self) -> str:
        return (f"dry run: pre-flight passed for {self.servos} servos, {self.frames} frames "
                f"({self.duration_s:.3f} s at {self.rate_hz:.6g} Hz, mode {self.mode}, ramp {self.ramp_s:g} s)\n"
                f"timing: {self.write_bytes} B sync write per tick, a sync read of up to {self.read_servos} "
                f"servos ({self.read_bytes} B) per tick, each servo every {self.feedback_every} ticks: "
                f"{self.wire_ms_per_tick:.3f} ms/tick mean, {self.wire_ms_feedback_tick:.3f} ms at most, "
                f"period {self.period_ms:.3f} ms "
                f"({100 * self.wire_ms_per_tick / self.period_ms:.0f}% bus load); no port opened")


def dry_run(schedule: Schedule, smap: ServoMap) -> DryRunReport:
    plan = plan_playback(schedule, smap)
    b = plan.budget
    return DryRunReport(frames=schedule.n_frames, duration_s=schedule.duration, rate_hz=schedule.rate_hz,
                        servos=len(plan.servos), mode=plan.mode, write_bytes=b.write_bytes,
                        read_bytes=b.read_bytes, feedback_every=b.feedback_every,
                        read_servos=max(len(plan.feedback_group(k)) for k in range(b.feedback_every)),
                        wire_ms_per_tick=b.mean_tick_s * 1e3, wire_ms_feedback_tick=b.feedback_tick_s * 1e3,
                        period_ms=b.period_s * 1e3, ramp_s=smap.ramp_s)


def default_log_path(folder: str | Path = "runs") -> Path:
    """``folder/play-<UTC date-time to the microsecond>.csv``, with ``-2``, ``-3``... added when that
    name (or its summary) is already taken: two runs never share a default log."""
    stem = f"play-{datetime.now(timezone.utc).strftime('%Y%m%d-%H%M%S-%f')}"
    path, n = Path(folder) / f"{stem}.csv", 1
    while path.exists() or path.with_suffix(".summary.json").exists():
        n += 1
        path = Path(folder) / f"{stem}-{n}.csv"
    return path


class StopSignal(threading.Event):
    """A stop requested from outside: install :meth:`on_signal` for SIGINT and SIGTERM and pass this as
    :func:`play`'s ``stop``.

    The first signal sets the event (``reason`` says which); the player sees it at the next frame
    boundary, or before torque-on, and takes its safe stop. A second signal before that safe stop has
    begun (a slow pre-flight, say) interrupts at once (KeyboardInterrupt, the same safe path). Once the
    player has begun stopping (``stopping``) every further signal is only counted (``signals``): nothing
    may cut the torque-off sequence or its report.
    """

    def __init__(self):
        super().__init__()
        self.reason: str | None = None
        self.stopping = False
        self.signals = 0

    def on_signal(self, signum, _frame) -> None:
        self.signals += 1
        if self.stopping:
            return
        if self.is_set():
            self.stopping = True
            raise KeyboardInterrupt
        self.reason = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
        self.set()


def _begin_stop(stop) -> None:
    """Mark ``stop`` (a :class:`StopSignal`, another event or None): the safe stop has begun."""
    if stop is not None:
        stop.stopping = True


@contextmanager
def _signals_held(stop):
    """While the safe stop and its report run: SIGINT/SIGTERM are only noted (main thread; a caller's
    handlers are put back afterwards), so that no KeyboardInterrupt can land inside the torque-off
    sequence, its pauses or the summary."""
    _begin_stop(stop)
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def note(_signum, _frame):
        if stop is not None and hasattr(stop, "signals"):
            stop.signals += 1
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, note)
        except (ValueError, OSError):
            pass
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


class _Log:
    """Commanded vs measured per joint, one row per frame, flushed as it goes."""

    def __init__(self, path: Path, plan: PlaybackPlan, exclusive: bool = False):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "x" if exclusive else "w", newline="")     # x: a default name, never reused
        self._w = csv.writer(self._fh)
        head = ["frame", "t_sched_s", "t_sent_s", "late_ms"]
        for s in plan.servos:
            j = s.joint
            head += [f"{j}.cmd_pos", f"{j}.cmd_tau", f"{j}.meas_pos", f"{j}.meas_vel", f"{j}.meas_tau"]
        self._w.writerow(head)
        self._rows = 0

    def row(self, values: list):
        self._w.writerow(["" if v is None else (repr(float(v)) if isinstance(v, float) else v) for v in values])
        self._rows += 1
        if self._rows % 25 == 0:
            self._fh.flush()

    def close(self):
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()


def _wait_until(target: float, spin_s: float):
    rem = target - time.monotonic()
    if rem > spin_s:
        time.sleep(rem - spin_s)
    while time.monotonic() < target:
        pass


def _parse_feedback(plan: PlaybackPlan, data: dict[int, bytes],
                    group: tuple[int, ...]) -> dict[int, tuple[float, float, float]]:
    """Servo index -> (position rad, velocity rad/s, torque N m) for the servos of ``group``."""
    out = {}
    for i in group:
        s = plan.servos[i]
        d = data[s.id]
        cur = from_bytes(d[0:2], True)
        vel = from_bytes(d[2:6], True)
        pos = from_bytes(d[6:10], True)
        if s.model.has_current_control:
            tau = current_units_to_torque(cur, s.model, s.direction)
        else:                                              # XL430: Present Load, 0.1 % of max
            tau = s.direction * cur / 1000.0 * s.model.stall_torque_nm
        out[i] = (ticks_to_rad(pos, s.offset_deg, s.direction), velocity_units_to_rad_s(vel, s.direction),
                  float(tau))
    return out


class RealtimeSwitch:
    """Switch the calling thread between its normal policy and SCHED_FIFO ``priority`` (Linux, needs
    CAP_SYS_NICE; ``active`` is False when refused or not asked for).

    The SDK busy-waits for status packets (non-blocking reads in a loop); a real-time busy-wait would
    starve the normal-priority kernel work that delivers them, so a real-time player first makes the
    port's reads block briefly (:meth:`SdkBus.blocking_reads`) and sleeps through known wire time.
    """

    def __init__(self, enabled: bool, priority: int = 10):
        self.active = False
        if not enabled or not hasattr(os, "sched_setscheduler"):
            return
        try:
            self._normal = (os.sched_getscheduler(0), os.sched_getparam(0))
            self._fifo = os.sched_param(priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, self._fifo)
            os.sched_setscheduler(0, *self._normal)
        except OSError:
            return
        self.active = True

    def fast(self):
        if self.active:
            os.sched_setscheduler(0, os.SCHED_FIFO, self._fifo)

    def normal(self):
        if self.active:
            os.sched_setscheduler(0, *self._normal)


def _pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else 0.0


def play(schedule: Schedule, smap: ServoMap, *, port: str | None = None, log_path: str | Path | None = None,
         ramp_s: float | None = None, spin_s: float = 0.0005, realtime: bool = False,
         on_tick: Callable[[int, SdkBus], None] | None = None,
         stop: threading.Event | None = None, law=None) -> PlaySummary:
    """Play ``schedule`` on the servos of ``smap`` (see the module docstring).

    ``stop``: an event (set by a signal handler, say) checked before every ramp and play frame; when
    set, playback takes the same safe stop as Ctrl-C and raises PlaybackInterrupted.

    ``port`` overrides the map's port; ``ramp_s`` its ramp time; ``realtime`` plays under SCHED_FIFO
    (see :class:`RealtimeSwitch`; ignored when not permitted, ``PlaySummary.realtime`` says);
    ``on_tick(k, bus)``
    is called after each play frame ``k`` (progress display, fault-injection tests). Raises
    PreflightError before any torque is enabled, HardwareFault / PlaybackInterrupted after a safe stop.

    ``law`` (:class:`hw_export.hostlaw.HostFeedbackLaw`, current mode only): each frame reads every
    servo's feedback first and writes the law's torques as Goal Current instead of the schedule's.
    """
    if law is not None and smap.mode != "current":
        raise PreflightError(f"a host feedback law writes Goal Current: it needs mode = \"current\" "
                             f"({smap.source} has {smap.mode!r})")
    plan = plan_playback(schedule, smap)
    if law is not None and tuple(s.joint for s in plan.servos) != law.joints:
        raise PreflightError(f"the feedback law's joints {law.joints} are not the servos' "
                             f"{tuple(s.joint for s in plan.servos)}")
    port_name = port or smap.port
    if not port_name:
        raise PreflightError(f"no serial port: set 'port' in {smap.source} or pass --port")
    default_log = log_path is None
    log_path = Path(log_path) if log_path is not None else default_log_path()
    ramp_s = smap.ramp_s if ramp_s is None else float(ramp_s)
    if not (math.isfinite(ramp_s) and 0.0 <= ramp_s <= 600.0):
        raise PreflightError(f"ramp time {ramp_s!r} s: must be a number from 0 to 600")
    ids = plan.ids
    bus = SdkBus(port_name, smap.baudrate, latency_ms=smap.latency_ms, retries=smap.retries,
                 names={s.id: s.joint for s in plan.servos})
    try:
        bus.open()
    except PortFault as e:
        raise PreflightError(f"pre-flight: {e}") from None
    log: _Log | None = None
    state = {"frame": None, "phase": "pre-flight", "torque_on": False, "stop": stop}
    try:
        try:
            check_bus(bus, plan, ramp_s=ramp_s)
            _check_stop(stop)
            timing = check_timing(bus, plan, smap, every_tick_all=law is not None)
            state["tick_ms"] = timing.mean_tick_s(schedule.rate_hz) * 1e3
        except HardwareFault as e:
            raise PreflightError(f"pre-flight: {e}{_remedy(e)}", joint=e.joint, servo_id=e.servo_id) from None
        _check_stop(stop)
        log = _Log(log_path, plan, exclusive=default_log)
        prio = RealtimeSwitch(realtime)
        if prio.active:
            bus.blocking_reads()       # the SDK then waits for replies in select(), never spinning
        prio.fast()
        try:
            state["law"] = law
            summary = replace(_run(bus, plan, smap, log, ramp_s, spin_s, on_tick, state), realtime=prio.active,
                              preflight_tick_ms=state["tick_ms"])
        finally:
            prio.normal()
        log.path.with_suffix(".summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
        return summary
    except PreflightError:
        raise
    except HardwareFault as f:
        with _signals_held(stop):
            where = _where(state, schedule)
            sent = _safe_stop(bus, ids, reopen=isinstance(f, PortFault) or not bus.is_open)
            f.frame = state["frame"]
            f.log_path = str(log_path) if log is not None else None
            f.args = (f"{f} {where}; {_stop_text(sent, ids)}; log kept: {f.log_path}",)
            _partial_summary(plan, smap, state, bus, log, str(f))
        raise f
    except KeyboardInterrupt:
        with _signals_held(stop):
            why = getattr(stop, "reason", None) or "Ctrl-C"
            kept = str(log_path) if log is not None else None
            # the safe stop runs whatever the phase: servos may hold torque from an earlier run (at_end =
            # "hold"), or setup may have been cut part-way through its Torque Enable 0 writes
            sent = _safe_stop(bus, ids, reopen=not bus.is_open)
            if not state["torque_on"]:
                err = PlaybackInterrupted(f"stopped ({why}) during {state['phase']}, before this run enabled torque; "
                                          f"{_stop_text(sent, ids)}; no frame was sent"
                                          + (f"; log: {kept}" if kept else ""), frame=None, log_path=kept)
            else:
                where = _where(state, schedule)
                err = PlaybackInterrupted(f"interrupted ({why}) {where}; {_stop_text(sent, ids)}; log kept: "
                                          f"{kept}", frame=state["frame"], log_path=kept)
            _partial_summary(plan, smap, state, bus, log, str(err))
        raise err from None
    except Exception as e:   # anything else (the log's disk full, a bug): the same safe stop, never torque left on
        with _signals_held(stop):
            where = _where(state, schedule)
            sent = _safe_stop(bus, ids, reopen=not bus.is_open)
            err = PlaybackAborted(f"playback aborted {where} by {type(e).__name__}: {e}; {_stop_text(sent, ids)}; "
                                  f"log kept: {log_path if log is not None else None}", frame=state["frame"],
                                  log_path=str(log_path) if log is not None else None)
            try:
                _partial_summary(plan, smap, state, bus, log, str(err))
            except Exception:
                pass
        raise err from e
    finally:
        if log is not None:
            log.close()
        bus.close()


def _partial_summary(plan: PlaybackPlan, smap: ServoMap, state: dict, bus: SdkBus, log: "_Log | None",
                     fault: str) -> None:
    """After a fault, write ``<log>.summary.json`` for the frames that were sent (best effort)."""
    rec = state.get("record")
    if log is None or rec is None:
        return
    log.close()
    try:
        summary = replace(_summary(plan, smap, rec, bus.retries_used, log.path), completed=False, fault=fault,
                          preflight_tick_ms=state.get("tick_ms"))
        log.path.with_suffix(".summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    except (OSError, ValueError, IndexError):
        pass


def _where(state: dict, schedule: Schedule) -> str:
    k = state["frame"]
    if state["phase"] == "play" and k is not None:
        return f"at frame {k} (t = {schedule.t[k]:.3f} s)"
    return f"during {state['phase']}"


def _ids_text(ids) -> str:
    return ", ".join(map(str, ids))


def _stop_text(result: tuple[list[int], list[int]], ids: tuple[int, ...]) -> str:
    """What the safe stop achieved: the ids torque-off was sent to, which of them did not confirm it
    (named as such: a servo whose link is dead may still hold torque), and the ids it could not reach."""
    sent, confirmed = result
    unconfirmed = [i for i in ids if i in sent and i not in confirmed]
    missing = [i for i in ids if i not in sent]
    if not sent:
        return "torque-off sent to ids none; COULD NOT reach ids " + _ids_text(missing)
    text = "torque disabled on ids " + _ids_text([i for i in ids if i in sent])
    if unconfirmed:
        who = "id " if len(unconfirmed) == 1 else "ids "
        text += (f" (torque-off sent to all; {who}{_ids_text(unconfirmed)} did NOT confirm it: no valid reply, so "
                 f"{'it' if len(unconfirmed) == 1 else 'they'} may still hold torque; check, and set watchdog_ms "
                 "in servos.toml so that a servo the host can no longer reach stops by itself)")
    if missing:
        text += "; COULD NOT reach ids " + _ids_text(missing)
    return text


def _safe_stop(bus: SdkBus, ids: tuple[int, ...], reopen: bool) -> tuple[list[int], list[int]]:
    """Torque off everywhere, reopening the port if needed; bounded attempts."""
    bus.port.is_using = False
    for attempt in range(3):
        try:
            if reopen or attempt:
                bus.reopen()
            sent, confirmed = bus.torque_off_all(ids)
            if sent:
                return sent, confirmed
        except (PortFault, KeyboardInterrupt):
            pass
        time.sleep(0.01 * (attempt + 1))
    return [], []


def _remedy(e: HardwareFault) -> str:
    """What to do about a pre-flight bus fault (a hardware error latched before the run: reboot)."""
    bits = getattr(e, "hardware_error", 0)
    if not bits:
        return ""
    return ("; the error stays latched until the servo is rebooted: fix the cause, then reboot it (Reboot in "
            "the Dynamixel Wizard, or power-cycle it) and run again")


def _setup(bus: SdkBus, plan: PlaybackPlan, smap: ServoMap, state: dict):
    """Configure every servo with torque off, then (unless a stop was requested) enable torque."""
    mode = _MODE_VALUE[plan.mode]
    for s in plan.servos:
        bus.write(s.id, 64, 1, 0)
        if bus.read(s.id, 11, 1) != mode:
            bus.write(s.id, 11, 1, mode)
        bus.write(s.id, 9, 1, 0)
        bus.write(s.id, 98, 1, 0)                      # clears a Bus Watchdog error left by a last run
        if smap.watchdog_ms:
            bus.write(s.id, 98, 1, smap.watchdog_ms // 20)
        if plan.mode != "current":
            bus.write(s.id, 108, 4, 0)                 # Profile Acceleration: unlimited
    _check_stop(state.get("stop"))                     # a stop during setup: torque is never enabled
    state["torque_on"] = True
    for s in plan.servos:
        bus.write(s.id, 64, 1, 1)


class _Record:
    """What the stream loop measures (internal, filled in place)."""

    def __init__(self, m: int, ns: int):
        self.t_target = np.empty(m)
        self.t_sent = np.full(m, np.nan)
        self.t_done = np.full(m, np.nan)
        self.frames_sent = 0
        self.ramp_frames = 0
        self.feedback_reads = 0
        self.err_sq = np.zeros(ns)
        self.err_max = np.zeros(ns)
        self.n_err = np.zeros(ns, dtype=int)

    def tracking(self, i: int, measured: float, commanded: float) -> None:
        """Count servo ``i``'s position error (rad) at one frame."""
        e = abs(measured - commanded)
        self.err_sq[i] += e * e
        self.err_max[i] = max(self.err_max[i], e)
        self.n_err[i] += 1


def _run(bus: SdkBus, plan: PlaybackPlan, smap: ServoMap, log: _Log, ramp_s: float, spin_s: float,
         on_tick, state: dict) -> PlaySummary:
    rec = state["record"] = _Record(plan.schedule.n_frames, len(plan.servos))
    state["phase"] = "setup"
    _check_stop(state.get("stop"))
    _setup(bus, plan, smap, state)
    if plan.mode != "current" and ramp_s > 0:
        state["phase"] = "ramp"
        _check_stop(state.get("stop"))
        _ramp(bus, plan, ramp_s, spin_s, rec, state.get("stop"))
    state["phase"] = "play"
    frames = [plan.frame_bytes(k) for k in range(plan.schedule.n_frames)]     # encoded ahead of time
    gc_was_enabled = gc.isenabled()
    gc.disable()                       # no collection pause inside a period
    try:
        if state.get("law") is not None:
            _stream_law(bus, plan, state["law"], log, spin_s, on_tick, state, rec)
        else:
            _stream(bus, plan, frames, log, spin_s, on_tick, state, rec)
    finally:
        if gc_was_enabled:
            gc.enable()
    state["phase"] = "end"
    if smap.at_end == "disable":
        for s in plan.servos:
            bus.write(s.id, 64, 1, 0)
    log.close()
    return _summary(plan, smap, rec, bus.retries_used, log.path)


def _check_stop(stop: threading.Event | None) -> None:
    """Turn a requested stop into the KeyboardInterrupt path, at a frame boundary (never mid-packet);
    from here on further signals are only counted (:class:`StopSignal`)."""
    if stop is not None and stop.is_set():
        _begin_stop(stop)
        raise KeyboardInterrupt


def torque_check_stride(plan: PlaybackPlan) -> int:
    """:func:`hw_export.preflight.check_stride` for this plan's rate and servos."""
    return check_stride(plan.schedule.rate_hz, len(plan.servos))


def _check_torque(bus: SdkBus, plan: PlaybackPlan, k: int, stride: int) -> None:
    """At every ``stride``-th frame read one servo's Torque Enable (64); 0 means that it reset (a supply
    dip, a brown-out) or shut down mid-run and went limp: :class:`TorqueLost`, the fault path's safe stop."""
    if k % stride != stride - 1:
        return
    s = plan.servos[(k // stride) % len(plan.servos)]
    if bus.read(s.id, 64, 1) != 1:
        raise TorqueLost(f"{bus.who(s.id)}: Torque Enable reads 0 mid-run though the player enabled it (the "
                         "servo reset, after a supply dip or brown-out, or shut down: its joint went limp; check "
                         "its power supply, cable and connectors before running again)",
                         servo_id=s.id, joint=s.joint)


def _joint_cells(plan: PlaybackPlan, k: int, meas: dict, rec: _Record | None) -> list:
    """Log cells of frame ``k`` per servo: commanded position/torque, then measured ones (or blanks)."""
    sched = plan.schedule
    cells: list = []
    for i, c in enumerate(plan.columns):
        cmd_pos, cmd_tau = float(sched.pos[k, c]), float(sched.tau[k, c])
        got = meas.get(i)
        if got is None:
            cells += [cmd_pos, cmd_tau, None, None, None]
        else:
            p, v, tq = got
            cells += [cmd_pos, cmd_tau, p, v, tq]
            if rec is not None:
                rec.tracking(i, p, cmd_pos)
    return cells


def _ramp(bus: SdkBus, plan: PlaybackPlan, ramp_s: float, spin_s: float, rec: _Record,
          stop: threading.Event | None = None):
    """Smoothstep from the present position to frame 0 over ``ramp_s``, at the schedule rate; longer
    when needed so that its peak speed stays within half of each servo's maximum."""
    dt = plan.schedule.dt
    ids = plan.ids
    present = bus.sync_read(132, 4, ids)
    rec.feedback_reads += 1
    start = np.array([from_bytes(present[i], True) for i in ids], dtype=float)
    goal0 = plan.goal_ticks[0].astype(float)
    dist_rad = np.abs(goal0 - start) * 2 * math.pi / 4096
    vmax = np.array([s.model.max_velocity_rad_s for s in plan.servos])
    need_s = float(np.max(RAMP_PEAK * dist_rad / (RAMP_SPEED_FRACTION * vmax)))
    n = max(1, int(math.ceil(max(ramp_s, need_s) / dt)))
    speed = np.abs(goal0 - start) * 1.875 / (n * dt)            # peak speed of the smoothstep, pulses/s
    prof = [profile_velocity_units(v * 2 * math.pi / 4096 * 1.25) for v in speed]
    t0 = time.monotonic() + 0.002
    for r in range(1, n + 1):
        x = r / n
        ticks = np.rint(start + (goal0 - start) * x * x * x * (10 - 15 * x + 6 * x * x)).astype(int)
        rows = {}
        for i, s in enumerate(plan.servos):
            head = [] if plan.mode == "position" else plan.row_bytes(i, 0)[:10]   # current, 0 vel, 0 acc
            rows[s.id] = head + to_bytes(prof[i], 4) + to_bytes(int(ticks[i]), 4)
        _wait_until(t0 + (r - 1) * dt, spin_s)
        _check_stop(stop)
        bus.sync_write(plan.write_address, plan.write_size, rows)
        rec.ramp_frames += 1
        group = plan.feedback_group(r)
        if group:
            bus.sync_read(FEEDBACK_ADDR, FEEDBACK_SIZE, tuple(ids[i] for i in group))
            rec.feedback_reads += 1


def _stream(bus: SdkBus, plan: PlaybackPlan, frames: list, log: _Log, spin_s: float, on_tick, state: dict,
            rec: _Record):
    sched = plan.schedule
    ids = plan.ids
    m = sched.n_frames
    everyone = tuple(range(len(ids)))
    stride = torque_check_stride(plan)
    t0 = time.monotonic() + 0.002
    for k in range(m):
        state["frame"] = k
        rec.t_target[k] = target = t0 + (sched.t[k] - sched.t[0])
        _wait_until(target, spin_s)
        _check_stop(state.get("stop"))
        rec.t_sent[k] = sent = time.monotonic()
        bus.sync_write(plan.write_address, plan.write_size, frames[k])
        rec.frames_sent += 1
        row: list = [k, float(sched.t[k]), sent - t0, (sent - target) * 1e3]
        group = everyone if k == m - 1 else plan.feedback_group(k)
        meas = {}
        if group:
            try:
                data = bus.sync_read(FEEDBACK_ADDR, FEEDBACK_SIZE, tuple(ids[i] for i in group))
            except HardwareFault:
                log.row(row + _joint_cells(plan, k, {}, None))       # the frame went out: log it
                raise
            meas = _parse_feedback(plan, data, group)
            rec.feedback_reads += 1
        log.row(row + _joint_cells(plan, k, meas, rec))
        if k < m - 1:
            _check_torque(bus, plan, k, stride)
        rec.t_done[k] = time.monotonic()
        if on_tick is not None:
            on_tick(k, bus)


def _stream_law(bus: SdkBus, plan: PlaybackPlan, law, log: _Log, spin_s: float, on_tick, state: dict,
                rec: _Record):
    """Current mode under a host feedback law: per frame, read every servo, then write the law's torques."""
    sched = plan.schedule
    ids = plan.ids
    everyone = tuple(range(len(ids)))
    limits = [s.model.initial("current_limit") for s in plan.servos]
    stride = torque_check_stride(plan)
    t0 = time.monotonic() + 0.002
    for k in range(sched.n_frames):
        state["frame"] = k
        rec.t_target[k] = target = t0 + (sched.t[k] - sched.t[0])
        _wait_until(target, spin_s)
        _check_stop(state.get("stop"))
        data = bus.sync_read(FEEDBACK_ADDR, FEEDBACK_SIZE, ids)
        rec.feedback_reads += 1
        meas = _parse_feedback(plan, data, everyone)
        q = np.array([meas[i][0] for i in everyone])
        qd = np.array([meas[i][1] for i in everyone])
        u = law.torques(float(sched.t[k] - sched.t[0]), q, qd)
        rows = {}
        for i, s in enumerate(plan.servos):
            units = int(torque_to_current_units(float(u[i]), s.model, s.direction))
            rows[s.id] = to_bytes(max(-limits[i], min(limits[i], units)), 2)
        rec.t_sent[k] = sent = time.monotonic()
        bus.sync_write(102, 2, rows)
        rec.frames_sent += 1
        row: list = [k, float(sched.t[k]), sent - t0, (sent - target) * 1e3]
        for i, c in enumerate(plan.columns):
            p, v, tq = meas[i]
            cmd_pos = float(sched.pos[k, c])
            row += [cmd_pos, float(u[i]), p, v, tq]
            rec.tracking(i, p, cmd_pos)
        log.row(row)
        if k < sched.n_frames - 1:
            _check_torque(bus, plan, k, stride)
        rec.t_done[k] = time.monotonic()
        if on_tick is not None:
            on_tick(k, bus)


def _summary(plan: PlaybackPlan, smap: ServoMap, rec: _Record, retries: int, log_path: Path) -> PlaySummary:
    sched = plan.schedule
    n = rec.frames_sent
    sent = rec.t_sent[:n]
    perr = np.abs(np.diff(sent) - sched.dt) * 1e3
    late = (sent - rec.t_target[:n]) * 1e3 if n else np.zeros(1)
    work = (rec.t_done[:n] - sent) * 1e3
    work = work[np.isfinite(work)]
    achieved = (n - 1) / (sent[-1] - sent[0]) if n > 1 and sent[-1] > sent[0] else 0.0
    # the pace: scheduled time over wall time, least squares over every frame sent (one stall, caught
    # up or at the very end, moves it little; a bus that stays slow moves all of it)
    pace = 1.0
    if n > 2:
        slope = np.polyfit(sched.t[:n] - sched.t[0], sent - sent[0], 1)[0]
        pace = float(1.0 / slope) if slope > 0 else 0.0
    joints = [s.joint for s in plan.servos]
    return PlaySummary(
        frames=sched.n_frames, frames_sent=n, ramp_frames=rec.ramp_frames, rate_hz=sched.rate_hz,
        achieved_rate_hz=float(achieved), period_error_p50_ms=_pct(perr, 50),
        period_error_p99_ms=_pct(perr, 99), period_error_max_ms=float(perr.max()) if perr.size else 0.0,
        lateness_mean_ms=float(late.mean()), lateness_p99_ms=_pct(late, 99), lateness_max_ms=float(late.max()),
        tick_work_p50_ms=_pct(work, 50), tick_work_p99_ms=_pct(work, 99),
        feedback_reads=rec.feedback_reads, retries=retries,
        tracking_rms_rad={j: float(math.sqrt(rec.err_sq[i] / max(rec.n_err[i], 1))) for i, j in enumerate(joints)},
        tracking_max_rad={j: float(rec.err_max[i]) for i, j in enumerate(joints)},
        wire_ms_per_tick=plan.budget.mean_tick_s * 1e3, at_end=smap.at_end, log_path=str(log_path), pace=pace)
