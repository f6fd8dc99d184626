"""Ground loads of a plan per contact: peak normal force, loading rate, duty factor; time airborne.

Forces are the plan's world contact forces, constant over each step (``traj.contact_force[k]`` over
t[k]..t[k+1]); the normal force F_n is their component along the terrain's normal under the contact
at the step's end, as the planner's rows take it (flat ground: F_z exactly). Forces are in body
weights (m g, m the character's mass).

- peak normal force: max F_n over the steps, body weights;
- loading rate between steps k and k+1: (F_n[k+1] - F_n[k]) / ((h_k + h_k+1) / 2), body weights per
  second (the change over the mean of the two steps); the peak rise is the loading rate, the peak
  fall the unloading rate (a positive number). A cycle (``task == 'cycle'``) also counts the change
  from its last step back to its first;
- duty factor: the share of the plan's time with F_n > ``threshold`` body weights (default 5%);
- airborne fraction: the share of the time with every contact at or below that;
- the end's flight: the time at the plan's end with no contact loaded, and the base's vertical velocity
  at its last node (m/s, up positive): a reach whose end is a fall (the optimum of a horizon that stops
  there) shows a flight and a falling base.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from planner.dynamics import GRAVITY
from planner.terrain import split_forces
from planner.trajectory import FLAT_JSON, Trajectory

LOADED_BW = 0.05      # a contact is loaded above this normal force, in body weights


@dataclass(frozen=True)
class ContactLoad:
    name: str
    peak_normal_bw: float                 # body weights
    peak_normal_t: float                  # s, start of the step with the peak
    peak_loading_rate_bw_per_s: float     # body weights / s, largest rise between consecutive steps
    peak_unloading_rate_bw_per_s: float   # body weights / s, largest fall (>= 0)
    duty_factor: float                    # share of the time loaded, 0..1
    mean_loaded_bw: float                 # body weights, time-average normal force while loaded (0 if never)


@dataclass(frozen=True)
class Loads:
    threshold_bw: float
    contacts: tuple[ContactLoad, ...]
    airborne_fraction: float              # share of the time with no contact loaded, 0..1
    end_flight_s: float = 0.0             # s with no contact loaded at the plan's end
    end_base_vz: float = 0.0              # m/s, the base's vertical velocity at the last node (up +)

    @property
    def peak_normal_bw(self) -> float:
        return max((c.peak_normal_bw for c in self.contacts), default=0.0)

    @property
    def peak_loading_rate_bw_per_s(self) -> float:
        return max((c.peak_loading_rate_bw_per_s for c in self.contacts), default=0.0)

    def contact(self, name: str) -> ContactLoad:
        for c in self.contacts:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_dict(self) -> dict:
        """Strict-JSON data: per contact by name, and the worst over the contacts."""
        return {"threshold_bw": float(self.threshold_bw), "airborne_fraction": float(self.airborne_fraction),
                "end_flight_s": float(self.end_flight_s), "end_base_vz": float(self.end_base_vz),
                "peak_normal_bw": float(self.peak_normal_bw),
                "peak_loading_rate_bw_per_s": float(self.peak_loading_rate_bw_per_s),
                "contacts": {c.name: {k: float(v) for k, v in asdict(c).items() if k != "name"}
                             for c in self.contacts}}


def normal_forces(traj: Trajectory) -> np.ndarray:
    """(N, nc) N: each contact's force along the terrain's normal under it at the step's end (flat: F_z)."""
    if traj.terrain == FLAT_JSON or len(traj.contact_names) == 0:
        return traj.contact_force[:, :, 2].copy()
    return split_forces(traj.terrain_model(), traj.mode, traj.contact_force, traj.contact_pos[1:])[0]


def contact_loads(traj: Trajectory, threshold_bw: float = LOADED_BW) -> Loads:
    """Loads of ``traj``'s contacts (see the module docstring); ``threshold_bw`` in body weights."""
    mg = traj.mass * GRAVITY
    if not mg > 0:
        raise ValueError(f"the plan's mass must be > 0 kg, not {traj.mass}")
    h = np.diff(traj.t)
    T = float(h.sum())
    fz = normal_forces(traj) / mg                           # N x nc, body weights
    loaded = fz > threshold_bw
    cyc = traj.task == "cycle" and len(h) > 1
    nxt = np.roll(fz, -1, axis=0) if cyc else fz[1:]
    hn = np.roll(h, -1) if cyc else h[1:]
    pairs = len(nxt)
    rate = (nxt - fz[:pairs]) / (0.5 * (h[:pairs] + hn))[:, None]     # pairs x nc, bw / s
    out = []
    for c, name in enumerate(traj.contact_names):
        i = int(np.argmax(fz[:, c]))
        t_on = float(h[loaded[:, c]].sum())
        out.append(ContactLoad(
            name=name, peak_normal_bw=float(max(fz[i, c], 0.0)), peak_normal_t=float(traj.t[i]),
            peak_loading_rate_bw_per_s=float(max(rate[:, c].max(), 0.0)) if pairs else 0.0,
            peak_unloading_rate_bw_per_s=float(max(-rate[:, c].min(), 0.0)) if pairs else 0.0,
            duty_factor=t_on / T,
            mean_loaded_bw=float((fz[loaded[:, c], c] * h[loaded[:, c]]).sum() / t_on) if t_on > 0 else 0.0))
    none = ~loaded.any(axis=1)
    air = float(h[none].sum()) / T
    last = np.flatnonzero(~none)
    end_flight = float(h[last[-1] + 1:].sum()) if len(last) else T
    vz = float(traj.qd[-1, traj.q_names.index("base_z")]) if "base_z" in traj.q_names else 0.0
    return Loads(threshold_bw=float(threshold_bw), contacts=tuple(out), airborne_fraction=air,
                 end_flight_s=end_flight, end_base_vz=vz)
