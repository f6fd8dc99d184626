"""Replay a plan in MuJoCo, a physics engine this project did not write.

The character's URDF (``urdf_io.urdf_string``) is loaded with ``mujoco.MjSpec.from_string``; the root
link gets base joints that match the plan's coordinates exactly (sagittal: slide x, slide z, hinge y;
3d: slide x, y, z then hinge z, y, x, i.e. R = Rz(yaw) Ry(pitch) Rx(roll)), so ``q`` maps one to one.
Joints the sagittal plan held still are welded at their value. Each contact point gets a small sphere
centred on it and the ground plane sits one sphere radius below z = 0, so a resting contact point is at
z = 0 as in the plan (on a terrain, its boxes or height field sit one radius below its surface:
``sim_playback.terrain_geoms``); a replay starts with the contacts its first step loads pressed
``start_press`` (0.04 mm) into it, as a loaded foot settles. Every other segment (body origin to
child joint, body to contact point, stopped short of the sphere) is a capsule that collides with the
ground only: it is there to notice when anything but a contact point touches the ground.

Control at every fine step (``dt``), one of ``sim_playback.control.CONTROLS``: ``feedback``, the plan's
own law from gains.npz (u = sat(u_ref[k] + K[k] (x - x_ref(t))), the default when a law is given);
``pd``, the planned torque of the current step (held constant, as the planner assumes) plus
``Kp (q_ref - q) + Kd (qd_ref - qd)`` on every planned joint, with the plan's state (q_ref, qd_ref)
linear between nodes (the default without a law); ``open-loop``, the planned torques only; ``wbc``,
the contact-aware QP of ``sim_playback.wbc`` (a QP each millisecond, its torque held between). Each is
clipped to the joint's effort limit. PD gains are stated relative to the character: ``Kp = kp m g L`` N m/rad and
``Kd = kd m g L sqrt(L / g)`` N m s/rad (m total mass, L the plan's length scale); the defaults
(kp 2, kd 0.2: 26 N m/rad and 0.59 N m s/rad for the Finger Runner) make a tracking term that corrects
drift but is too weak to carry a gait alone, so a plan verifies only when its own torques are right.

The replay is only as faithful as the plan's time step: the planner's backward Euler at h ~ 20 ms
drops a body in flight by an extra g h^2 / 2 per step and moves fast joints by tenths of a radian per
step, so a plan at the default ``hm`` 0.02 lands earlier than physics does; at h ~ 5-10 ms replay and
plan agree to centimetres.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from planner.dynamics import GRAVITY
from planner.gains import Gains
from planner.trajectory import Trajectory, unconverged_reason
from sim_playback.contact_match import agreement, mismatches, planned_at
from sim_playback.control import FeedbackLaw, JointPD, interval, resolve_control, stable_dt
from sim_playback.errors import ControlModeError, PhysicsEngineMissing, ReplayModelError
from sim_playback.terrain_geoms import add_ground
from urdf_io import urdf_string
from urdf_io.morphology import Morphology

VERIFY_DISTANCE_FRACTION = 0.9   # a plan verifies when the checked replay covers >= 90% of its distance ...
VERIFY_DISTANCE_OVERSHOOT = 1.1  # ... and at most 110% of it ...
                                 # ... without a fall


def _mujoco():
    try:
        import mujoco
    except ImportError:
        raise PhysicsEngineMissing("replay needs MuJoCo: pip install 'gaitforge[sim]'") from None
    return mujoco


@dataclass(frozen=True)
class Perturbation:
    """One model error of a robustness replay; the controller is not told of it.

    ``mass_scale`` multiplies every body's mass and rotational inertia in the MuJoCo model;
    ``friction_scale`` the ground's (and the contact spheres') friction coefficient, of the plan's;
    ``effort_scale`` every joint's torque limit, i.e. the control's saturation. The push is a horizontal
    force of ``push_bw`` body weights (the plan's mass times g) on the base body, at its centre of mass,
    from ``push_at`` of the plan's duration for ``push_s`` s, in the plan's forward direction: the
    horizontal direction from the planned start to the planned end of the base (+x if it does not move).
    """

    name: str
    mass_scale: float = 1.0
    friction_scale: float = 1.0
    effort_scale: float = 1.0
    push_bw: float = 0.0
    push_at: float = 1.0 / 3.0
    push_s: float = 0.1

    def describe(self) -> str:
        parts = []
        if self.mass_scale != 1.0:
            parts.append(f"every mass and inertia x {self.mass_scale:g}")
        if self.friction_scale != 1.0:
            parts.append(f"ground friction x {self.friction_scale:g}")
        if self.effort_scale != 1.0:
            parts.append(f"torque limits x {self.effort_scale:g}")
        if self.push_bw:
            parts.append(f"forward push of {self.push_bw:g} body weights for {self.push_s:g} s "
                         f"from {self.push_at:.3g} of the plan's duration")
        return ", ".join(parts) or "none"

    def push_window(self, duration: float) -> tuple[float, float]:
        """(start, end) s of the push in a plan of ``duration`` s."""
        t0 = self.push_at * duration
        return t0, t0 + self.push_s


PERTURBATIONS = (                  # what ``verify --perturb`` replays, each as its own check
    Perturbation("mass+10%", mass_scale=1.1),
    Perturbation("mass-10%", mass_scale=0.9),
    Perturbation("friction-20%", friction_scale=0.8),
    Perturbation("torque-limit-90%", effort_scale=0.9),
    Perturbation("push-0.2bw", push_bw=0.2),
)


@dataclass(frozen=True)
class ReplaySettings:
    """How a plan is replayed. Lengths relative to the plan's length scale L (m) unless stated."""

    dt: float = 5e-4                   # s, physics step
    kp: float = 2.0                    # Kp = kp m g L, N m/rad
    kd: float = 0.2                    # Kd = kd m g L sqrt(L/g), N m s/rad
    control: str | None = None         # "feedback" | "pd" | "open-loop" | "wbc"; None: feedback with a law, else pd
    torque_scale: float = 1.0          # multiplies the planned torques (a test knob)
    mu: float = 5.0                    # ground friction coefficient
    sphere_radius: float = 0.01        # contact sphere radius / L
    contact_timeconst: float = 0.002   # s, MuJoCo solref time constant of every contact
    # m: each replay (and local replay) starts with the contacts its first step loads pressed this deep
    # into the ground, by the least change of the joint angles that keeps the other contacts' heights.
    # MuJoCo's soft contact pushes only on a sphere that penetrates (under a load it settles about
    # g tc^2 deep, tc the time constant: 0.04 mm at 2 ms); at the plan's height 0 the loaded feet
    # carried nothing for the first milliseconds and their stance torques swung them off the ground
    # (the Canine's sprint: hind feet planned at 0.53 bw each, 12 mm up by 20 ms). 0: no press
    start_press: float = 4e-5
    fall_height: float = 0.5           # fell when |base z - planned z| > fall_height L ...
    fall_angle: float = 0.8            # ... or the base orientation is off the plan's by > this (rad)
    sample_rate: float = 200.0         # Hz, rate of the recorded time series
    clip_effort: bool = True           # saturate the joint torque at the URDF effort limit
    perturbation: Perturbation | None = None   # model error of a robustness replay

    @property
    def timeconst_used(self) -> float:
        """The contact time constant MuJoCo uses, s: at least twice the physics step (its solref safety
        rule raises a smaller one to that)."""
        return max(self.contact_timeconst, 2.0 * self.dt)

    def gains(self, mass: float, length: float) -> tuple[float, float]:
        """(Kp N m/rad, Kd N m s/rad) for a character of ``mass`` kg and length scale ``length`` m."""
        mgl = mass * GRAVITY * length
        return self.kp * mgl, self.kd * mgl * math.sqrt(length / GRAVITY)


@dataclass(frozen=True, eq=False)
class ReplayReport:
    """What happened in one replay. Arrays are sampled at ``settings.sample_rate`` (M samples)."""

    control: str                       # "feedback" | "pd" | "open-loop"
    settings: ReplaySettings           # as used: dt is the stable step, control resolved
    kp: float                          # N m/rad (pd; 0 otherwise)
    kd: float                          # N m s/rad (pd; 0 otherwise)
    control_detail: str                # the law in words, with its gains
    t: np.ndarray                      # (M,) s
    base_pos: np.ndarray               # (M, 3) m, replayed base origin
    base_pos_plan: np.ndarray          # (M, 3) m, planned base origin at the same times
    body_pos: np.ndarray               # (M, nb, 3) m, body frame origins (traj.body_names order)
    contact_pos: np.ndarray            # (M, nc, 3) m, contact points
    contact_force: np.ndarray          # (M, nc, 3) N, world force of the ground on each contact
    joint_error: np.ndarray            # (M, nj) rad (m), q - q_ref of the planned joints (0 if held)
    torque: np.ndarray                 # (M, nj) N m, the torque applied over the step just taken (0 if held)
    planned_distance: float            # m, base x at the end minus at the start, in the plan (a plan that
                                       # moves sideways too: its travel in the plane, see _distances)
    distance: float                    # m, the same in the replay (sideways: its progress that way)
    touched: tuple[tuple[str, float], ...]   # (body, first time s) of non-contact geoms on the ground
    fell: bool
    fell_at: float | None              # s
    fell_reason: str
    wall_s: float
    push_impulse: np.ndarray = field(default_factory=lambda: np.zeros(3))   # (3,) N s applied by the push
    # sim_playback.contact_match: lasting disagreements of the contacts' loads with the plan's, in time
    # order up to the fall, and the share of the time plan and replay agree on which contacts are loaded
    contact_mismatches: tuple = ()
    contact_agreement: float = float("nan")

    def first_mismatches(self) -> tuple:
        """The first contact mismatch of each kind (missing, unplanned), in time order."""
        seen, out = set(), []
        for m in self.contact_mismatches:
            if m.kind not in seen:
                seen.add(m.kind)
                out.append(m)
        return tuple(out)

    @property
    def base_error(self) -> np.ndarray:
        """(M,) m, distance between replayed and planned base origin over time."""
        return np.linalg.norm(self.base_pos - self.base_pos_plan, axis=1)

    @property
    def distance_ratio(self) -> float:
        return self.distance / self.planned_distance if abs(self.planned_distance) > 1e-9 else float("nan")

    @property
    def max_joint_error(self) -> float:
        return float(np.abs(self.joint_error).max()) if self.joint_error.size else 0.0

    @property
    def touched_other(self) -> bool:
        return bool(self.touched)

    @property
    def reaches(self) -> bool:
        """Covered between VERIFY_DISTANCE_FRACTION and VERIFY_DISTANCE_OVERSHOOT of the planned distance
        (in its direction): a replay that runs half as far again is not following the plan either."""
        if abs(self.planned_distance) < 1e-9:
            return bool(abs(self.distance) <= 0.1)
        return bool(VERIFY_DISTANCE_FRACTION <= self.distance_ratio <= VERIFY_DISTANCE_OVERSHOOT)

    @property
    def verifies(self) -> bool:
        return self.reaches and not self.fell

    def base_error_samples(self, n: int = 5) -> list[tuple[float, float]]:
        """(t s, base error m) at ``n`` evenly spaced instants from a fifth of the run to its end."""
        idx = np.unique(np.round(np.linspace(0.2, 1.0, n) * (len(self.t) - 1)).astype(int))
        return [(float(self.t[i]), float(self.base_error[i])) for i in idx]

    def summary(self) -> dict:
        return {
            "control": self.control, "control_detail": self.control_detail, "kp_Nm_per_rad": self.kp,
            "kd_Nms_per_rad": self.kd, "dt_s": self.settings.dt, "mu": self.settings.mu,
            "perturbation": self.settings.perturbation.name if self.settings.perturbation else None,
            "push_impulse_Ns": [float(v) for v in self.push_impulse],
            "max_torque_Nm": float(np.abs(self.torque).max()) if self.torque.size else 0.0,
            "planned_distance_m": self.planned_distance, "distance_m": self.distance,
            "distance_ratio": self.distance_ratio, "max_base_error_m": float(self.base_error.max()),
            "final_base_error_m": float(self.base_error[-1]),
            "base_error_over_time": [[float(t), float(e)] for t, e in self.base_error_samples()], "max_joint_error_rad": self.max_joint_error,
            "touched_other": [b for b, _ in self.touched], "fell": self.fell, "fell_at_s": self.fell_at,
            "fell_reason": self.fell_reason, "verifies": self.verifies,
            "contact_agreement": self.contact_agreement,
            "contact_mismatches": [m.to_dict() for m in self.contact_mismatches],
        }


@dataclass(frozen=True)
class _Model:
    """A compiled MuJoCo model of one plan and the index maps into it (internal)."""

    model: object
    qpos_idx: np.ndarray               # traj q column -> qpos address (-1 when held / welded)
    dof_idx: np.ndarray                # traj q column -> dof address (-1 when held)
    body_ids: np.ndarray               # traj body -> MuJoCo body id
    sphere_ids: np.ndarray             # traj contact -> geom id
    floor_id: int
    limb_geoms: dict = field(default_factory=dict)   # geom id -> body name
    length: float = 1.0
    ground_ids: frozenset = frozenset()              # the floor and the terrain's geoms


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_rotate(qt, v):
    w, x, y, z = qt
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return R @ np.asarray(v, dtype=float)


def length_scale(traj: Trajectory, report: dict | None = None) -> float:
    """The plan's length scale L in m (report.json ``scales.length``, else the initial base height)."""
    L = ((report or {}).get("scales") or {}).get("length")
    if L is None or not L > 0:
        L = float(traj.base_pos[0, 2]) if traj.base_pos[0, 2] > 1e-3 else 1.0
    return float(L)


def build_model(morph: Morphology, traj: Trajectory, settings: ReplaySettings, length: float) -> _Model:
    """Compile the MuJoCo model of ``morph`` for replaying ``traj`` (see the module docstring), with the
    model error of ``settings.perturbation`` (masses, inertias, friction) if any."""
    mujoco = _mujoco()
    pert = settings.perturbation or Perturbation("none")
    spec = mujoco.MjSpec.from_string(urdf_string(morph))
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.timestep = settings.dt
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    bodies = {b.name: b for b in spec.bodies}
    # the URDF writer's visuals: replaced by our own collision capsules below
    for b in spec.bodies:
        for g in list(b.geoms):
            spec.delete(g)
    root = bodies[morph.base.name]
    S, H = mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE
    if traj.mode == "3d":
        base = [("base_x", S, [1, 0, 0]), ("base_y", S, [0, 1, 0]), ("base_z", S, [0, 0, 1]),
                ("base_yaw", H, [0, 0, 1]), ("base_pitch", H, [0, 1, 0]), ("base_roll", H, [1, 0, 0])]
    else:
        base = [("base_x", S, [1, 0, 0]), ("base_z", S, [0, 0, 1]), ("base_pitch", H, [0, 1, 0])]
    for name, typ, ax in base:
        root.add_joint(name=name, type=typ, axis=ax)
    # weld joints the plan held still, at their planned value
    jq0 = traj.joint_q()[0]
    for i, name in enumerate(traj.tau_names):
        if traj.joint_active[i]:
            continue
        j = spec.joint(name)
        if j is None:
            raise ReplayModelError(f"joint {name!r} of the plan is not in the character's URDF")
        child = j.parent
        ax = np.asarray(j.axis, dtype=float)
        ax = ax / np.linalg.norm(ax)
        v = float(jq0[i])
        if j.type == mujoco.mjtJoint.mjJNT_SLIDE:
            child.pos = np.asarray(child.pos) + _quat_rotate(np.asarray(child.quat), ax * v)
        else:
            dq = np.concatenate([[math.cos(v / 2)], math.sin(v / 2) * ax])
            child.quat = _quat_mul(np.asarray(child.quat, dtype=float), dq)
        spec.delete(j)
    # geoms: floor, contact spheres, limb capsules
    r = settings.sphere_radius * length
    fric = [settings.mu * pert.friction_scale, 0.005, 0.0001]
    solref = [settings.contact_timeconst, 1.0]
    ground = add_ground(spec, mujoco, traj.terrain_model(), r, fric, solref)   # the plan's terrain
    for c in morph.contacts:
        bodies[c.body].add_geom(name=f"contact:{c.name}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0],
                                pos=list(c.point), friction=fric, contype=1, conaffinity=0, solref=solref,
                                mass=0)
    limb_names = []
    cap_r = 0.5 * r
    count: dict[str, int] = {}
    for body, p, to_contact in morph.limb_segments():
        k = count[body] = count.get(body, -1) + 1
        L = float(np.linalg.norm(p))
        stop = L - (2.5 * r if to_contact else 0.0)
        if stop <= cap_r:
            continue
        end = p / L * stop
        g = bodies[body].add_geom(name=f"limb:{body}:{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                  size=[cap_r, 0, 0], fromto=[0, 0, 0, *end], contype=1, conaffinity=0,
                                  solref=solref, mass=0)
        limb_names.append((g.name, body))
    for b in spec.bodies:
        if b.name != "world" and pert.mass_scale != 1.0:
            b.mass = b.mass * pert.mass_scale
            b.inertia = np.asarray(b.inertia) * pert.mass_scale
            b.fullinertia = np.asarray(b.fullinertia) * pert.mass_scale   # NaN (unused) stays NaN
    model = spec.compile()
    mass = float(model.body_subtreemass[model.body(morph.base.name).id])
    want = morph.total_mass * pert.mass_scale
    if abs(mass - want) > 1e-6 * max(1.0, want):
        raise ReplayModelError(f"MuJoCo model weighs {mass:.6g} kg, the character {want:.6g} kg")
    # damping, springs and armature exactly as the planner's dynamics (armature: a drive's, 0 unless one is set)
    model.dof_armature[:] = 0.0
    model.dof_damping[:] = 0.0
    model.jnt_stiffness[:] = 0.0
    jmap = {j.name: j for j in morph.joints}
    qpos_idx, dof_idx = [], []
    for i, n in enumerate(traj.q_names):
        held = i >= traj.n_base and not traj.joint_active[i - traj.n_base]
        if held:
            qpos_idx.append(-1)
            dof_idx.append(-1)
            continue
        try:
            jid = model.joint(n).id
        except KeyError:
            raise ReplayModelError(f"coordinate {n!r} of the plan is not a joint of the MuJoCo model") from None
        qpos_idx.append(int(model.jnt_qposadr[jid]))
        dof_idx.append(int(model.jnt_dofadr[jid]))
        if n in jmap:
            model.dof_damping[model.jnt_dofadr[jid]] = jmap[n].damping
            model.dof_armature[model.jnt_dofadr[jid]] = jmap[n].armature
            model.jnt_stiffness[jid] = jmap[n].stiffness
            model.qpos_spring[model.jnt_qposadr[jid]] = jmap[n].spring_ref
    body_ids = np.array([model.body(n).id for n in traj.body_names], dtype=int)
    sphere_ids = np.array([model.geom(f"contact:{n}").id for n in traj.contact_names], dtype=int)
    limb = {model.geom(g).id: b for g, b in limb_names}
    return _Model(model, np.array(qpos_idx), np.array(dof_idx), body_ids, sphere_ids, model.geom("floor").id,
                  limb, length, frozenset(model.geom(g).id for g in ground))


def make_law(traj: Trajectory, mm: _Model, settings: ReplaySettings, L: float, gains: Gains | None = None,
             morph: Morphology | None = None):
    """The replay's control law (``sim_playback.control``) for ``settings.control`` (resolved: feedback
    when ``gains`` are given, else pd), with the perturbation's torque-limit scale as its saturation;
    ``wbc`` needs ``morph`` (its model of the character has the nominal masses)."""
    control = resolve_control(settings.control, gains)
    scale = settings.perturbation.effort_scale if settings.perturbation else 1.0
    kw = dict(effort_scale=scale, torque_scale=settings.torque_scale, clip=settings.clip_effort)
    if control == "feedback":
        return FeedbackLaw(gains, traj, mm.qpos_idx, mm.dof_idx, **kw)
    if control == "wbc":
        from sim_playback.wbc import ContactQP

        if morph is None:
            raise ControlModeError("control 'wbc' needs the character (its nominal model) as well as the plan")
        nominal = build_model(morph, traj, replace(settings, perturbation=None), L)
        return ContactQP(traj, mm, nominal, settings.mu, L, **kw)
    kp, kd = settings.gains(traj.mass, L) if control == "pd" else (0.0, 0.0)
    return JointPD(traj, mm.qpos_idx, mm.dof_idx, kp, kd, **kw)


def _node_qpos(mm: _Model, traj: Trajectory) -> np.ndarray:
    """(N+1, nq) MuJoCo qpos at the plan's nodes."""
    act = mm.qpos_idx >= 0
    out = np.tile(np.asarray(mm.model.qpos0, dtype=float), (len(traj.t), 1))
    out[:, mm.qpos_idx[act]] = traj.q[:, act]
    return out


def _forward(traj: Trajectory) -> np.ndarray:
    """(3,) unit horizontal direction of travel of the plan's base (+x when it does not move)."""
    d = np.asarray(traj.base_pos[-1] - traj.base_pos[0], dtype=float)
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def _reference(traj: Trajectory, t: float) -> tuple[int, np.ndarray, np.ndarray]:
    """Step index k with t_k <= t < t_k+1, q linear between nodes, and its slope (rad/s, m/s)."""
    k, s = interval(traj, t)
    q = traj.q[k] + s * (traj.q[k + 1] - traj.q[k])
    return k, q, (traj.q[k + 1] - traj.q[k]) / (traj.t[k + 1] - traj.t[k])


def _plan_base(traj: Trajectory, t: float) -> tuple[float, np.ndarray]:
    """Planned base height (m) and orientation (unit quaternion wxyz) at time ``t``, linear between nodes."""
    k, s = interval(traj, t)
    z = float(traj.base_pos[k, 2] + s * (traj.base_pos[k + 1, 2] - traj.base_pos[k, 2]))
    q0, q1 = traj.base_quat_wxyz[k], traj.base_quat_wxyz[k + 1]
    q1 = q1 if float(np.dot(q0, q1)) >= 0 else -q1
    qt = q0 + s * (q1 - q0)
    return z, qt / np.linalg.norm(qt)


def _angle_between(qa: np.ndarray, qb: np.ndarray) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(qa, qb)))))


