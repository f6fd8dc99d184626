"""Which servos.toml a ``--servos`` argument names: a file, a character's folder, or a bundled character."""
from __future__ import annotations

from pathlib import Path

SERVO_MAP = "servos.toml"


def servo_map_path(arg: str | Path) -> Path:
    """``arg`` when it is a file; else the servos.toml of the folder or bundled character it names (so an
    installed user can say ``--servos servo_quad``); else ``arg`` unchanged, for the loader to refuse."""
    p = Path(arg)
    if p.is_file():
        return p
    if p.is_dir() and (p / SERVO_MAP).is_file():
        return p / SERVO_MAP
    from urdf_io.character import characters_dir

    bundled = characters_dir() / str(arg) / SERVO_MAP
    return bundled if "/" not in str(arg) and bundled.is_file() else p


def load_servo_map(arg: str | Path):
    """hw_export's loader on the file ``servo_map_path`` finds."""
    from hw_export.servomap import load_servo_map as load

    return load(servo_map_path(arg))
