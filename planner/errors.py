"""Every error the planner raises, in one place."""
from __future__ import annotations


class PlannerError(Exception):
    """Base of planner errors."""


class PlannerInputError(PlannerError, ValueError):
    """Settings or a task that cannot be planned (the message says which value and why; ``field``: the
    PlanSettings field at fault, when one is, and ``why`` the reason alone)."""

    def __init__(self, message: str, field: str | None = None, why: str | None = None):
        super().__init__(message)
        self.field = field
        self.why = why


class ImpossibleTaskError(PlannerInputError):
    """A task that the character cannot do whatever the solver tries (checked before solving)."""


class WarmStartError(PlannerInputError):
    """A warm-start trajectory that does not fit this character or mode."""


class DynamicsCacheError(PlannerError):
    """A cached dynamics file that cannot be read (it is rebuilt, this is only raised when asked)."""


class TerrainError(PlannerInputError):
    """A terrain spec or height map that cannot be used (the message names the field and why)."""
