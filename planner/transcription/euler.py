"""First- and second-order one-step schemes with no extra variables (the first round's transcriptions).

backward (Euler, the dynamics at the end node), forward (Euler, at the start node, the method's
paper), trapezoidal (positions by the mean rate, dynamics at the end node) and midpoint (implicit
midpoint: positions by the mean rate, dynamics at the mean state). The accelerations are the rate
change over the step, (v_k+1 - v_k) / dt.
"""
from __future__ import annotations

from planner.transcription.base import Stage, Transcription


class _Euler(Transcription):
    at: str = "end"           # where the dynamics hold: start | end | mid
    mean_rate: bool = False   # positions advance by the mean of the two rates

    def integration(self, qk, vk, qk1, vk1, extra, dt, acc_scale):
        if self.mean_rate:
            return qk1 - qk - dt * 0.5 * (vk + vk1)
        return qk1 - qk - dt * (vk if self.at == "start" else vk1)

    def stages(self, qk, vk, qk1, vk1, extra, dt, acc_scale):
        a = (vk1 - vk) / dt
        if self.at == "start":
            return [Stage(qk, vk, a, 0.0)]
        if self.at == "mid":
            return [Stage(0.5 * (qk + qk1), 0.5 * (vk + vk1), a, 0.5)]
        return [Stage(qk1, vk1, a, 1.0)]


class Backward(_Euler):
    name, order, at = "backward", 1, "end"
    description = "backward Euler: dynamics at the end node (first order)"


class Forward(_Euler):
    name, order, at = "forward", 1, "start"
    description = "forward Euler: dynamics at the start node, as in the method's paper (first order)"


class Trapezoidal(_Euler):
    name, order, at, mean_rate = "trapezoidal", 1, "end", True
    description = "positions by the mean rate, dynamics at the end node"


class Midpoint(_Euler):
    name, order, at, mean_rate = "midpoint", 2, "mid", True
    description = "implicit midpoint (second order)"


EULER = {t.name: t for t in (Backward(), Forward(), Trapezoidal(), Midpoint())}
