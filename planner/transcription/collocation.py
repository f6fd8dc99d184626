"""Implicit Runge-Kutta collocation in second-order form, with the interval's torque and forces held.

Each interval carries s stage accelerations a_1..a_s (nq each, the extra variables). With the
scheme's Butcher tableau (A, b, c) the stage rates and positions follow from them and node k:

    V_i = v_k + dt sum_j A_ij a_j
    Q_i = q_k + c_i dt v_k + dt^2 sum_j (A A)_ij a_j
    v_k+1 = v_k + dt sum_j b_j a_j,      q_k+1 = q_k + dt v_k + dt^2 sum_j (b A)_j a_j   (integration rows)

and the equations of motion hold at every stage (Q_i, V_i, a_i) with the interval's joint torque and
contact force. With the force held constant over the step, as the Trajectory contract says, the
discrete step is then the continuous motion under that force to the scheme's order.

Schemes: Radau IIA with 3 stages (order 5, stiffly accurate: the last stage is node k+1, the choice of
the Cape Town group's contact-implicit orthogonal collocation, Patel et al. 2019), Radau IIA with 2
stages (order 3), Gauss-Legendre with 2 stages (order 4) and Lobatto IIIA with 3 (Hermite-Simpson,
order 4: its first stage is node k).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from planner.transcription.base import Stage, Transcription

_S6 = math.sqrt(6.0)
_S3 = math.sqrt(3.0)


class Collocation(Transcription):
    """An s-stage collocation. ``lifted`` (default): each interior stage's position and rate are
    variables too, defined by linear rows, so each stage's dynamics Hessian involves only that stage's
    own variables (sparse, like a one-step scheme's) instead of a dense block over the whole interval."""

    def __init__(self, name: str, order: int, A, b, c, description: str, lifted: bool = True):
        self.name, self.order, self.description, self.lifted = name, order, description, lifted
        self.A, self.b, self.c = (np.asarray(x, dtype=float) for x in (A, b, c))
        self.A2 = self.A @ self.A
        self.bA = self.b @ self.A
        self.interior = [i for i in range(len(self.b)) if 0.0 < self.c[i] < 1.0]

    @property
    def s(self) -> int:
        return len(self.b)

    def n_extra(self, nq: int) -> int:
        return self.s * nq + (2 * nq * len(self.interior) if self.lifted else 0)

    def _acc(self, extra, nq, acc_scale):
        return [acc_scale * extra[i * nq:(i + 1) * nq] for i in range(self.s)]

    def _lifted(self, extra, nq, i):
        """(Q_i, V_i) variables of interior stage i."""
        o = self.s * nq + 2 * nq * self.interior.index(i)
        return extra[o:o + nq], extra[o + nq:o + 2 * nq]

    def _stage_state(self, qk, vk, a, dt, i):
        V = vk + dt * sum(float(self.A[i, j]) * a[j] for j in range(self.s) if self.A[i, j] != 0.0)
        Q = qk + float(self.c[i]) * dt * vk + dt ** 2 * sum(float(self.A2[i, j]) * a[j] for j in range(self.s)
                                                           if self.A2[i, j] != 0.0)
        return Q, V

    def integration(self, qk, vk, qk1, vk1, extra, dt, acc_scale):
        nq = qk.shape[0]
        a = self._acc(extra, nq, acc_scale)
        dv = sum(float(self.b[j]) * a[j] for j in range(self.s))
        dq = sum(float(self.bA[j]) * a[j] for j in range(self.s) if self.bA[j] != 0.0)
        return ca.vertcat(qk1 - qk - dt * vk - dt ** 2 * dq, vk1 - vk - dt * dv)

    def rate_rows(self, nq: int) -> np.ndarray:
        pair = np.r_[np.zeros(nq, dtype=bool), np.ones(nq, dtype=bool)]
        return np.tile(pair, 1 + (len(self.interior) if self.lifted else 0))

    def internal(self, qk, vk, extra, dt, acc_scale):
        if not self.lifted or not self.interior:
            return ca.SX(0, 1)
        nq = qk.shape[0]
        a = self._acc(extra, nq, acc_scale)
        rows = []
        for i in self.interior:
            Q, V = self._stage_state(qk, vk, a, dt, i)
            Qv, Vv = self._lifted(extra, nq, i)
            rows += [Qv - Q, Vv - V]
        return ca.vertcat(*rows)

    def stages(self, qk, vk, qk1, vk1, extra, dt, acc_scale):
        nq = qk.shape[0]
        a = self._acc(extra, nq, acc_scale)
        out = []
        for i in range(self.s):
            if self.c[i] == 0.0:
                Q, V = qk, vk
            elif self.c[i] == 1.0 and self.b[i] == self.A[i, i] and np.allclose(self.A[i], self.b):
                Q, V = qk1, vk1                      # stiffly accurate: the last stage is node k+1
            elif self.lifted:
                Q, V = self._lifted(extra, nq, i)
            else:
                Q, V = self._stage_state(qk, vk, a, dt, i)
            out.append(Stage(Q, V, a[i], float(self.c[i])))
        return out

    def extra_guess(self, qk, vk, qk1, vk1, dt, acc_scale):
        nq = len(qk)
        a = (np.asarray(vk1) - np.asarray(vk)) / dt
        parts = [np.tile(a / acc_scale, self.s)]
        if self.lifted:
            for i in self.interior:
                t = self.c[i] * dt
                parts += [np.asarray(qk) + t * np.asarray(vk) + 0.5 * t * t * a, np.asarray(vk) + t * a]
        return np.concatenate(parts) if nq else np.zeros(0)


RADAU3 = Collocation(
    "radau3", 5,
    [[(88 - 7 * _S6) / 360, (296 - 169 * _S6) / 1800, (-2 + 3 * _S6) / 225],
     [(296 + 169 * _S6) / 1800, (88 + 7 * _S6) / 360, (-2 - 3 * _S6) / 225],
     [(16 - _S6) / 36, (16 + _S6) / 36, 1 / 9]],
    [(16 - _S6) / 36, (16 + _S6) / 36, 1 / 9], [(4 - _S6) / 10, (4 + _S6) / 10, 1.0],
    "Radau IIA collocation, 3 stages (order 5; the last stage is the end node)")
RADAU2 = Collocation("radau2", 3, [[5 / 12, -1 / 12], [3 / 4, 1 / 4]], [3 / 4, 1 / 4], [1 / 3, 1.0],
                     "Radau IIA collocation, 2 stages (order 3; the last stage is the end node)")
GAUSS2 = Collocation("gauss2", 4, [[1 / 4, 1 / 4 - _S3 / 6], [1 / 4 + _S3 / 6, 1 / 4]], [0.5, 0.5],
                     [0.5 - _S3 / 6, 0.5 + _S3 / 6], "Gauss-Legendre collocation, 2 stages (order 4)")
HERMITE_SIMPSON = Collocation(
    "hermite_simpson", 4, [[0, 0, 0], [5 / 24, 1 / 3, -1 / 24], [1 / 6, 2 / 3, 1 / 6]], [1 / 6, 2 / 3, 1 / 6],
    [0.0, 0.5, 1.0], "Hermite-Simpson (Lobatto IIIA, 3 stages, order 4)")

COLLOCATION = {t.name: t for t in (RADAU3, RADAU2, GAUSS2, HERMITE_SIMPSON)}
