"""Which character a saved plan was made for, when only its files are at hand."""
from __future__ import annotations

from pathlib import Path

from urdf_io.character import bundled_characters

CHARACTER_DIR = "character"     # a plan folder's own copy of its design (gaitforge sweep writes one)


def plan_character(recorded: str, traj_path: str | Path) -> str:
    """The character file to load for the plan at ``traj_path`` whose trajectory records ``recorded``:

    - the plan folder's own ``character/NAME.toml`` (a design of a sweep: the variant, not its base);
    - ``recorded`` when it exists (relative paths also from the plan's folder);
    - a bundled character's name when ``recorded`` was a bundled file of another install or checkout
      (``.../characters/NAME/NAME.toml``), so a plan that moved between machines still loads;
    - else ``recorded`` itself, for the loader's error."""
    folder = Path(traj_path).parent
    own = sorted((folder / CHARACTER_DIR).glob("*.toml"))
    if len(own) == 1:
        return str(own[0])
    p = Path(recorded)
    if p.exists():
        return recorded
    if not p.is_absolute() and (folder / p).exists():
        return str(folder / p)
    if p.suffix == ".toml" and p.parent.name == p.stem and p.stem in bundled_characters():
        return p.stem
    return recorded