PRESS_LOADED_BW = 0.05     # a contact the step loads with at least this (body weights) is pressed


def _normal_bw(traj: Trajectory) -> np.ndarray:
    """(N, nc) each step's planned normal force along the terrain's normal, body weights."""
    from planner.loads import normal_forces

    return normal_forces(traj) / (traj.mass * GRAVITY)


def pressed_contacts(traj: Trajectory, fn_bw: np.ndarray | None = None) -> np.ndarray:
    """(N, nc) bool: the contacts a replay starting at node k presses into the ground (its step k loads
    them with at least ``PRESS_LOADED_BW``); ``fn_bw`` the steps' normal forces if already computed."""
    if not len(traj.contact_names):
        return np.zeros((traj.n_intervals, 0), dtype=bool)
    return (_normal_bw(traj) if fn_bw is None else fn_bw) >= PRESS_LOADED_BW


def press_loaded_contacts(mujoco, model, data, mm: _Model, traj: Trajectory, loaded: np.ndarray, depth: float) -> None:
    """Move the active joints of ``data`` by the least change that sinks every contact marked in
    ``loaded`` (nc,) ``depth`` m into the ground along the terrain's normal and keeps the other contacts
    where they are (to first order); then ``mj_forward``. The base is not moved, so the plan's base
    state is exact."""
    if depth <= 0 or not loaded.any():
        return
    cols = [c for c in range(traj.n_base, len(traj.q_names)) if mm.dof_idx[c] >= 0]
    if not cols:
        return
    terrain = traj.terrain_model()
    P = data.geom_xpos[mm.sphere_ids]
    normals = np.tile([0.0, 0.0, 1.0], (len(P), 1)) if terrain.is_flat else \
        np.stack(terrain.frame(P[:, 0], P[:, 1], traj.mode)[0], axis=-1)
    jac = np.zeros((3, model.nv))
    A = np.zeros((len(P), len(cols)))
    for i, g in enumerate(mm.sphere_ids):
        mujoco.mj_jac(model, data, jac, None, P[i], int(model.geom_bodyid[g]))
        A[i] = normals[i] @ jac[:, mm.dof_idx[cols]]
    dq = np.linalg.lstsq(A, np.where(loaded, -depth, 0.0), rcond=None)[0]
    data.qpos[mm.qpos_idx[cols]] += dq
    mujoco.mj_forward(model, data)


