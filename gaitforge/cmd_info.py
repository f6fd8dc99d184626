"""``gaitforge info CHARACTER``: what a character file or URDF becomes."""
from __future__ import annotations

from gaitforge import exitcodes
from urdf_io import MorphologyError, load_character

ERRORS = [(MorphologyError, exitcodes.BAD_INPUT)]


def register(sub) -> None:
    p = sub.add_parser("info", help="print links, joints, masses, contacts and DOF of a character")
    p.add_argument("character", help="bundled name, or path to a .toml, a .urdf or an MJCF .xml")
    p.set_defaults(func=run)


def run(args) -> int:
    m = load_character(args.character)
    print(m.summary())
    return exitcodes.OK
