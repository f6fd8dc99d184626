"""A byte-level Dynamixel Protocol 2.0 bus emulator on a pseudo-terminal.

The host (e.g. ``dynamixel_sdk`` through pyserial) opens :attr:`MockBus.path` as its port. The
emulator reads instruction packets from the pty master (header FF FF FD 00, ID, length, instruction,
parameters with byte stuffing, CRC-16), and answers as one emulated servo per configured ID would:

- PING, READ, WRITE, SYNC READ, SYNC WRITE, BULK READ, BULK WRITE, REBOOT; other instructions get an
  instruction error. Status packets carry the error number and the alert bit (0x80) when the servo's
  Hardware Error Status is non-zero; Status Return Level (68) is honoured.
- Each servo has its model's control table (:mod:`hw_export.models`); EEPROM (< 64) is writable only
  with Torque Enable 0, read-only entries refuse writes (access error).
- Present position follows goal position as a first-order lag (time constant ``tau_s``), rate-limited
  by Profile Velocity (or Velocity Limit); present velocity is its derivative, present current a
  proportional "effort" clipped to the current limit. With a ``backend``
  (:class:`hw_export.simservos.SimulatedServos`) the servos instead drive a simulated robot through the
  actuator model (:mod:`hw_export.actuator`) and report its state; the plant is advanced to the wall
  clock on every transaction, before the instruction is executed.
- Optional line-rate pacing: with ``pace=True`` every byte takes 10 bit times at ``baudrate`` in
  both directions, and Return Delay Time (9, 2 us units) is waited before replying.
- Fault injection: :meth:`MockBus.drop_replies`, :meth:`MockBus.corrupt_crc`,
  :meth:`MockBus.set_hardware_error`, :meth:`MockBus.stall` (position frozen, current saturated,
  overload after ``stall_overload_s``).
- Bus Watchdog (98, 20 ms units): when it is set, torque is on and no instruction arrives for that
  long, the servo stops where it is, Bus Watchdog reads -1 and goal writes fail until it is cleared.
- Every write that touches Goal Position is recorded (:meth:`MockBus.goal_writes`) with a
  ``time.monotonic()`` stamp.

It runs in a background thread (:meth:`MockBus.start`, or as a context manager), in-process for tests
or in its own process via ``gaitforge mockbus``.
"""
from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from hw_export.models import (MODE_CURRENT, MODE_CURRENT_POSITION, MODE_EXTENDED_POSITION, MODE_POSITION,
                              VELOCITY_RPM_PER_UNIT, ServoModel)