UNSTABLE_TEXT = ("the simulation went unstable (MuJoCo found huge accelerations and reset the state; a smaller "
                 "--dt may hold, or the controller's torques are not physical)")


_RESET_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")


@functools.lru_cache(maxsize=None)
def _reset_ids(mujoco) -> tuple[int, ...]:
    """The indices of ``_RESET_WARNINGS`` in ``data.warning`` (looked up once: an enum lookup per step cost
    more than the step)."""
    return tuple(int(getattr(mujoco.mjtWarning, w)) for w in _RESET_WARNINGS)


def _warnings(mujoco, data) -> int:
    """MuJoCo's count of the warnings on which it resets the simulation."""
    return sum(int(data.warning[i].number) for i in _reset_ids(mujoco))


def step_once(mujoco, model, data) -> bool:
    """One ``mj_step``; True when MuJoCo reset the simulation in it (``_reset_by_mujoco``)."""
    t_before, warned = float(data.time), _warnings(mujoco, data)
    mujoco.mj_step(model, data)
    return _reset_by_mujoco(mujoco, data, t_before, warned, float(model.opt.timestep))


def quiet_warnings(fn):
    """Decorator: MuJoCo's warnings stay off stderr and out of a MUJOCO_LOG.TXT in the user's folder while
    ``fn`` runs; they are counted in ``data.warning`` and said by the replay's report. The handler is
    MuJoCo's process-wide one, set once per call (not per step) and put back as found."""
    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        mujoco = _mujoco()
        old = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(_ignore)
        try:
            return fn(*args, **kwargs)
        finally:
            mujoco.set_mju_user_warning(old)
    return wrapped


