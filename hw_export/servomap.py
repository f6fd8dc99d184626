"""``servos.toml``: which servo drives which joint, and how playback runs.

```toml
port = "/dev/ttyUSB0"      # or pass --port
baudrate = 1000000         # one the SDK supports
rate_hz = 100              # optional: the schedule's rate must equal it
mode = "position"          # position | current_position | current
ramp_s = 2.0               # ramp from the present pose to the first frame, s
feedback_hz = 50           # GroupSyncRead of position/velocity/current, Hz (<= the schedule rate)
at_end = "disable"         # disable | hold (keep torque on at the last frame)
ignore = []                # schedule joints deliberately left unmapped
latency_ms = 16            # host-side read timeout margin (USB adapter latency timer), ms
retries = 2                # bounded retries of a failed feedback read before it is a fault
watchdog_ms = 0            # Bus Watchdog (98): servos stop if the bus is silent this long; 0 = off
torque_feedforward = false # position mode: offset each Goal Position by the error through which the
                           # servo's P gain gives the frame's torque (hw_export.actuator.feedforward_offset)
supply_v = 12.0            # the servos' supply voltage (default: each model's rated voltage)

[servos.left_knee]
id = 3
model = "XM430-W350"
offset_deg = 180.0         # servo angle at joint angle 0 (deg; 0..360 maps to 0..4095)
direction = 1              # +1 or -1
limits_rad = [-1.2, 1.2]   # optional joint limits, checked in pre-flight
```
Every error names the offending key.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from hw_export.errors import ServoMapError, UnknownModelError, UnsupportedModeError
from hw_export.models import ServoModel, get_model

MODES = ("position", "current_position", "current")
AT_END = ("disable", "hold")
SDK_BAUDRATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
                 1152000, 2000000, 2500000, 3000000, 3500000, 4000000)
_TOP_KEYS = {"port", "baudrate", "rate_hz", "mode", "ramp_s", "feedback_hz", "at_end", "ignore",
             "latency_ms", "retries", "watchdog_ms", "servos", "torque_feedforward", "supply_v"}
_SERVO_KEYS = {"id", "model", "offset_deg", "direction", "limits_rad"}


@dataclass(frozen=True)
class ServoSpec:
    """One joint's servo. ``limits_rad`` is (lower, upper) or None."""

    joint: str
    id: int
    model: ServoModel
    offset_deg: float = 0.0
    direction: int = 1
    limits_rad: tuple[float, float] | None = None


@dataclass(frozen=True)
class ServoMap:
    servos: tuple[ServoSpec, ...]
    port: str | None = None
    baudrate: int = 1_000_000
    rate_hz: float | None = None
    mode: str = "position"
    ramp_s: float = 2.0
    feedback_hz: float = 50.0
    at_end: str = "disable"
    ignore: tuple[str, ...] = ()
    latency_ms: float = 16.0
    retries: int = 2
    watchdog_ms: int = 0
    torque_feedforward: bool = False
    supply_v: float | None = None
    source: str = "servos.toml"

    def by_joint(self, joint: str) -> ServoSpec:
        for s in self.servos:
            if s.joint == joint:
                return s
        raise KeyError(f"{self.source}: no servo for joint '{joint}'")

    def by_id(self, servo_id: int) -> ServoSpec | None:
        return next((s for s in self.servos if s.id == servo_id), None)

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(s.joint for s in self.servos)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(s.id for s in self.servos)

    def replace(self, **kw) -> "ServoMap":
        from dataclasses import replace
        return replace(self, **kw)


def supply_out_of_range(servos, volts: float) -> str:
    """'' when every servo's model takes ``volts`` at its input, else why not: each model's input voltage
    limits (control table, 0.1 V); outside them a servo reports an input voltage error and holds no torque."""
    for sp in servos:
        lo, hi = sp.model.initial("min_voltage_limit") / 10.0, sp.model.initial("max_voltage_limit") / 10.0
        if not lo <= volts <= hi:
            return f"{volts:g} V is outside the {sp.model.name}'s input range {lo:g}-{hi:g} V (servos.{sp.joint})"
    return ""


def load_servo_map(path: str | Path) -> ServoMap:
    path = Path(path)
    if not path.is_file():
        raise ServoMapError(f"{path}: no such servo map")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ServoMapError(f"{path}: not valid TOML ({e})") from None
    return parse_servo_map(data, source=str(path))