from hw_export.units import from_bytes, to_bytes

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
INST_PING, INST_READ, INST_WRITE, INST_REBOOT = 0x01, 0x02, 0x03, 0x08
INST_STATUS, INST_SYNC_READ, INST_SYNC_WRITE = 0x55, 0x82, 0x83
INST_BULK_READ, INST_BULK_WRITE = 0x92, 0x93
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE = 1, 2, 3, 4
ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 5, 6, 7
ERRBIT_ALERT = 0x80
_MAX_PACKET = 1024
_TICKS_PER_S_PER_UNIT = VELOCITY_RPM_PER_UNIT / 60.0 * 4096.0


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        table.append(c & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """The Dynamixel Protocol 2.0 CRC-16 (polynomial 0x8005, MSB first, initial 0)."""
    for b in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(payload: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD in instruction + parameters."""
    out = bytearray()
    for b in payload:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(payload: bytes) -> bytes:
    """Inverse of :func:`stuff`: FF FF FD FD -> FF FF FD."""
    out = bytearray()
    i = 0
    while i < len(payload):
        b = payload[i]
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF \
                and i + 1 < len(payload) and payload[i + 1] == 0xFD:
            i += 1
        i += 1
    return bytes(out)


def build_packet(dxl_id: int, payload: bytes) -> bytes:
    """Header, ID, length, stuffed ``payload`` (instruction + parameters), CRC."""
    body = stuff(payload)
    n = len(body) + 2
    pkt = HEADER + bytes([dxl_id, n & 0xFF, n >> 8]) + body
    c = crc16(pkt)
    return pkt + bytes([c & 0xFF, c >> 8])


def status_packet(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return build_packet(dxl_id, bytes([INST_STATUS, error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A received instruction packet. ``t_first`` is when its first chunk arrived (monotonic s)."""

    id: int
    instruction: int
    params: bytes
    crc_ok: bool
    wire_len: int
    t_first: float


class PacketParser:
    """Splits a byte stream into instruction packets, resynchronising on the header."""

    def __init__(self):
        self._buf = bytearray()
        self._t_first: float | None = None

    def feed(self, chunk: bytes, t: float) -> Iterator[Packet]:
        if not self._buf:
            self._t_first = t
        self._buf += chunk
        while True:
            i = self._buf.find(HEADER)
            if i < 0:
                keep = 3 if len(self._buf) >= 3 else len(self._buf)
                del self._buf[:len(self._buf) - keep]
                return
            if i:
                del self._buf[:i]
            if len(self._buf) < 7:
                return
            n = self._buf[5] | (self._buf[6] << 8)
            if n < 3 or n > _MAX_PACKET:
                del self._buf[:1]
                continue
            total = 7 + n
            if len(self._buf) < total:
                return
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            crc_ok = crc16(raw[:-2]) == (raw[-2] | (raw[-1] << 8))
            payload = unstuff(raw[7:-2])
            t_first = self._t_first if self._t_first is not None else t
            self._t_first = t if self._buf else None
            yield Packet(raw[4], payload[0] if payload else 0, payload[1:], crc_ok, total, t_first)


@dataclass(frozen=True)
class GoalWrite:
    """A write that set Goal Position: ``t`` monotonic s, servo ``id``, ``ticks`` (signed)."""

    t: float
    id: int
    ticks: int


class EmulatedServo:
    """One servo's control table and simple dynamics. Use through :class:`MockBus` (its lock)."""

    def __init__(self, dxl_id: int, model: ServoModel, *, tau_s: float, stall_overload_s: float, now: float):
        self.model = model
        self.tau_s = tau_s
        self.stall_overload_s = stall_overload_s
        self.mem = bytearray(700)
        self.access = bytearray(700)                 # 0 none, 1 R, 2 RW
        for r in model.registers:
            self.access[r.address:r.address + r.size] = bytes([2 if r.access == "RW" else 1]) * r.size
        self._reset_all()
        self._set("id", dxl_id)
        self.pos = float(self.get("present_position"))
        self.vel = 0.0
        self.last_t = now
        self.drop = False
        self.corrupt: int | None = 0                 # None: corrupt every reply; n: the next n
        self.delays: list[float] = []                # s: hold back the next replies this long each
        self.short = 0                               # the next n replies lose their parameters
        self.stalled = False
        self.stall_since: float | None = None
        self.reboot_pending = False

    # control table -------------------------------------------------------------------------------
    def _reset_all(self):
        for r in self.model.registers:
            self.mem[r.address:r.address + r.size] = bytes(to_bytes(r.initial, r.size))

    def reset_ram(self):
        for r in self.model.registers:
            if not r.eeprom:
                self.mem[r.address:r.address + r.size] = bytes(to_bytes(r.initial, r.size))
        self.stalled = False
        self.stall_since = None
        self._set("present_position", int(round(self.pos)))
        self._set("goal_position", int(round(self.pos)))

    def get(self, name: str) -> int:
        r = self.model.reg(name)
        return from_bytes(self.mem[r.address:r.address + r.size], r.signed)

    def _set(self, name: str, value: int):
        r = self.model.reg(name)
        self.mem[r.address:r.address + r.size] = bytes(to_bytes(int(value), r.size))

    @property
    def id(self) -> int:
        return self.mem[7]

    @property
    def torque_enabled(self) -> bool:
        return bool(self.mem[64])

    @property
    def hardware_error(self) -> int:
        return self.mem[70]

    def read(self, addr: int, n: int) -> tuple[int, bytes]:
        if addr < 0 or n < 0 or addr + n > len(self.mem):
            return ERR_ACCESS, b""
        return 0, bytes(self.mem[addr:addr + n])

    def write(self, addr: int, data: bytes, now: float, record: list | None) -> int:
        """Apply a write; returns a Protocol 2.0 error number (0 = done)."""
        n = len(data)
        if n == 0 or addr < 0 or addr + n > len(self.mem):
            return ERR_ACCESS
        if any(a != 2 for a in self.access[addr:addr + n]):
            return ERR_ACCESS
        if addr < 64 and self.torque_enabled:
            return ERR_ACCESS                          # EEPROM locked while torque is on
        if addr <= 64 < addr + n and data[64 - addr] and self.hardware_error:
            return ERR_RESULT_FAIL                     # torque stays off until REBOOT after a shutdown
        if self.watchdog_tripped and addr < 120 and addr + n > 100:
            return ERR_RESULT_FAIL                     # goals are frozen until Bus Watchdog is cleared
        was_on = self.torque_enabled
        self.mem[addr:addr + n] = data
        if not was_on and self.torque_enabled:
            self.pos = float(self.get("present_position"))
            if not (addr <= 116 and addr + n >= 120):
                self._set("goal_position", int(round(self.pos)))
        if addr < 120 and addr + n > 116 and record is not None:
            record.append(GoalWrite(now, self.id, self.get("goal_position")))
        return 0

    @property
    def watchdog_tripped(self) -> bool:
        return self.mem[98] == 0xFF                    # Bus Watchdog reads -1 after it fired

    # dynamics ------------------------------------------------------------------------------------
    def watchdog_due(self, now: float, last_rx: float | None) -> float | None:
        """When the Bus Watchdog fires, if it is set, armed and due by ``now`` (else None)."""
        wd = self.mem[98]
        if last_rx is not None and 0 < wd < 0x80 and self.torque_enabled:
            fire = last_rx + wd * 0.020
            if fire <= now:
                return fire
        return None

    def trip_watchdog(self):
        self.mem[98] = 0xFF                            # Bus Watchdog error: stop where it is
        self._set("goal_position", int(round(self.pos)))
        self._set("goal_velocity", 0)

    def update(self, now: float, last_rx: float | None = None):
        """Advance to ``now``. ``last_rx``: when the bus last carried an instruction (Bus Watchdog)."""
        fire = self.watchdog_due(now, last_rx)
        if fire is not None:
            self._advance(fire)
            self.trip_watchdog()
        self._advance(now)

    def set_present(self, pos: float, vel_units: float, current_a: float, pwm: float, desired: float, now: float):
        """Present values from a simulation backend (pulses, velocity units, A, PWM units, pulses)."""
        self.pos = pos
        self.last_t = now
        self._set("present_position", int(round(pos)))
        self._set("position_trajectory", int(round(desired)))
        self._set("present_velocity", int(round(vel_units)))
        self._set("velocity_trajectory", int(round(vel_units)))
        self._set("present_pwm", int(round(pwm)))
        self._set("moving", int(abs(vel_units) > self.get("moving_threshold")))
        self._set("realtime_tick", int(now * 1000) % 32768)
        if self.model.has_current_control:
            units = current_a / (self.model.current_unit_ma * 1e-3)
            self._set("present_current", int(round(max(-32768, min(32767, units)))))
        else:                                        # Present Load, 0.1 % of the stall torque's current
            self._set("present_load", int(round(max(-1000, min(1000, 1000 * current_a / self.model.stall_current_a)))))

    _COMMAND_REGS = ("goal_position", "goal_velocity", "goal_pwm", "profile_velocity", "velocity_limit",
                     "position_p_gain", "position_i_gain", "position_d_gain", "velocity_p_gain", "velocity_i_gain",
                     "pwm_limit", "min_position_limit", "max_position_limit")

    def command_row(self) -> list[int]:
        """The control-table entries the firmware acts on (see hw_export.actuator.DriveCommands)."""
        row = [int(self.torque_enabled and not self.stalled), self.mem[11]] + [self.get(n) for n in self._COMMAND_REGS]
        cur = self.model.has_current_control
        return row + [self.get("goal_current") if cur else 0, self.get("current_limit") if cur else 0]

    def _advance(self, now: float):
        dt = now - self.last_t
        if dt <= 0:
            return
        self.last_t = now
        mode = self.mem[11]
        on = self.torque_enabled
        effort = 0.0
        if on and self.stalled:
            self.vel = 0.0
            effort = 1.0
            if self.stall_since is None:
                self.stall_since = now
            elif now - self.stall_since >= self.stall_overload_s:
                self.mem[70] |= 0x20
                if self.mem[63] & 0x20:
                    self.mem[64] = 0
        elif on and mode in (MODE_POSITION, MODE_EXTENDED_POSITION, MODE_CURRENT_POSITION):
            goal = float(self.get("goal_position"))
            if mode == MODE_POSITION:
                goal = min(max(goal, self.get("min_position_limit")), self.get("max_position_limit"))
            err = goal - self.pos
            step = err * (1.0 - math.exp(-dt / self.tau_s))
            limit_units = self.get("profile_velocity") or self.get("velocity_limit")
            if limit_units > 0:
                cap = limit_units * _TICKS_PER_S_PER_UNIT * dt
                step = min(max(step, -cap), cap)
            self.pos += step
            self.vel = step / dt
            effort = max(-1.0, min(1.0, err / 200.0))
        else:
            self.vel = 0.0
        if not self.stalled:
            self.stall_since = None
        self._set("present_position", int(round(self.pos)))
        self._set("position_trajectory", int(round(self.pos)))
        self._set("present_velocity", int(round(self.vel / _TICKS_PER_S_PER_UNIT)))
        self._set("velocity_trajectory", int(round(self.vel / _TICKS_PER_S_PER_UNIT)))
        self._set("moving", int(abs(self.vel) / _TICKS_PER_S_PER_UNIT > self.get("moving_threshold")))
        self._set("realtime_tick", int(now * 1000) % 32768)
        if self.model.has_current_control:
            limit = self.get("current_limit")
            cur = self.get("goal_current") if (on and mode == MODE_CURRENT) else effort * limit
            self._set("present_current", int(round(max(-limit, min(limit, cur)))))
        else:
            self._set("present_load", int(round(effort * 1000)))


class MockBus:
    """Emulated servos behind a pseudo-terminal. ``servos``: mapping or pairs of id -> ServoModel."""

    def __init__(self, servos, *, baudrate: int = 1_000_000, pace: bool = False, tau_s: float = 0.02,
                 stall_overload_s: float = 0.1, realtime: bool = False, backend=None, latency_s: float = 0.0):
        pairs = list(servos.items()) if isinstance(servos, dict) else list(servos)
        ids = [i for i, _ in pairs]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate servo ids in {ids}")
        if not (math.isfinite(tau_s) and tau_s > 0):
            raise ValueError(f"position time constant tau_s {tau_s!r} s: must be a positive number")
        if not (math.isfinite(latency_s) and latency_s >= 0):
            raise ValueError(f"latency_s {latency_s!r} s: must be a number >= 0")
        now = time.monotonic()
        self.latency_s = float(latency_s)    # every reply held this long (a USB adapter's latency timer)
        self.baudrate = int(baudrate)
        self.pace = pace
        self.realtime = realtime
        self._servos = {i: EmulatedServo(i, m, tau_s=tau_s, stall_overload_s=stall_overload_s, now=now)
                        for i, m in sorted(pairs)}
        self.backend = backend
        if backend is not None:
            if sorted(backend.ids) != sorted(ids):
                raise ValueError(f"the simulation backend drives ids {sorted(backend.ids)}, the bus has {sorted(ids)}")
            self._order = [self._servos[i] for i in backend.ids]
            for i, (pos, vel, cur, pwm, des) in backend.feedback().items():
                s = self._servos[i]
                s.set_present(pos, vel, cur, pwm, des, now)
                s._set("goal_position", int(round(pos)))
        self._lock = threading.RLock()
        self._goal_writes: list[GoalWrite] = []
        self.counts: dict[int, int] = {}
        self.crc_errors_received = 0
        self._master = self._slave = None
        self._wake_r = self._wake_w = None
        self._thread: threading.Thread | None = None
        self._bus_free = 0.0
        self._last_rx: float | None = None
        self._stop = False
        self.path: str | None = None

    @classmethod
    def from_servo_map(cls, smap, **kw) -> "MockBus":
        from hw_export.errors import ServoMapError

        kw.setdefault("baudrate", smap.baudrate)
        ids = [s.id for s in smap.servos]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            joints = [s.joint for s in smap.servos if s.id == dup[0]]
            raise ServoMapError(f"{smap.source}: id {dup[0]} is given to {' and '.join(joints)}; ids must be unique")
        return cls([(s.id, s.model) for s in smap.servos], **kw)

    # lifecycle -----------------------------------------------------------------------------------
    def start(self) -> "MockBus":
        if self._thread is not None:
            return self
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=f"mockbus {self.path}", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        if self._thread is None:
            return
        self._stop = True
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=5)
        self._thread = None
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> "MockBus":
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until stopped (or ``timeout`` s); True when stopped."""
        t = self._thread
        if t is not None:
            t.join(timeout)
        return self._thread is None or not t.is_alive()

    # state and records for tests ----------------------------------------------------------------
    @property
    def lock(self) -> threading.RLock:
        """The bus's lock: hold it to read a backend's state between transactions."""
        return self._lock

    def servo(self, dxl_id: int) -> EmulatedServo:
        return self._servos[dxl_id]

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(self._servos)

    def torque_enabled(self, dxl_id: int) -> bool:
        with self._lock:
            self._update_all(time.monotonic())              # an overload shutdown may be due by now
            return self._servos[dxl_id].torque_enabled

    def register(self, dxl_id: int, name: str) -> int:
        with self._lock:
            self._update_all(time.monotonic())
            return self._servos[dxl_id].get(name)

    def set_register(self, dxl_id: int, name: str, value: int):
        """Set a control-table entry directly (as if configured beforehand), bypassing access rules."""
        with self._lock:
            self._servos[dxl_id]._set(name, value)

    def set_position(self, dxl_id: int, ticks: int):
        """Move the emulated shaft (as if by hand) to ``ticks``; goal follows while torque is off."""
        if self.backend is not None:
            raise ValueError("set_position: the shafts are a simulated robot's joints (a backend is attached)")
        with self._lock:
            s = self._servos[dxl_id]
            s.pos = float(ticks)
            s._set("present_position", int(ticks))
            if not s.torque_enabled:
                s._set("goal_position", int(ticks))

    def goal_writes(self, dxl_id: int | None = None) -> list[GoalWrite]:
        with self._lock:
            return [w for w in self._goal_writes if dxl_id is None or w.id == dxl_id]

    def clear_records(self):
        with self._lock:
            self._goal_writes.clear()

    # fault injection -----------------------------------------------------------------------------
    def drop_replies(self, dxl_id: int, on: bool = True):
        """The servo still obeys instructions but its status packets are lost."""
        with self._lock:
            self._servos[dxl_id].drop = on

    def corrupt_crc(self, dxl_id: int, count: int | None = None):
        """Corrupt the CRC of the next ``count`` replies from the servo (None: all, 0: stop)."""
        with self._lock:
            self._servos[dxl_id].corrupt = count

    def set_hardware_error(self, dxl_id: int, bits: int = 0x20):
        """Raise Hardware Error Status bits (0x20 overload); shutdown bits turn torque off."""
        with self._lock:
            s = self._servos[dxl_id]
            s.mem[70] |= bits
            if s.mem[63] & bits:
                s.mem[64] = 0

    def stall(self, dxl_id: int, on: bool = True):
        """Freeze the output shaft: current saturates and overload follows after stall_overload_s."""
        if self.backend is not None:
            raise ValueError("stall: not available with a simulation backend (the shaft is a simulated joint)")
        with self._lock:
            s = self._servos[dxl_id]
            now = time.monotonic()
            s.update(now, self._last_rx)
            s.stalled = on
            s.stall_since = now if on else None

    def delay_replies(self, dxl_id: int, delay_s: float, count: int = 1):
        """Hold back the servo's next ``count`` status packets ``delay_s`` seconds each (a USB hiccup);
        the bus is busy meanwhile, as with a real half-duplex line."""
        with self._lock:
            self._servos[dxl_id].delays.extend([float(delay_s)] * count)

    def short_replies(self, dxl_id: int, count: int = 1):
        """Send the servo's next ``count`` status packets without their parameters (valid CRC)."""
        with self._lock:
            self._servos[dxl_id].short = count

    def brown_out(self, dxl_id: int):
        """The servo restarts (a supply dip): RAM back to defaults, torque off; it answers as before."""
        with self._lock:
            self._servos[dxl_id].reset_ram()

    def clear_faults(self):
        with self._lock:
            for s in self._servos.values():
                s.drop, s.corrupt, s.stalled = False, 0, False

    # the bus -------------------------------------------------------------------------------------
    def _byte_time(self) -> float:
        return 10.0 / self.baudrate

    @staticmethod
    def _wait_until(t: float):
        """Sleep until monotonic time ``t`` (never early; a sleep may overshoot by the OS's slack)."""
        while True:
            rem = t - time.monotonic()
            if rem <= 0:
                return
            time.sleep(rem)

    def _run(self):
        if self.realtime and hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))   # this thread only
            except OSError:
                pass
        parser = PacketParser()
        while not self._stop:
            try:
                r, _, _ = select.select([self._master, self._wake_r], [], [], 0.2)
            except (OSError, ValueError):
                return
            if self._wake_r in r:
                return
            if self._master not in r:
                continue
            try:
                chunk = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                time.sleep(0.01)
                continue
            now = time.monotonic()
            for pkt in parser.feed(chunk, now):
                try:
                    self._handle(pkt)
                except OSError:
                    pass

    def _send(self, data: bytes):
        """Write to the host; dropped after 0.5 s if nobody drains the pty (no host attached)."""
        view = memoryview(data)
        give_up = time.monotonic() + 0.5
        while view and not self._stop and time.monotonic() < give_up:
            try:
                n = os.write(self._master, view)
                view = view[n:]
            except BlockingIOError:
                select.select([], [self._master], [], 0.05)

    def _status_bytes(self, servo: EmulatedServo, error: int, params: bytes) -> bytes | None:
        if servo.drop:
            return None
        if servo.hardware_error:
            error |= ERRBIT_ALERT
        if servo.short:
            servo.short -= 1
            params = b""
        pkt = bytearray(status_packet(servo.id, error, params))
        if servo.corrupt is None or servo.corrupt > 0:
            pkt[-1] ^= 0x5A
            pkt[-2] ^= 0xA5
            if servo.corrupt:
                servo.corrupt -= 1
        return bytes(pkt)

    def _handle(self, pkt: Packet):
        bt = self._byte_time()
        if self.pace:        # the instruction is on the wire until its last byte has arrived
            self._bus_free = max(pkt.t_first, self._bus_free) + pkt.wire_len * bt
        replies: list[tuple[EmulatedServo, int, bytes]] = []
        with self._lock:
            self.counts[pkt.instruction] = self.counts.get(pkt.instruction, 0) + 1
            now = time.monotonic()
            self._update_all(now)
            self._last_rx = now
            if not pkt.crc_ok:
                self.crc_errors_received += 1
                s = self._servos.get(pkt.id)
                if s is not None and s.mem[68] >= 2:
                    replies.append((s, ERR_CRC, b""))
            else:
                replies = self._execute(pkt, now)
            out = []
            hold = 0.0
            for s, err, params in replies:
                if s.delays and not s.drop:
                    hold = max(hold, s.delays.pop(0))
                data = self._status_bytes(s, err, params)
                if self.pace:   # each servo answers after its Return Delay Time, one after another
                    self._bus_free += 2e-6 * s.mem[9] + (len(data) * bt if data else 0.0)
                if data:
                    out.append(data)
            for s, _, _ in replies:
                if s.reboot_pending:
                    s.reboot_pending = False
                    s.reset_ram()
        if out:
            hold = max(hold, self.latency_s)     # the adapter hands replies over when its timer runs out
        if hold:
            time.sleep(hold)
        if self.pace:
            # one sleep until the last reply has finished on the wire, then hand them all over: the
            # host sees the complete answer no earlier than real servos would deliver it
            self._wait_until(self._bus_free)
        if out:
            self._send(b"".join(out))

    def _update_all(self, now: float):
        """Every servo to ``now`` (under the lock): its own dynamics, or the backend's simulation."""
        if self.backend is None:
            for s in self._servos.values():
                s.update(now, self._last_rx)
            return
        fires = sorted((t, s.id) for s in self._order if (t := s.watchdog_due(now, self._last_rx)) is not None)
        for t, dxl_id in fires:
            self._advance_backend(t)
            self._servos[dxl_id].trip_watchdog()
        self._advance_backend(now)

    def _advance_backend(self, now: float):
        from hw_export.actuator import DriveCommands

        rows = np.array([s.command_row() for s in self._order], dtype=float)
        cols = rows.T
        cmd = DriveCommands(torque_on=cols[0] > 0, mode=cols[1].astype(int), goal_position=cols[2],
                            goal_velocity=cols[3], goal_pwm=cols[4], profile_velocity=cols[5],
                            velocity_limit=cols[6], position_p=cols[7], position_i=cols[8], position_d=cols[9],
                            velocity_p=cols[10], velocity_i=cols[11], pwm_limit=cols[12], min_position=cols[13],
                            max_position=cols[14], goal_current=cols[15], current_limit=cols[16])
        self.backend.advance(now, cmd)
        for dxl_id, (pos, vel, cur, pwm, des) in self.backend.feedback().items():
            self._servos[dxl_id].set_present(pos, vel, cur, pwm, des, now)

    def _targets(self, dxl_id: int) -> list[EmulatedServo]:
        if dxl_id == BROADCAST_ID:
            return list(self._servos.values())
        s = self._servos.get(dxl_id)
        return [s] if s is not None else []

    def _execute(self, pkt: Packet, now: float) -> list[tuple[EmulatedServo, int, bytes]]:
        inst, p, out = pkt.instruction, pkt.params, []
        unicast = pkt.id != BROADCAST_ID
        rec = self._goal_writes
        if inst == INST_PING:
            for s in self._targets(pkt.id):
                mn = s.get("model_number")
                out.append((s, 0, bytes([mn & 0xFF, mn >> 8, s.mem[6]])))
        elif inst == INST_READ:
            if not unicast:
                return []
            for s in self._targets(pkt.id):
                if len(p) != 4:
                    out.append((s, ERR_DATA_LENGTH, b""))
                    continue
                err, data = s.read(p[0] | p[1] << 8, p[2] | p[3] << 8)
                if s.mem[68] >= 1:
                    out.append((s, err, data))
        elif inst == INST_WRITE:
            for s in self._targets(pkt.id):
                if len(p) < 3:
                    err = ERR_DATA_LENGTH
                else:
                    err = s.write(p[0] | p[1] << 8, bytes(p[2:]), now, rec)
                if unicast and s.mem[68] >= 2:
                    out.append((s, err, b""))
        elif inst == INST_REBOOT:
            for s in self._targets(pkt.id):
                s.reboot_pending = True
                if unicast:
                    out.append((s, 0, b""))
            if not unicast:
                for s in self._targets(pkt.id):
                    s.reboot_pending = False
                    s.reset_ram()
        elif inst == INST_SYNC_READ and not unicast and len(p) >= 4:
            addr, n = p[0] | p[1] << 8, p[2] | p[3] << 8
            for dxl_id in p[4:]:
                s = self._servos.get(dxl_id)
                if s is not None:
                    err, data = s.read(addr, n)
                    out.append((s, err, data))
        elif inst == INST_SYNC_WRITE and not unicast and len(p) >= 4:
            addr, n = p[0] | p[1] << 8, p[2] | p[3] << 8
            body = p[4:]
            if n > 0:
                for k in range(0, len(body) - n, n + 1):
                    s = self._servos.get(body[k])
                    if s is not None:
                        s.write(addr, bytes(body[k + 1:k + 1 + n]), now, rec)
        elif inst == INST_BULK_READ and not unicast:
            for k in range(0, len(p) - 4, 5):
                s = self._servos.get(p[k])
                if s is not None:
                    err, data = s.read(p[k + 1] | p[k + 2] << 8, p[k + 3] | p[k + 4] << 8)
                    out.append((s, err, data))
        elif inst == INST_BULK_WRITE and not unicast:
            k = 0
            while k + 5 <= len(p):
                n = p[k + 3] | p[k + 4] << 8
                s = self._servos.get(p[k])
                if s is not None:
                    s.write(p[k + 1] | p[k + 2] << 8, bytes(p[k + 5:k + 5 + n]), now, rec)
                k += 5 + n
        elif unicast:
            for s in self._targets(pkt.id):
                out.append((s, ERR_INSTRUCTION, b""))
        return out