def _ignore(_msg) -> None:
    return None


def _other_warnings(mujoco, data) -> str:
    """MuJoCo's warnings of the replay other than those on which it resets (said as a fall), as '; MuJoCo
    warned: NAME x N, ...' (empty when none): ``quiet_warnings`` keeps them off stderr, so the report says them."""
    said = []
    for w in mujoco.mjtWarning.__members__.values():
        name = w.name
        if name in _RESET_WARNINGS or name == "mjNWARNING":
            continue
        n = int(data.warning[int(w)].number)
        if n:
            said.append(f"{name.removeprefix('mjWARN_')} x {n}")
    return f"; MuJoCo warned: {', '.join(said)}" if said else ""


def _reset_by_mujoco(mujoco, data, t_before: float, warned_before: int, dt: float) -> bool:
    """Whether the last step (from time ``t_before``, of ``dt`` s, with ``warned_before`` = _warnings
    before it) made MuJoCo reset the simulation: on NaN, Inf or huge positions, velocities or
    accelerations it zeroes the state and the clock (mj_resetData) and warns, so qpos stays finite and
    time restarts at 0; a replay that went on would record the start pose again (Solo12 at 1000 N m: base
    errors sampled at 'times' 0.00-0.03 s). A reset clears the counters before it counts itself, so a
    second one shows only in the clock, and one in the first step only in the counters."""
    return _warnings(mujoco, data) > warned_before or float(data.time) < t_before + 0.5 * dt