def _num(data, key, where, *, default=None, positive=False, nonneg=False, integer=False, maximum=None,
         minimum=None):
    if key not in data:
        if default is None:
            raise ServoMapError(f"{where}: '{key}' is required")
        return default
    v = data[key]
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or not math.isfinite(v):
        kind = "an integer" if integer else "a number"
        raise ServoMapError(f"{where}: '{key}' must be {kind}, got {v!r}")
    if positive and v <= 0:
        raise ServoMapError(f"{where}: '{key}' must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ServoMapError(f"{where}: '{key}' must be >= 0, got {v!r}")
    if maximum is not None and v > maximum:
        raise ServoMapError(f"{where}: '{key}' must be at most {maximum}, got {v!r}")
    if minimum is not None and v < minimum:
        raise ServoMapError(f"{where}: '{key}' must be at least {minimum}, got {v!r}")
    return v


def parse_servo_map(data: dict, source: str = "servos.toml") -> ServoMap:
    """Validate a parsed TOML table; raises :class:`ServoMapError` naming the key."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ServoMapError(f"{source}: unknown key '{unknown[0]}' (known: {', '.join(sorted(_TOP_KEYS))})")
    port = data.get("port")
    if port is not None and (not isinstance(port, str) or not port):
        raise ServoMapError(f"{source}: 'port' must be a non-empty string, got {port!r}")
    baud = _num(data, "baudrate", source, default=1_000_000, integer=True)
    if baud not in SDK_BAUDRATES:
        raise ServoMapError(f"{source}: 'baudrate' {baud} is not one the Dynamixel SDK supports "
                            f"({', '.join(map(str, SDK_BAUDRATES))})")
    rate = data.get("rate_hz")
    if rate is not None:
        rate = float(_num(data, "rate_hz", source, positive=True, maximum=2000))
    mode = data.get("mode", "position")
    if mode not in MODES:
        raise ServoMapError(f"{source}: 'mode' must be one of {', '.join(MODES)}, got {mode!r}")
    ramp = float(_num(data, "ramp_s", source, default=2.0, nonneg=True, maximum=600))
    fb = float(_num(data, "feedback_hz", source, default=50.0, positive=True, maximum=2000))
    at_end = data.get("at_end", "disable")
    if at_end not in AT_END:
        raise ServoMapError(f"{source}: 'at_end' must be one of {', '.join(AT_END)}, got {at_end!r}")
    ignore = data.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(j, str) for j in ignore):
        raise ServoMapError(f"{source}: 'ignore' must be a list of joint names, got {ignore!r}")
    latency = float(_num(data, "latency_ms", source, default=16.0, nonneg=True, maximum=1000))
    retries = int(_num(data, "retries", source, default=2, nonneg=True, integer=True, maximum=100))
    watchdog = int(_num(data, "watchdog_ms", source, default=0, nonneg=True, integer=True))
    if watchdog % 20 or watchdog > 127 * 20:
        raise ServoMapError(f"{source}: 'watchdog_ms' must be a multiple of 20 ms up to 2540, got {watchdog}")
    ff = data.get("torque_feedforward", False)
    if not isinstance(ff, bool):
        raise ServoMapError(f"{source}: 'torque_feedforward' must be true or false, got {ff!r}")
    if ff and mode != "position":
        raise ServoMapError(f"{source}: 'torque_feedforward' works through the position P gain: it needs "
                            f"mode = \"position\", not {mode!r}")
    supply = data.get("supply_v")
    if supply is not None:
        supply = float(_num(data, "supply_v", source, positive=True, maximum=30))
    servos_tbl = data.get("servos")
    if not isinstance(servos_tbl, dict) or not servos_tbl:
        raise ServoMapError(f"{source}: '[servos.JOINT]' tables are required (none found)")
    servos = []
    for joint, s in servos_tbl.items():
        where = f"{source}: servos.{joint}"
        if not isinstance(s, dict):
            raise ServoMapError(f"{where}: must be a table with id and model")
        unknown = sorted(set(s) - _SERVO_KEYS)
        if unknown:
            raise ServoMapError(f"{where}: unknown key '{unknown[0]}' (known: {', '.join(sorted(_SERVO_KEYS))})")
        sid = _num(s, "id", where, integer=True)
        if not 0 <= sid <= 252:
            raise ServoMapError(f"{where}.id: must be 0..252, got {sid}")
        if "model" not in s:
            raise ServoMapError(f"{where}: 'model' is required")
        if not isinstance(s["model"], str):
            raise ServoMapError(f"{where}.model: must be a model name such as \"XM430-W350\", got {s['model']!r}")
        try:
            model = get_model(s["model"])
        except UnknownModelError as e:
            raise UnknownModelError(f"{where}.model: {e}") from None
        offset = float(_num(s, "offset_deg", where, default=0.0, minimum=-720, maximum=720))
        direction = s.get("direction", 1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise ServoMapError(f"{where}.direction: must be +1 or -1, got {direction!r}")
        limits = s.get("limits_rad")
        if limits is not None:
            if (not isinstance(limits, list) or len(limits) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in limits)
                    or not limits[0] < limits[1]):
                raise ServoMapError(f"{where}.limits_rad: must be [lower, upper] rad with lower < upper, "
                                    f"got {limits!r}")
            limits = (float(limits[0]), float(limits[1]))
        if mode != "position" and not model.has_current_control:
            raise UnsupportedModeError(f"{where}: {model.name} has no current control; mode '{mode}' "
                                       f"is not possible (use mode = \"position\")")
        servos.append(ServoSpec(joint=joint, id=sid, model=model, offset_deg=offset,
                                direction=int(direction), limits_rad=limits))
    if supply is not None:
        why = supply_out_of_range(servos, supply)
        if why:
            raise ServoMapError(f"{source}: 'supply_v' {why}")
    owner: dict[int, str] = {}
    for s in servos:
        if s.id in owner:
            raise ServoMapError(f"{source}: servos.{s.joint}.id: id {s.id} is already given to joint "
                                f"'{owner[s.id]}'; every servo on a bus needs its own id (give one of them another)")
        owner[s.id] = s.joint
    overlap = sorted(set(ignore) & {s.joint for s in servos})
    if overlap:
        raise ServoMapError(f"{source}: 'ignore' lists '{overlap[0]}', which is also mapped in [servos]")
    return ServoMap(servos=tuple(servos), port=port, baudrate=baud, rate_hz=rate, mode=mode, ramp_s=ramp,
                    feedback_hz=fb, at_end=at_end, ignore=tuple(ignore), latency_ms=latency,
                    retries=retries, watchdog_ms=watchdog, torque_feedforward=ff, supply_v=supply, source=source)
