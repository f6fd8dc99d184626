"""Helpers for the plan-analysis tests: small characters and Trajectories built from layout arrays."""
from __future__ import annotations

import numpy as np

from planner.dynamics import base_position, base_rotation, get_dynamics, quat_wxyz
from planner.trajectory import Trajectory
from urdf_io.morphology import PlanningDefaults
from urdf_io.skeleton import Skeleton


def hopper(plane: str = "sagittal"):
    """A box base and one two-segment leg in the plane, a foot contact."""
    sk = Skeleton("hopper").base("torso", mass=2.0, size=(0.3, 0.1, 0.08))
    sk.segment("thigh", "torso", "hip", at=(0.0, 0.0, -0.04), length=0.2, mass=0.4, effort=10.0,
               direction=(0.2, 0.0, -1.0))
    sk.segment("shin", "thigh", "knee", length=0.2, mass=0.2, kind="knee", effort=10.0, contact="foot")
    return sk.build(initial={"knee": 0.5}, planning=PlanningDefaults(plane=plane))


def tiny_hopper():
    """The hopper at a quarter of its size (5 cm segments, 0.1 kg body): length scale ~0.09 m, no planning
    defaults (the step and the base height band for its size)."""
    sk = Skeleton("tiny").base("torso", mass=0.1, size=(0.08, 0.03, 0.02))
    sk.segment("thigh", "torso", "hip", at=(0.0, 0.0, -0.01), length=0.05, mass=0.02, effort=0.2)
    sk.segment("shin", "thigh", "knee", length=0.05, mass=0.01, kind="knee", effort=0.2, contact="foot")
    return sk.build(initial={"knee": 0.5}, planning=PlanningDefaults())


def quad(payload_offset: float = 0.0, payload: float = 0.0):
    """A quadruped with hip abduction (x axis), hip pitch and knee per leg; left-right symmetric unless a
    ``payload`` kg point-like segment hangs from the left front abduction joint ``payload_offset`` m out
    to the side (+y)."""
    sk = Skeleton("quad").base("torso", mass=4.0, size=(0.4, 0.2, 0.08))
    for name, x, y in (("lf", 0.2, 0.1), ("rf", 0.2, -0.1), ("lh", -0.2, 0.1), ("rh", -0.2, -0.1)):
        sk.segment(f"{name}_hub", "torso", f"{name}_abd", at=(x, y, 0.0), axis=(1, 0, 0), length=0.02, mass=0.05,
                   effort=5.0, direction=(0, 0, -1))
        sk.segment(f"{name}_upper", f"{name}_hub", f"{name}_hip", length=0.2, mass=0.3, effort=10.0)
        sk.segment(f"{name}_lower", f"{name}_upper", f"{name}_knee", length=0.2, mass=0.2, effort=10.0,
                   kind="knee" if name[1] == "h" else "elbow", contact=f"{name}_foot")
    if payload > 0:
        sk.segment("pack", "lf_hub", "pack_joint", at=(0.0, 0.0, 0.0), axis=(0, 1, 0), length=2 * payload_offset,
                   mass=payload, radius=1e-4, direction=(0, 1, 0), effort=5.0)
    init = {"lf_hip": 0.3, "lf_knee": -0.6, "rf_hip": 0.3, "rf_knee": -0.6,
            "lh_hip": -0.3, "lh_knee": 0.6, "rh_hip": -0.3, "rh_knee": 0.6}
    return sk.build(initial=init)


def make_traj(morph, mode, t, q, qd, tau, F, character="test") -> Trajectory:
    """A Trajectory from arrays in the dynamics layout's order: q, qd (N+1, nq), tau (N, nj moving),
    F (N, nc, 3) world N. Held joints sit at their layout value with zero rate and torque."""
    dyn = get_dynamics(morph, mode)
    lay = dyn.layout
    held = dict(lay.held)
    names = morph.joint_names
    t, q, qd, tau = (np.asarray(a, dtype=float) for a in (t, q, qd, tau))
    N1 = len(t)
    col = {n: i for i, n in enumerate(lay.q_names)}
    fq = np.column_stack([q[:, :lay.n_base]] + [q[:, col[n]] if n in col else np.full(N1, held[n]) for n in names])
    fqd = np.column_stack([qd[:, :lay.n_base]] + [qd[:, col[n]] if n in col else np.zeros(N1) for n in names])
    jt = {n: i for i, n in enumerate(lay.joint_names)}
    ftau = np.column_stack([tau[:, jt[n]] if n in jt else np.zeros(N1 - 1) for n in names])
    nj, nc = len(names), len(morph.contacts)
    inf = np.full(nj, np.inf)
    jm = {j.name: j for j in morph.joints}
    return Trajectory(
        t=t, q_names=lay.q_names[:lay.n_base] + names, q=fq, qd=fqd,
        base_pos=np.stack([base_position(x, lay) for x in q]),
        base_quat_wxyz=np.stack([quat_wxyz(base_rotation(x, lay)) for x in q]),
        tau_names=names, tau=ftau, joint_active=np.array([n in jt for n in names]),
        joint_lower=-inf, joint_upper=inf, joint_vel_max=inf,
        joint_effort_max=np.array([jm[n].effort for n in names], dtype=float),
        contact_names=tuple(c.name for c in morph.contacts),
        contact_pos=np.stack([np.array(dyn.contact_pos(x)).T.reshape(nc, 3) for x in q]),
        contact_force=np.asarray(F, dtype=float).reshape(N1 - 1, nc, 3),
        body_names=morph.body_names, body_parent=np.array(morph.parent_index()),
        body_pos=np.stack([np.array(dyn.body_pos(x)).T for x in q]), character=character, mode=mode,
        task="reach", mass=morph.total_mass)


def rk4_reference(dyn, x0q, x0v, tau, F, h, n):
    """End state of n plain RK4 steps of dyn.forward (the MX function) over h s: an independent path."""
    q, v = np.array(x0q, dtype=float), np.array(x0v, dtype=float)
    dt = h / n

    def acc(qq, vv):
        return np.array(dyn.forward(qq, vv, tau, F)).ravel()

    for _ in range(n):
        a1 = acc(q, v)
        a2 = acc(q + dt / 2 * v, v + dt / 2 * a1)
        a3 = acc(q + dt / 2 * (v + dt / 2 * a1), v + dt / 2 * a2)
        a4 = acc(q + dt * (v + dt / 2 * a2), v + dt * a3)
        q, v = (q + dt / 6 * (v + 2 * (v + dt / 2 * a1) + 2 * (v + dt / 2 * a2) + (v + dt * a3)),
                v + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4))
    return q, v


def integrated_plan(morph, mode, q0, qd0, h, tau, F, n_ref=100):
    """A plan whose every node is the fine RK4 integration of the previous one (layout order)."""
    dyn = get_dynamics(morph, mode)
    q, qd = [np.asarray(q0, float)], [np.asarray(qd0, float)]
    for k in range(len(h)):
        a, b = rk4_reference(dyn, q[-1], qd[-1], tau[k], np.asarray(F[k]).T, h[k], n_ref)
        q.append(a)
        qd.append(b)
    t = np.concatenate([[0.0], np.cumsum(h)])
    return make_traj(morph, mode, t, np.array(q), np.array(qd), tau, F)