@quiet_warnings
def replay(traj: Trajectory, morph: Morphology, settings: ReplaySettings = ReplaySettings(), *,
           length: float | None = None, gains: Gains | None = None) -> ReplayReport:
    """Simulate ``traj`` in MuJoCo for its duration under ``settings`` (control, model error), with the
    plan's feedback law ``gains`` when given; see :class:`ReplayReport`."""
    import time

    mujoco = _mujoco()
    t_wall = time.perf_counter()
    L = length if length is not None else length_scale(traj)
    mm = build_model(morph, traj, settings, L)
    model = mm.model
    data = mujoco.MjData(model)
    act = mm.qpos_idx >= 0
    data.qpos[mm.qpos_idx[act]] = traj.q[0][act]
    data.qvel[mm.dof_idx[act]] = traj.qd[0][act]
    mujoco.mj_forward(model, data)
    err0 = np.abs(data.xpos[mm.body_ids] - traj.body_pos[0]).max()
    if err0 > 1e-6 * max(1.0, L):
        raise ReplayModelError(f"MuJoCo body origins differ from the plan's by {err0:.3g} m at t = 0: "
                               "the trajectory does not belong to this character")
    fn_plan = _normal_bw(traj) if len(traj.contact_names) else np.zeros((traj.n_intervals, 0))
    press_loaded_contacts(mujoco, model, data, mm, traj, pressed_contacts(traj, fn_plan)[0], settings.start_press)
    nb, nj = traj.n_base, len(traj.tau_names)
    ctl = make_law(traj, mm, settings, L, gains, morph)
    jcols, jq_adr, jv_adr = ctl.jcols, ctl.jq_adr, ctl.jv_adr
    kp, kd = (ctl.kp, ctl.kd) if isinstance(ctl, JointPD) else (0.0, 0.0)
    settings = replace(settings, control=ctl.name, dt=stable_dt(mujoco, model, _node_qpos(mm, traj), ctl, settings.dt))
    model.opt.timestep = settings.dt
    pert = settings.perturbation
    push_t0, push_t1 = pert.push_window(float(traj.t[-1])) if pert and pert.push_bw else (math.inf, math.inf)
    push_f = (pert.push_bw * traj.mass * GRAVITY * _forward(traj)) if pert else np.zeros(3)
    impulse = np.zeros(3)
    T = float(traj.t[-1])
    n_steps = int(math.ceil(T / settings.dt - 1e-9))
    every = max(1, int(round(1.0 / (settings.sample_rate * settings.dt))))
    ts, base, bodies, cpos, cfrc, jerr, torq = [], [], [], [], [], [], []
    touched: dict[str, float] = {}
    fell_at, fell_reason = None, ""
    band_z, band_a = settings.fall_height * L, settings.fall_angle
    c6 = np.zeros(6)
    sphere_of = {int(g): i for i, g in enumerate(mm.sphere_ids)}
    root_id = int(mm.body_ids[0])
    base_name = traj.body_names[0] if len(traj.body_names) else None

    def record():
        k, qr, _ = _reference(traj, data.time)
        ts.append(data.time)
        base.append(data.xpos[root_id].copy())
        bodies.append(data.xpos[mm.body_ids].copy())
        cp = data.geom_xpos[mm.sphere_ids].copy()
        cpos.append(cp)
        F = np.zeros((len(mm.sphere_ids), 3))
        for i in range(data.ncon):
            con = data.contact[i]
            for g, sign in ((con.geom2, 1.0), (con.geom1, -1.0)):
                if g in sphere_of:
                    mujoco.mj_contactForce(model, data, i, c6)
                    F[sphere_of[g]] += sign * (con.frame.reshape(3, 3).T @ c6[:3])
        cfrc.append(F)
        e = np.zeros(nj)
        e[jcols - nb] = data.qpos[jq_adr] - qr[jcols]
        jerr.append(e)
        u = np.zeros(nj)
        u[jcols - nb] = data.qfrc_applied[jv_adr]
        torq.append(u)

    record()
    ground = mm.ground_ids or frozenset((mm.floor_id,))
    for step in range(n_steps):
        ctl.apply(data)
        pushing = push_t0 <= data.time < push_t1
        data.xfrc_applied[root_id, :3] = push_f if pushing else 0.0
        if pushing:
            impulse += push_f * settings.dt
        t_before = float(data.time)
        if step_once(mujoco, model, data):   # state and clock zeroed: no more replay
            if fell_at is None:
                fell_at, fell_reason = t_before, UNSTABLE_TEXT
            break
        for i in range(data.ncon):
            con = data.contact[i]
            other = con.geom2 if con.geom1 in ground else con.geom1 if con.geom2 in ground else -1
            if other in mm.limb_geoms and mm.limb_geoms[other] not in touched:
                touched[mm.limb_geoms[other]] = float(data.time)
        if fell_at is None:
            z_plan, quat_plan = _plan_base(traj, data.time)
            dz = float(data.xpos[root_id][2] - z_plan)
            ang = _angle_between(quat_plan, data.xquat[root_id])
            if abs(dz) > band_z:
                fell_at, fell_reason = float(data.time), f"base height off the plan's by {dz:+.3f} m"
            elif ang > band_a:
                fell_at, fell_reason = float(data.time), f"base orientation off the plan's by {ang:.2f} rad"
            elif not np.all(np.isfinite(data.qpos)):
                fell_at, fell_reason = float(data.time), "simulation diverged"
            elif base_name in touched:
                fell_at, fell_reason = float(data.time), f"the base body '{base_name}' touched the ground"
        if (step + 1) % every == 0 or step == n_steps - 1:
            record()
        if not np.all(np.isfinite(data.qpos)):
            break
    ts_a = np.array(ts)
    plan_base = np.array([np.interp(ts_a, traj.t, traj.base_pos[:, i]) for i in range(3)]).T
    base_a = np.array(base)
    found, agree = _contact_match(traj, fn_plan, ts_a, np.array(cfrc), np.array(cpos), fell_at)
    return ReplayReport(
        control=ctl.name, settings=settings, kp=kp, kd=kd, control_detail=ctl.describe() + _other_warnings(mujoco, data),
        t=ts_a, base_pos=base_a,
        base_pos_plan=plan_base, body_pos=np.array(bodies), contact_pos=np.array(cpos),
        contact_force=np.array(cfrc), joint_error=np.array(jerr), torque=np.array(torq), push_impulse=impulse,
        **_distances(traj, base_a),
        touched=tuple(sorted(touched.items(), key=lambda kv: kv[1])), fell=fell_at is not None, fell_at=fell_at,
        fell_reason=fell_reason, wall_s=time.perf_counter() - t_wall, contact_mismatches=found,
        contact_agreement=agree)


def _distances(traj: Trajectory, base: np.ndarray) -> dict:
    """``planned_distance`` and ``distance`` of a replay: base x end minus start; for a plan that also
    moves sideways (a 3d goal point, more than 5% of its forward motion), the planned base's travel in
    the plane and the replay's progress along that direction (a replay that does not move sideways
    does not pass)."""
    d = traj.base_pos[-1, :2] - traj.base_pos[0, :2]
    r = base[-1, :2] - base[0, :2]
    n = float(np.hypot(*d))
    if traj.mode == "3d" and n > 1e-9 and abs(d[1]) > 0.05 * abs(d[0]):
        return {"planned_distance": n, "distance": float(r @ d) / n}
    return {"planned_distance": float(d[0]), "distance": float(r[0])}


