"""Every exception hw_export raises, in one place.

- :class:`ServoMapError` (and :class:`UnknownModelError`, :class:`UnsupportedModeError`): bad input,
  before any port is touched.
- :class:`PreflightError`: pre-flight refused to start; no torque was enabled. Names the joint and
  the frame.
- :class:`HardwareFault` and subclasses: the bus failed during playback; the player has already
  disabled torque (or entered the configured safe state) and kept the log. Names the servo and fault.
- :class:`PlaybackAborted` (a HardwareFault): any other error during playback (the log's disk full,
  say), after the same safe stop.
- :class:`PlaybackInterrupted`: Ctrl-C or SIGTERM during playback, after the same safe stop.
"""
from __future__ import annotations


class HwExportError(Exception):
    """Base of hw_export's errors."""


class ServoMapError(HwExportError, ValueError):
    """``servos.toml`` is unreadable or invalid; the message names the key."""


class UnknownModelError(ServoMapError):
    """A servo model name that is not in the model table."""


class UnsupportedModeError(ServoMapError):
    """The configured mode needs a feature the servo model lacks (e.g. current control on XL430)."""


class PreflightError(HwExportError):
    """Pre-flight refused to start playback. ``joint``/``frame`` say where (None when not one)."""

    def __init__(self, message: str, *, joint: str | None = None, frame: int | None = None,
                 servo_id: int | None = None):
        super().__init__(message)
        self.joint = joint
        self.frame = frame
        self.servo_id = servo_id


class HardwareFault(HwExportError):
    """A bus fault during playback. ``servo_id``/``joint`` name the servo, ``fault`` the kind."""

    fault = "hardware fault"

    def __init__(self, message: str, *, servo_id: int | None = None, joint: str | None = None,
                 frame: int | None = None, log_path=None):
        super().__init__(message)
        self.servo_id = servo_id
        self.joint = joint
        self.frame = frame
        self.log_path = log_path


class ServoNotResponding(HardwareFault):
    fault = "no status packet (servo not answering)"


class CorruptPacket(HardwareFault):
    fault = "corrupt status packet (CRC error)"


class ServoErrorStatus(HardwareFault):
    """A status packet carried an error: the alert bit (hardware error) or an instruction error."""

    fault = "hardware error status"

    def __init__(self, message: str, *, hardware_error: int = 0, **kw):
        super().__init__(message, **kw)
        self.hardware_error = hardware_error


class PortFault(HardwareFault):
    fault = "serial port closed or failing"


class PlaybackAborted(HardwareFault):
    """Playback hit an error that is not the bus's (a log that cannot be written, a bug); the player
    took the same safe stop as for a fault. ``cause`` is the original exception."""

    fault = "playback aborted"


class PlaybackInterrupted(HwExportError):
    """Ctrl-C during playback; torque was disabled and the log kept."""

    def __init__(self, message: str, *, frame: int | None = None, log_path=None):
        super().__init__(message)
        self.frame = frame
        self.log_path = log_path


class TorqueLost(HardwareFault):
    """A servo's Torque Enable read back 0 mid-run while it still answers: it reset (a supply dip, a
    brown-out) or shut down, and its joint went limp."""

    fault = "torque lost (servo reset or shut down)"
