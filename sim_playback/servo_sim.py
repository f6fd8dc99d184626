"""A MuJoCo robot for servos to drive: the plant behind ``play --sim`` and ``mockbus --sim``.

:class:`ServoPlant` is the physics side of a simulated servo bus (the plant interface of
:mod:`hw_export.simservos`, which this module does not import): joint torques in, joint angles and
rates out, one MuJoCo step at a time. Its model is :func:`sim_playback.replay.build_model`'s (the same
contact spheres, limb capsules, ground and base joints as a replay: sagittal plans get the planar base
of their plan, a free 3-D base is the ``plane="3d"`` model), with each servo's gear armature, friction
and damping set on its joint by ``set_drive``.

It starts in the plan's initial state (``from_plan``; the contacts the plan's first step loads pressed
``start_press`` m into the ground, as a replay starts) or standing still in the character's initial pose
(``standing``), records the robot at ``sample_rate`` (base, bodies, contacts and their forces, for the
summary and the animation) and notices a fall, judged without a plan: the base more than
``fall_height`` L below its starting height (L the starting base height above the lowest contact), its
orientation more than ``fall_angle`` rad off the starting one, the base body on the ground, or the
simulation diverging.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.dynamics import GRAVITY
from planner.trajectory import Trajectory
from sim_playback.replay import (UNSTABLE_TEXT, ReplaySettings, _angle_between, _mujoco, build_model,
                                 press_loaded_contacts, pressed_contacts, quiet_warnings, step_once)
from urdf_io.morphology import Morphology

FALL_CHECK_S = 0.002       # s between fall checks (and checks for limbs on the ground)


def standing_trajectory(morph: Morphology, plane: str = "sagittal") -> Trajectory:
    """The character standing still in its initial pose (the base lowered until the lowest contact
    touches the ground), as a one-step Trajectory of zero rates and torques."""
    from planner.dynamics import base_position, base_rotation, get_dynamics, quat_wxyz
    from planner.nlp import initial_pose

    dyn = get_dynamics(morph, plane)
    lay = dyn.layout
    q_lay = initial_pose(morph, dyn)
    q0 = dict(zip(morph.joint_names, morph.q0_joints()))
    col = {n: i for i, n in enumerate(lay.q_names)}
    q = np.concatenate([q_lay[:lay.n_base], [q_lay[col[n]] if n in col else q0[n] for n in morph.joint_names]])
    nj, nc = morph.n_joints, len(morph.contacts)
    Q = np.tile(q, (2, 1))
    P = np.array(dyn.contact_pos(q_lay)).T.reshape(nc, 3)
    B = np.array(dyn.body_pos(q_lay)).T
    jm = {j.name: j for j in morph.joints}
    return Trajectory(
        t=np.array([0.0, 1.0]), q_names=lay.q_names[:lay.n_base] + morph.joint_names, q=Q, qd=np.zeros_like(Q),
        base_pos=np.tile(base_position(q_lay, lay), (2, 1)), base_quat_wxyz=np.tile(quat_wxyz(base_rotation(q_lay, lay)), (2, 1)),
        tau_names=morph.joint_names, tau=np.zeros((1, nj)),
        joint_active=np.array([n in lay.joint_names for n in morph.joint_names]),
        joint_lower=np.array([jm[n].lower for n in morph.joint_names]),
        joint_upper=np.array([jm[n].upper for n in morph.joint_names]),
        joint_vel_max=np.array([jm[n].velocity for n in morph.joint_names]),
        joint_effort_max=np.array([jm[n].effort for n in morph.joint_names]),
        contact_names=tuple(c.name for c in morph.contacts), contact_pos=np.tile(P, (2, 1, 1)),
        contact_force=np.zeros((1, nc, 3)), body_names=morph.body_names, body_parent=np.array(morph.parent_index()),
        body_pos=np.tile(B, (2, 1, 1)), character=morph.source or morph.name, mode=plane, task="reach",
        mass=morph.total_mass)


def sagittal_in_3d(traj: Trajectory) -> Trajectory:
    """A sagittal plan's arrays with a free 3-D base (base_y, roll and yaw zero): to run a planar plan
    on a robot that is not held in its plane."""
    if traj.mode == "3d":
        return traj
    from dataclasses import replace

    nb = traj.n_base
    col = {n: i for i, n in enumerate(traj.q_names[:nb])}
    names = ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw")

    def lift(a):
        out = np.zeros((len(a), 6 + a.shape[1] - nb))
        for i, n in enumerate(names):
            if n in col:
                out[:, i] = a[:, col[n]]
        out[:, 6:] = a[:, nb:]
        return out

    return replace(traj, q_names=names + tuple(traj.q_names[nb:]), q=lift(traj.q), qd=lift(traj.qd), mode="3d")


@dataclass(frozen=True, eq=False)
class PlantRecord:
    """What the simulated robot did, sampled at the plant's ``sample_rate`` (M samples, simulated s)."""

    t: np.ndarray                      # (M,) s of simulated time (0 = released)
    base_pos: np.ndarray               # (M, 3) m
    body_pos: np.ndarray               # (M, nb, 3) m
    contact_pos: np.ndarray            # (M, nc, 3) m
    contact_force: np.ndarray          # (M, nc, 3) N, world force of the ground on each contact
    joint_q: np.ndarray                # (M, nj) rad, the plant's joints
    fell_at: float | None
    fell_reason: str
    touched: tuple[tuple[str, float], ...]    # (body, first time s) of limb segments on the ground

    def window(self, t0: float, t1: float) -> "PlantRecord":
        """The samples with t0 <= t <= t1 (s)."""
        k = (self.t >= t0 - 1e-9) & (self.t <= t1 + 1e-9)
        return PlantRecord(self.t[k], self.base_pos[k], self.body_pos[k], self.contact_pos[k], self.contact_force[k],
                           self.joint_q[k], self.fell_at, self.fell_reason, self.touched)

    def distance(self) -> float:
        """Base x at the last sample minus at the first, m."""
        return float(self.base_pos[-1, 0] - self.base_pos[0, 0]) if len(self.t) > 1 else 0.0