def _contact_match(traj: Trajectory, fn_plan: np.ndarray, t: np.ndarray, force: np.ndarray, pos: np.ndarray,
                   until: float | None):
    """(mismatches, agreement) of a replay's contact forces ``force`` (M, nc, 3) N at positions ``pos``
    with the plan's normal forces ``fn_plan`` (N, nc) body weights (sim_playback.contact_match), both
    along the terrain's normal."""
    from planner.terrain import split_forces

    if not len(traj.contact_names) or len(t) < 2:
        return (), float("nan")
    fn_sim = split_forces(traj.terrain_model(), traj.mode, force, pos)[0] / (traj.mass * GRAVITY)
    fn_at = planned_at(t, traj.t, fn_plan)
    keep = t <= until if until is not None else np.ones(len(t), dtype=bool)
    return (mismatches(t, fn_sim, fn_at, traj.contact_names, until=until), agreement(fn_sim[keep], fn_at[keep]))


LOCAL_STEPS = 5            # each local replay lasts this many of the plan's own steps
LOCAL_BASE_TOL = 0.05      # median base-origin error at the end of a local replay, / L
LOCAL_JOINT_TOL = 0.03     # rad: median of each local replay's largest joint error


@dataclass(frozen=True, eq=False)
class LocalReport:
    """Short replays, each restarted from the plan's own state: does physics follow the plan locally?

    A running gait is open-loop unstable, so one long replay drifts off any plan, however exact; these
    segments separate that from the plan's own errors. Per segment (arrays of S): the base origin's
    distance from the plan after ``horizon`` s (/ L), its orientation error (rad) and the largest joint
    error (rad, or m for sliders) along the way.
    """

    horizon: float
    start: np.ndarray
    base_error: np.ndarray
    angle_error: np.ndarray
    joint_error: np.ndarray
    base_moved: np.ndarray             # how far the plan's base moved in each segment, / L
    control: str = "pd"                # the control of every segment

    @property
    def ok(self) -> bool:
        return bool(len(self.start) and np.median(self.base_error) <= LOCAL_BASE_TOL
                    and np.median(self.joint_error) <= LOCAL_JOINT_TOL)

    def summary(self) -> dict:
        def stats(a):
            return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "max": float(a.max())} \
                if len(a) else {}
        return {"control": self.control, "horizon_s": self.horizon, "segments": int(len(self.start)),
                "base_error_per_L": stats(self.base_error),
                "angle_error_rad": stats(self.angle_error), "joint_error": stats(self.joint_error),
                "base_moved_per_L": stats(self.base_moved), "ok": self.ok}


@quiet_warnings
def replay_local(traj: Trajectory, morph: Morphology, settings: ReplaySettings = ReplaySettings(), *,
                 length: float | None = None, horizon: float | None = None, every: int = 5,
                 gains: Gains | None = None) -> LocalReport:
    """Replays of ``horizon`` s (default: ``LOCAL_STEPS`` of the plan's median step, at most half the plan)
    started from the planned state at every ``every``-th node, under ``settings.control`` (feedback
    when ``gains`` are given, else pd, as :func:`replay`); a perturbation's push is not applied here."""
    mujoco = _mujoco()
    L = length if length is not None else length_scale(traj)
    mm = build_model(morph, traj, settings, L)
    model, data = mm.model, mujoco.MjData(mm.model)
    ctl = make_law(traj, mm, settings, L, gains, morph)
    act = mm.qpos_idx >= 0
    root = int(mm.body_ids[0])
    data.qpos[mm.qpos_idx[act]] = traj.q[0][act]
    mujoco.mj_forward(model, data)
    settings = replace(settings, control=ctl.name, dt=stable_dt(mujoco, model, _node_qpos(mm, traj), ctl, settings.dt))
    model.opt.timestep = settings.dt
    if horizon is None:
        horizon = min(LOCAL_STEPS * float(np.median(np.diff(traj.t))), 0.5 * float(traj.t[-1]))
    n = max(1, int(round(horizon / settings.dt)))
    loaded = pressed_contacts(traj)
    rows = []
    for k in range(0, traj.n_intervals, max(1, every)):
        t0 = float(traj.t[k])
        if t0 + horizon > traj.t[-1] + 1e-9:
            break
        mujoco.mj_resetData(model, data)
        ctl.reset()
        data.qpos[mm.qpos_idx[act]] = traj.q[k][act]
        data.qvel[mm.dof_idx[act]] = traj.qd[k][act]
        data.time = t0
        mujoco.mj_forward(model, data)
        press_loaded_contacts(mujoco, model, data, mm, traj, loaded[k], settings.start_press)
        e_joint = 0.0
        unstable = False
        for _ in range(n):
            ctl.apply(data)
            if step_once(mujoco, model, data):
                unstable = True
                break
            _, qr, _ = _reference(traj, data.time)
            if len(ctl.jcols):
                e_joint = max(e_joint, float(np.abs(data.qpos[ctl.jq_adr] - qr[ctl.jcols]).max()))
        if unstable or not np.all(np.isfinite(data.qpos)):
            rows.append((t0, np.inf, np.inf, np.inf, 0.0))
            continue
        pb = np.array([np.interp(data.time, traj.t, traj.base_pos[:, i]) for i in range(3)])
        _, quat = _plan_base(traj, data.time)
        rows.append((t0, float(np.linalg.norm(data.xpos[root] - pb)) / L, _angle_between(quat, data.xquat[root]),
                     e_joint, float(np.linalg.norm(pb - traj.base_pos[k])) / L))
    a = np.array(rows, dtype=float).reshape(-1, 5)
    return LocalReport(horizon=horizon, start=a[:, 0], base_error=a[:, 1], angle_error=a[:, 2],
                       joint_error=a[:, 3], base_moved=a[:, 4], control=ctl.name)


@dataclass(frozen=True, eq=False)
class Check:
    """One pass/fail line of a verification."""

    name: str          # "model" | "plan" | "residuals" | "steps" | "distance" | "fall" | "local" | "wbc" | "perturb:NAME"
    ok: bool
    detail: str
    gate: bool = True  # False: reported, but the verdict does not depend on it (a diagnostic)


@dataclass(frozen=True, eq=False)
class PerturbedReplay:
    """One robustness replay of a verification: the model error and what the replay did under it."""

    perturbation: Perturbation
    replay: ReplayReport

    def allowance(self, mass: float) -> float:
        """m the replay may run beyond 110% of the plan: a push's momentum carried, unopposed, from the
        push's end to the plan's (a push is about not falling, not about being undone)."""
        p, r = self.perturbation, self.replay
        if not p.push_bw:
            return 0.0
        T = float(r.t[-1]) if len(r.t) else 0.0
        _, end = p.push_window(T)
        return float(np.linalg.norm(r.push_impulse)) / mass * max(0.0, T - end)

    def check_for(self, mass: float) -> Check:
        r, p = self.replay, self.perturbation
        fall = "no fall" if not r.fell else f"fell at t = {r.fell_at:.3f} s: {r.fell_reason}"
        extra = self.allowance(mass)
        hi = VERIFY_DISTANCE_OVERSHOOT * abs(r.planned_distance) + extra
        lo = VERIFY_DISTANCE_FRACTION * abs(r.planned_distance)
        ok = (not r.fell) and (lo <= abs(r.distance) <= hi if abs(r.planned_distance) > 1e-9 else r.reaches)
        band = f", needs {lo:.3f}-{hi:.3f} m" + (" (the push's momentum may carry it further)" if extra else "")
        return Check(f"perturb:{p.name}", ok, f"{p.describe()}: covered {r.distance:.3f} m of "
                     f"{r.planned_distance:.3f} m ({100 * r.distance_ratio:.1f}%{band}), {fall}")


