"""``gaitforge info CHARACTER``: what a character file or URDF becomes."""
from __future__ import annotations

from gaitforge import exitcodes
from planner.errors import TerrainError
from urdf_io import MorphologyError, load_character

ERRORS = [(MorphologyError, exitcodes.BAD_INPUT), (TerrainError, exitcodes.BAD_INPUT)]


def register(sub) -> None:
    p = sub.add_parser("info", help="print links, joints, masses, contacts and DOF of a character")
    p.add_argument("character", help="bundled name, or path to a .toml, a .urdf or an MJCF .xml")
    p.set_defaults(func=run)


def run(args) -> int:
    m = load_character(args.character)
    print(m.summary())
    print("  " + mirror_line(m))
    if m.planning.terrain:       # read as plan reads it: a bad table or map file is an error here too
        from gaitforge.cmd_plan import terrain_of

        print(f"  terrain (its [planning]): {terrain_of(m, None).describe()}")
    return exitcodes.OK


def mirror_line(m) -> str:
    """Whether ``m`` is its own mirror image (its cycles then mirror their halves by default), and if
    not, why (``urdf_io.symmetry``)."""
    from urdf_io.errors import AsymmetryError
    from urdf_io.symmetry import mirror_of

    try:
        mi = mirror_of(m)
    except AsymmetryError as e:
        return f"mirror image: no ({e.element} {e.reason}): cycles are free"
    pairs = mi.pairs
    if not pairs:
        return "mirror image: its own, but no left-right pair of joints to swap: cycles are free"
    free = [m.joints[i].name for i, t in enumerate(mi.joint) if t < 0]
    return (f"mirror image: yes, {pairs} joint pairs across the base's x-z plane"
            + (f", {', '.join(free)} without a twin (moves freely)" if free else "")
            + ": cycles mirror their halves (plan --no-symmetric for a free one)")
