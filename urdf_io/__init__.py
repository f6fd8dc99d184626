"""urdf_io: URDF or MJCF + character file -> Morphology; Morphology -> URDF; validation."""
from urdf_io.character import (bundled_characters, characters_dir, load_character, load_mjcf, load_toml,
                               load_urdf)
from urdf_io.errors import MorphologyError
from urdf_io.morphology import Body, Contact, Joint, Morphology, PlanningDefaults
from urdf_io.writer import urdf_string, write_character

__all__ = ["Body", "Contact", "Joint", "Morphology", "MorphologyError", "PlanningDefaults",
           "bundled_characters", "characters_dir", "load_character", "load_mjcf", "load_toml", "load_urdf",
           "urdf_string", "write_character"]