@dataclass(frozen=True, eq=False)
class VerifyReport:
    """Residuals recomputed from the arrays, a replay under each available control (the one named by
    ``control`` is checked), local replays and, if asked, the perturbed replays (under ``control``)."""

    residuals: dict                    # name -> value (planner.residuals.Residuals.to_dict())
    residuals_within: dict             # name -> bool, for the names that have a tolerance
    control: str                       # the checked control: "feedback" | "pd" | "open-loop"
    replays: dict                      # control -> ReplayReport, the checked one first
    local: LocalReport
    perturbed: tuple[PerturbedReplay, ...]
    checks: tuple[Check, ...]
    steps: object = None               # sim_playback.step_check's StepAccuracy: each step in MuJoCo's dynamics
    loops: int = 1                     # a cycle's replays ran this many periods on end

    @property
    def replay(self) -> ReplayReport:
        """The checked replay."""
        return self.replays[self.control]

    @property
    def pd(self) -> ReplayReport | None:
        return self.replays.get("pd")

    @property
    def open_loop(self) -> ReplayReport | None:
        return self.replays.get("open-loop")

    @property
    def verifies(self) -> bool:
        return all(c.ok for c in self.checks if c.gate)

    @property
    def locally_consistent(self) -> bool:
        """Residuals within tolerance and physics follows the plan over short restarted replays."""
        return all(c.ok for c in self.checks if c.name in ("residuals", "local"))

    @property
    def failed(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.checks if not c.ok and c.gate)

    def to_dict(self) -> dict:
        """Plain, strict-JSON data (non-finite floats as strings 'nan', 'inf', like report.json)."""
        d = {"verifies": self.verifies, "failed": list(self.failed), "control": self.control,
             "checks": [{"name": c.name, "ok": c.ok, "gate": c.gate, "detail": c.detail} for c in self.checks],
             "step_accuracy": self.steps.summary() if self.steps is not None else None,
             "residuals": self.residuals, "residuals_within_tolerance": self.residuals_within,
             "locally_consistent": self.locally_consistent, "replay": self.replay.summary(), "loops": self.loops}
        d |= {f"replay_{c.replace('-', '_')}": r.summary() for c, r in self.replays.items()}
        d["replay_local"] = self.local.summary()
        d["perturbed"] = bool(self.perturbed)
        by_name = {c.name: c for c in self.checks}
        d["perturbations"] = [{"name": p.perturbation.name, "description": p.perturbation.describe(),
                               "ok": by_name[f"perturb:{p.perturbation.name}"].ok,
                               "detail": by_name[f"perturb:{p.perturbation.name}"].detail,
                               "replay": p.replay.summary()} for p in self.perturbed]
        return _strict(d)