class ServoPlant:
    """A character in MuJoCo, stepped one ``dt`` at a time under given joint torques (see the module
    docstring). ``traj`` gives the model's coordinates, welded joints and starting state."""

    def __init__(self, morph: Morphology, traj: Trajectory, *, mu: float | None = None, dt: float = 5e-4,
                 sample_rate: float = 100.0, fall_height: float = 0.5, fall_angle: float = 0.8, start_node: int = 0,
                 start_press: float = ReplaySettings.start_press):
        mujoco = self._mj = _mujoco()
        self.morph, self.traj = morph, traj
        self.mu = float(morph.planning.mu if mu is None else mu)
        q0 = traj.q[start_node]
        L = float(traj.base_pos[start_node, 2] - traj.contact_pos[start_node, :, 2].min()) if len(traj.contact_names) \
            else float(traj.base_pos[start_node, 2])
        self.length = max(L, 0.05)
        settings = ReplaySettings(dt=dt, mu=self.mu)
        self.mm = build_model(morph, traj, settings, self.length)
        self.model = self.mm.model
        self.data = mujoco.MjData(self.model)
        act = self.mm.qpos_idx >= 0
        self.data.qpos[self.mm.qpos_idx[act]] = q0[act]
        self.data.qvel[self.mm.dof_idx[act]] = traj.qd[start_node][act]
        mujoco.mj_forward(self.model, self.data)
        if start_node < traj.n_intervals:     # as a replay starts: the first step's loaded contacts pressed
            press_loaded_contacts(mujoco, self.model, self.data, self.mm, traj, pressed_contacts(traj)[start_node],
                                  start_press)
        nb = traj.n_base
        cols = [nb + i for i, a in enumerate(traj.joint_active) if a]
        self.joint_names = tuple(traj.q_names[c] for c in cols)
        self._jq = self.mm.qpos_idx[cols].astype(int)
        self._jv = self.mm.dof_idx[cols].astype(int)
        self._damping0 = self.model.dof_damping[self._jv].copy()
        self.dt = float(dt)
        self._root = int(self.mm.body_ids[0])
        self._z0 = float(self.data.xpos[self._root][2])
        self._quat0 = self.data.xquat[self._root].copy()
        self.fall_height, self.fall_angle = fall_height, fall_angle
        self._every = max(1, int(round(1.0 / (sample_rate * self.dt))))
        self._check_every = max(1, int(round(FALL_CHECK_S / self.dt)))
        self._n = 0
        self._sphere_of = {int(g): i for i, g in enumerate(self.mm.sphere_ids)}
        self._c6 = np.zeros(6)
        self._rec: dict[str, list] = {k: [] for k in ("t", "base", "bodies", "cpos", "cfrc", "q")}
        self.fell_at: float | None = None
        self.fell_reason = ""
        self._touched: dict[str, float] = {}
        self._record()

    @classmethod
    def from_plan(cls, morph: Morphology, traj: Trajectory, **kw) -> "ServoPlant":
        """The robot in the plan's model, starting in the plan's state at t = 0."""
        return cls(morph, traj, **kw)

    @classmethod
    def standing(cls, morph: Morphology, plane: str | None = None, **kw) -> "ServoPlant":
        """The robot standing still in its initial pose; ``plane`` sagittal (planar base, the default of
        the character's planning) or 3d (free base)."""
        return cls(morph, standing_trajectory(morph, plane or morph.planning.plane), **kw)

    # the plant interface of hw_export.simservos ---------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self._jq], self.data.qvel[self._jv]

    def set_drive(self, joint: str, *, armature: float, friction: float, damping: float) -> None:
        i = self.joint_names.index(joint)
        d = self._jv[i]
        self.model.dof_armature[d] = armature
        self.model.dof_frictionloss[d] = friction
        self.model.dof_damping[d] = self._damping0[i] + damping
        self._mj.mj_forward(self.model, self.data)

    @quiet_warnings
    def step(self, tau) -> None:
        data = self.data
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[self._jv] = tau
        t_before = float(data.time)
        if step_once(self._mj, self.model, data):   # state and clock zeroed
            data.time = t_before + self.model.opt.timestep
            if self.fell_at is None:
                self.fell_at, self.fell_reason = t_before, UNSTABLE_TEXT
        self._n += 1
        if self.fell_at is None and self._n % self._check_every == 0:
            self._check_fall()
        if self._n % self._every == 0:
            self._record()

    def base_state(self) -> dict[str, float]:
        """The base's coordinates (the plan's names: base_x, base_z, base_pitch in a sagittal model) and
        their rates (NAME.vel), as an ideal state estimator would give them."""
        out = {}
        for i in range(self.traj.n_base):
            n = self.traj.q_names[i]
            out[n] = float(self.data.qpos[self.mm.qpos_idx[i]])
            out[n + ".vel"] = float(self.data.qvel[self.mm.dof_idx[i]])
        return out

    # records --------------------------------------------------------------------------------------
    def _check_fall(self) -> None:
        data, mm = self.data, self.mm
        for i in range(data.ncon):
            con = data.contact[i]
            other = con.geom2 if con.geom1 == mm.floor_id else con.geom1 if con.geom2 == mm.floor_id else -1
            if other in mm.limb_geoms and mm.limb_geoms[other] not in self._touched:
                self._touched[mm.limb_geoms[other]] = float(data.time)
        dz = float(data.xpos[self._root][2]) - self._z0
        ang = _angle_between(self._quat0, data.xquat[self._root])
        base = self.traj.body_names[0]
        if not np.all(np.isfinite(data.qpos)):
            self.fell_at, self.fell_reason = float(data.time), "simulation diverged"
        elif dz < -self.fall_height * self.length:
            self.fell_at, self.fell_reason = float(data.time), f"base {-dz:.3f} m below its starting height"
        elif ang > self.fall_angle:
            self.fell_at, self.fell_reason = float(data.time), f"base tilted {ang:.2f} rad from its starting orientation"
        elif base in self._touched:
            self.fell_at, self.fell_reason = float(data.time), f"the base body '{base}' touched the ground"

    def _record(self) -> None:
        data, mm, mujoco = self.data, self.mm, self._mj
        r = self._rec
        r["t"].append(float(data.time))
        r["base"].append(data.xpos[self._root].copy())
        r["bodies"].append(data.xpos[mm.body_ids].copy())
        r["cpos"].append(data.geom_xpos[mm.sphere_ids].copy())
        F = np.zeros((len(mm.sphere_ids), 3))
        for i in range(data.ncon):
            con = data.contact[i]
            for g, sign in ((con.geom2, 1.0), (con.geom1, -1.0)):
                if g in self._sphere_of:
                    mujoco.mj_contactForce(self.model, data, i, self._c6)
                    F[self._sphere_of[g]] += sign * (con.frame.reshape(3, 3).T @ self._c6[:3])
        r["cfrc"].append(F)
        r["q"].append(data.qpos[self._jq].copy())

    def record(self) -> PlantRecord:
        r = self._rec
        nb, nc = len(self.mm.body_ids), len(self.mm.sphere_ids)
        return PlantRecord(t=np.array(r["t"]), base_pos=np.array(r["base"]).reshape(-1, 3),
                           body_pos=np.array(r["bodies"]).reshape(-1, nb, 3),
                           contact_pos=np.array(r["cpos"]).reshape(-1, nc, 3),
                           contact_force=np.array(r["cfrc"]).reshape(-1, nc, 3),
                           joint_q=np.array(r["q"]).reshape(-1, len(self.joint_names)), fell_at=self.fell_at,
                           fell_reason=self.fell_reason,
                           touched=tuple(sorted(self._touched.items(), key=lambda kv: kv[1])))

    def motion(self, rec: PlantRecord | None = None, label: str = "simulated servos"):
        """The record (default: all of it) as a :class:`sim_playback.animate.Motion`, time from 0."""
        from sim_playback.animate import Motion

        rec = rec or self.record()
        cb = np.array([self.morph.body_names.index(c.body) for c in self.morph.contacts], dtype=int)
        t = rec.t - rec.t[0]
        return Motion(label, t, rec.body_pos, rec.contact_pos, t, rec.contact_force, self.traj.body_parent, cb,
                      self.traj.mass * GRAVITY)
