"""Every error urdf_io raises: one type per problem, each message naming file, element and value."""
from __future__ import annotations


class MorphologyError(ValueError):
    """Base of all urdf_io errors: bad input that the caller should report, not a bug."""

    def __init__(self, file, element: str, message: str):
        self.file = str(file) if file is not None else "<string>"
        self.element = element
        super().__init__(f"{self.file}: {element}: {message}")


class URDFSyntaxError(MorphologyError):
    """Malformed XML, or XML that tries to use entities/DTDs (never resolved)."""


class ForbiddenEntityError(URDFSyntaxError):
    """A document that declares or uses XML entities (external or internal): refused, never resolved."""


class URDFStructureError(MorphologyError):
    """The document is well-formed XML but not a URDF we can read (e.g. the root is not <robot>)."""


class MissingAttributeError(URDFStructureError):
    """A required element or attribute is missing (a name, a <mass>, a joint's <child>, ...)."""


class NotANumberError(URDFStructureError):
    """A numeric attribute that does not parse as the right count of numbers."""


class RootError(MorphologyError):
    """No root link, or several."""


class CycleError(MorphologyError):
    """The joints form a cycle."""


class MultipleParentsError(CycleError):
    """A link is the child of two joints (a kinematic loop; URDF describes trees only)."""


class MissingLinkError(MorphologyError):
    """A joint names a link that does not exist."""


class DuplicateNameError(MorphologyError):
    """Two links or two joints share a name."""


class MassError(MorphologyError):
    """A mass that is not positive and finite, or a moving subtree with no mass at all."""


class InertiaError(MorphologyError):
    """An inertia tensor that is not symmetric positive definite or breaks the triangle inequality."""


class AxisError(MorphologyError):
    """A zero or non-finite joint axis."""


class LimitError(MorphologyError):
    """A lower limit above the upper, or a negative velocity/effort limit."""


class UnsupportedJointError(MorphologyError):
    """A joint type we do not model inside the tree (floating, planar)."""


class UnknownJointTypeError(UnsupportedJointError):
    """A joint type that URDF does not define, or none at all."""


class ContactError(MorphologyError):
    """A contact on a link that does not exist, or a malformed contact point."""


class CharacterFileError(MorphologyError):
    """The character .toml is unreadable, has unknown keys or wrong value types."""


class CharacterNotFoundError(MorphologyError):
    """A character name or path that matches no file."""


class MJCFNeedsMujocoError(MorphologyError):
    """An MJCF file, but MuJoCo (the 'sim' extra) is not installed to compile it."""


class MJCFCompileError(MorphologyError):
    """MuJoCo's compiler refused the MJCF file (its message is passed on)."""


class VariantError(MorphologyError):
    """A design variant (urdf_io.variants) that names a body or joint the character lacks, or a bad factor;
    ``detail`` is the message without the file and element."""

    def __init__(self, file, element: str, message: str):
        self.detail = message
        super().__init__(file, element, message)


class AsymmetryError(MorphologyError):
    """A body that is not its own mirror image across the base's x-z plane (a joint or contact with no
    mirrored twin), asked for a mirror-symmetric gait; ``reason`` says why in a few words."""

    def __init__(self, file, element: str, message: str, reason: str = ""):
        self.reason = reason
        super().__init__(file, element, message)