def _strict(o):
    if isinstance(o, dict):
        return {k: _strict(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_strict(v) for v in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else str(float(o))
    return o


def plan_settings(traj: Trajectory, report: dict | None, morph: Morphology) -> tuple[str, float]:
    """(integrator, mu) the plan was made with: report.json's settings, else the planner's defaults."""
    s = (report or {}).get("settings") or {}
    return str(s.get("integrator", "backward")), float(s.get("mu", morph.planning.mu))


def model_mismatch(traj: Trajectory, morph: Morphology) -> str:
    """Why ``traj`` was not planned for ``morph`` ('' when its joints, contacts and total mass are the
    character's): a plan checked against another model fails for reasons its figures do not show."""
    if tuple(traj.tau_names) != tuple(morph.joint_names):
        extra = sorted(set(traj.tau_names) ^ set(morph.joint_names))
        return (f"the plan's joints are not the character's ({', '.join(extra[:4])}"
                f"{', ...' if len(extra) > 4 else ''} in one only)" if extra else
                "the plan's joints are the character's in another order")
    names = tuple(c.name for c in morph.contacts)
    if tuple(traj.contact_names) != names:
        return (f"the plan has {len(traj.contact_names)} contacts ({', '.join(traj.contact_names)}), the character "
                f"{len(names)} ({', '.join(names) or 'none'})")
    return ""


def mass_mismatch(traj: Trajectory, morph: Morphology) -> str:
    """'' when the character's total mass is the plan's (to 1e-6), else a sentence saying it changed."""
    if abs(morph.total_mass - traj.mass) <= 1e-6 * max(traj.mass, 1e-9):
        return ""
    return (f"the character's total mass is {morph.total_mass:.4g} kg, the plan's {traj.mass:.4g} kg: the model "
            "changed since the plan (plan it again, or name its character with --character)")


def _infer_integrator(traj: Trajectory, dyn, mu: float, length: float) -> tuple[str, object]:
    """The transcription whose dynamics rows the arrays satisfy best, and its residuals: for a plan
    without report.json (which names it)."""
    from planner.residuals import compute_residuals
    from planner.transcription import TRANSCRIPTIONS

    best = None
    for name in TRANSCRIPTIONS:
        try:
            r = compute_residuals(traj, dyn, integrator=name, mu=mu, length=length)
        except ValueError:
            continue
        d = r.to_dict()
        key = max(float(d.get("max_dynamics_defect", np.inf)), float(d.get("max_integration_defect", 0.0)))
        if best is None or key < best[0]:
            best = (key, name, r)
    if best is None:
        raise ValueError("no transcription fits these arrays")
    return best[1], best[2]


def _finer_step_hint(steps, report: dict | None) -> str:
    """'; replan with --hm H --nodes N' when the steps miss their target and the plan's step is known."""
    from planner.step_accuracy import finer_step

    s = (report or {}).get("settings") or {}
    try:
        finer = finer_step(steps.median, steps.p90, float(s["hm"]), int(s["nodes"]))
    except (KeyError, TypeError, ValueError):
        return ""
    return "" if finer is None else f"; replan with a finer step: --hm {finer[0]:g} --nodes {finer[1]} (same horizon)"


def verify(traj: Trajectory, morph: Morphology, report: dict | None = None,
           settings: ReplaySettings | None = None, *, gains: Gains | None = None,
           perturb: bool | tuple[Perturbation, ...] = False, loops: int = 1) -> VerifyReport:
    """Residuals, a replay under every available control (feedback when ``gains`` are given, the
    contact-aware wbc, pd, open loop), local replays, and the checks a verified plan passes, all on
    ``settings.control`` (default: feedback with ``gains``, else pd). ``perturb``: also replay under each
    of ``PERTURBATIONS`` (or the given ones), each its own check. ``loops``: a straight cycle's replays
    run that many periods on end (``Trajectory.looped``, ``Gains.looped``), as a looping player runs it;
    residuals, steps and local replays are one period's.

    ``settings`` default to :class:`ReplaySettings` with the plan's friction coefficient.
    """
    from planner.dynamics import get_dynamics
    from planner.residuals import compute_residuals

    integrator, mu = plan_settings(traj, report, morph)
    wrong = model_mismatch(traj, morph)
    if wrong:
        raise ReplayModelError(f"character {morph.name} is not the model this plan was made for: {wrong}")
    s = settings if settings is not None else ReplaySettings(mu=mu)
    control = resolve_control(s.control, gains)
    s = replace(s, control=control)
    L = length_scale(traj, report)
    dyn = get_dynamics(morph, traj.mode)
    known = bool(((report or {}).get("settings") or {}).get("integrator"))
    try:
        if known:
            res = compute_residuals(traj, dyn, integrator=integrator, mu=mu, length=L)
        else:
            integrator, res = _infer_integrator(traj, dyn, mu, L)
    except ValueError as e:
        raise ReplayModelError(f"character {morph.name}: {e}") from None
    within = res.within_tolerance()
    modes = [control] + [c for c in ("feedback", "wbc", "pd", "open-loop")
                         if c != control and (c != "feedback" or gains is not None)]
    loops = loops if traj.task == "cycle" and not traj.turns else 1
    run, law = traj.looped(loops), (gains.looped(loops) if gains is not None else None)
    replays, not_run = {}, {}
    for c in modes:
        try:
            replays[c] = replay(run, morph, replace(s, control=c), length=L, gains=law)
        except Exception as e:          # the comparison's controller is a diagnostic: it may not stop verify
            if c != "wbc" or c == control:
                raise
            not_run[c] = f"{type(e).__name__}: {e}"
    main = replays[control]
    loc = replay_local(traj, morph, s, length=L, gains=gains)
    chosen = PERTURBATIONS if perturb is True else tuple(perturb or ())
    perturbed = tuple(PerturbedReplay(p, replay(run, morph, replace(s, perturbation=p), length=L, gains=law))
                      for p in chosen)
    bad = [k for k, ok in within.items() if not ok]
    from sim_playback.step_check import step_check

    steps = step_check(traj, morph, length=L)
    periods = (f" in {loops} periods" if loops > 1 else
               " in one period (--loops N replays N on end)" if traj.task == "cycle" and not traj.turns else "")
    heavier = mass_mismatch(traj, morph)
    checks = [Check("model", not heavier, heavier)] if heavier else []
    checks += [_plan_check(report, integrator)]
    held = _held_check(report)
    if held is not None:
        checks.append(held)
    checks += [
        Check("residuals", not bad, "all within tolerance" if not bad else
              "out of tolerance: " + ", ".join(f"{k} = {res.to_dict()[k]:.3g}" for k in bad)),
        Check("steps", steps.meets_target,
              f"each step integrated in MuJoCo's dynamics under its held torque and force: joint error "
              f"median {steps.median:.1e}, 90% {steps.p90:.1e}, worst {steps.worst:.1e} rad (needs median <= 1e-3, "
              "90% <= 1e-2)" + ("" if heavier else _finer_step_hint(steps, report))),
        Check("distance", main.reaches and not main.fell, f"{control} replay covered {main.distance:.3f} m of "
              f"{main.planned_distance:.3f} m{periods} ({100 * main.distance_ratio:.1f}%, needs "
              f"{100 * VERIFY_DISTANCE_FRACTION:.0f}-{100 * VERIFY_DISTANCE_OVERSHOOT:.0f}%"
              + (", with a fall)" if main.fell else ")")),
        Check("fall", not main.fell, f"{control} replay: " + ("no fall" if not main.fell else
                                                              f"fell at t = {main.fell_at:.3f} s: {main.fell_reason}")),
        Check("local", loc.ok, _local_detail(loc), gate=False),
    ]
    if "wbc" in not_run:
        checks.append(Check("wbc", False, f"contact-aware QP replay not run: {not_run['wbc']}", gate=False))
    elif control != "wbc":              # how a controller that feels its feet does (a diagnostic)
        w = replays["wbc"]
        checks.append(Check("wbc", w.reaches and not w.fell, "contact-aware QP replay (--control wbc): "
                            f"{100 * w.distance_ratio:.1f}% of the distance, "
                            + ("no fall" if not w.fell else f"fell at t = {w.fell_at:.3f} s: {w.fell_reason}"),
                            gate=False))
    checks += [p.check_for(traj.mass) for p in perturbed]
    return VerifyReport(residuals=res.to_dict(), residuals_within=within, control=control, replays=replays,
                        local=loc, perturbed=perturbed, checks=tuple(checks), steps=steps, loops=loops)


def _held_check(report: dict | None) -> Check | None:
    """The joints a sagittal plan held still, from report.json: the replays weld them, so only the plan's
    full 3D inverse dynamics says whether each can hold (a plan that needs more than a joint's limit to
    stay in its plane is not one the robot can follow). None when the plan held no joint."""
    held = (report or {}).get("held_joints") or {}
    joints = held.get("joints") or {}
    if not joints:
        return None
    over = [n for n, j in joints.items() if j.get("over_limit")]
    if not over:
        worst = max(joints.items(), key=lambda kv: kv[1].get("peak_abs_torque_Nm", 0.0))
        return Check("held", True, f"{len(joints)} joint(s) held out of the plane (welded in the replays), each within "
                     f"its limit by the plan's 3D inverse dynamics; largest {worst[0]} {worst[1]['peak_abs_torque_Nm']:.3g} N m")
    parts = []
    for n in over[:4]:
        j = joints[n]
        lim = j.get("effort_limit_Nm")
        parts.append(f"{n} {j['peak_abs_torque_Nm']:.3g}" + (f" of {lim:.3g}" if lim else " of 0, passive" if lim == 0 else ""))
    passive = any(joints[n].get("effort_limit_Nm") == 0 for n in over)
    fix = ("plan in 3d (--plane 3d), or drive the passive joint ([joints.NAME] passive = false and an effort in a "
           "character file)" if passive else "plan in 3d (--plane 3d), or give the joint its real limit")
    return Check("held", False, f"holding {', '.join(parts)}{' ...' if len(over) > 4 else ''} (N m) still needs more "
                 "than its limit, by the plan's 3D inverse dynamics (the replays weld held joints, so they cannot show "
                 f"it): {fix}")


def _plan_check(report: dict | None, integrator: str) -> Check:
    """The plan's own verdict from report.json: an interrupted or unconverged plan does not verify,
    whatever its replay does. Without a report the check is information only (its settings unknown)."""
    if not report:
        return Check("plan", False, f"no report.json beside the plan: its solve is unknown, its residuals checked as "
                     f"{integrator} (the transcription its arrays fit best), the drives' armature of a --servos plan "
                     "not applied", gate=False)
    if report.get("interrupted"):
        return Check("plan", False, f"the plan was interrupted ({report.get('status', '?')}): its arrays are an iterate")
    why = unconverged_reason(report) if report.get("converged") is False else ""
    if why:
        return Check("plan", False, f"the plan did not converge ({why})")
    return Check("plan", True, f"converged ({report.get('status', '?')})")


def _local_detail(loc: LocalReport) -> str:
    if not len(loc.start):
        return f"plan shorter than one {loc.horizon} s local replay"
    return (f"{len(loc.start)} {loc.control} replays of {loc.horizon:.3g} s ({LOCAL_STEPS} plan steps) from the "
            f"plan's own states: median base error "
            f"{np.median(loc.base_error):.3f} L (needs <= {LOCAL_BASE_TOL}), median joint error "
            f"{np.median(loc.joint_error):.3f} rad (needs <= {LOCAL_JOINT_TOL}); worst {loc.base_error.max():.3f} L")
