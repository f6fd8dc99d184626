"""The interface every transcription implements: one interval's continuous dynamics as algebraic rows.

An interval k runs from node k (q_k, v_k) to node k+1 over dt = h_k hm seconds, with the joint torque
and the contact forces held constant (the Trajectory contract). A transcription says

- which extra per-interval variables it needs (``n_extra``: stage accelerations for collocation),
- its ``integration`` rows (equalities tying the end node to the start node),
- its ``stages``: the (q, v, qdd) points where the equations of motion must hold with the interval's
  torque and forces; the dynamics rows are built from them by ``planner.constraints``.

So a new transcription is a new module with one class: the NLP, the residual check and the feedback
law all read it through this interface.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca
import numpy as np

GRAVITY = 9.81


@dataclass(frozen=True)
class Stage:
    """A point of the interval where the dynamics hold: coordinates, rates, accelerations (SX)."""

    q: ca.SX
    v: ca.SX
    a: ca.SX
    c: float          # where in the interval, as a fraction of dt (0 = node k, 1 = node k+1)


class Transcription(ABC):
    """One interval's rows. ``acc_scale`` (1/s^2 per unit) turns extra variables into accelerations."""

    name: str = ""
    order: int = 1            # order of the local position error for smooth motion
    description: str = ""

    def n_extra(self, nq: int) -> int:
        """Extra decision variables per interval (0 for the Euler family)."""
        return 0

    @abstractmethod
    def integration(self, qk, vk, qk1, vk1, extra, dt, acc_scale: float) -> ca.SX:
        """Equality rows (SX column) that tie node k+1 to node k."""

    @abstractmethod
    def stages(self, qk, vk, qk1, vk1, extra, dt, acc_scale: float) -> list[Stage]:
        """Where the equations of motion hold, with the interval's torque and contact forces."""

    def internal(self, qk, vk, extra, dt, acc_scale: float) -> ca.SX:
        """Equality rows that define extra variables from node k (lifted stage states); none by default.
        With the stage dynamics they determine the extra variables from node k, the torque and force."""
        return ca.SX(0, 1)

    def rate_rows(self, nq: int) -> np.ndarray:
        """Which rows of [integration; internal] are in rates (m/s, rad/s) rather than positions."""
        return np.zeros(nq, dtype=bool)

    def extra_guess(self, qk: np.ndarray, vk: np.ndarray, qk1: np.ndarray, vk1: np.ndarray, dt: float,
                    acc_scale: float) -> np.ndarray:
        """A seed for the extra variables from the two nodes (constant acceleration)."""
        n = self.n_extra(len(qk))
        if not n:
            return np.zeros(0)
        a = (np.asarray(vk1) - np.asarray(vk)) / dt / acc_scale
        return np.tile(a, n // len(qk))
