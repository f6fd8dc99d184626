"""Transcriptions of one interval's dynamics, one module per family, behind one interface (base.py)."""
from __future__ import annotations

from planner.transcription.base import Stage, Transcription
from planner.transcription.collocation import COLLOCATION, Collocation
from planner.transcription.euler import EULER

TRANSCRIPTIONS: dict[str, Transcription] = {**EULER, **COLLOCATION}


def get_transcription(name: str) -> Transcription:
    try:
        return TRANSCRIPTIONS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}: choose one of {', '.join(TRANSCRIPTIONS)}") from None


__all__ = ["Collocation", "Stage", "TRANSCRIPTIONS", "Transcription", "get_transcription"]
