"""A plan as an animated skeleton: one bone per body, resampled at a uniform frame rate.

What the glTF and BVH writers share. Frames are resampled from the plan's variable-step nodes by
interpolating the generalised coordinates (joint angles, base position and attitude) linearly in
time, never the positions; each frame's body frames then come from the planner's own forward
kinematics (:class:`planner.dynamics.Dynamics` ``body_pos`` / ``body_rot``), so every bone head is
exactly a body frame origin of a pose the plan passes through.

Frame times:

- a reach: frame f at f / fps, the last at or just after the plan's end, holding its final pose;
- a cycle (``task == "cycle"``; the planner makes the last node equal the first moved forward, or
  turned and moved along an arc for a turning cycle):
  ``n = round(T fps)`` frames per period T, so the frame time is T / n (within half a frame per
  period of 1 / fps) and the period closes on a whole frame: frame n of loop k is frame 0 of loop
  k + 1, the loop is seamless and ``loops`` periods are ``loops n + 1`` frames with the base's
  move per period (its advance, and a turning cycle's turn) accumulated.

File axes: glTF and BVH are Y-up. :data:`Y_UP` takes the plan's world (x forward, y left, z up) to
file axes (x, z, -y): Blender's default importers of both formats (glTF: +Y up, +Z toward -Y; BVH:
``axis_up='Y'``, ``axis_forward='-Z'``) undo exactly this, so they give back the plan's world positions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.dynamics import GRAVITY, Dynamics
from planner.loads import normal_forces
from planner.trajectory import Trajectory
from sim_playback.animate import infer_contact_body
from sim_playback.errors import ExportError, OutputFormatError

# plan world (x fwd, y left, z up) -> Y-up file axes (x, z, -y); a proper rotation (det +1)
Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

LOADED_SHARE = 0.02       # a contact is loaded while its normal force exceeds this share of the weight
MAX_FRAMES = 200_000


@dataclass(frozen=True, eq=False)
class SkeletonPose:
    """Frames of a plan's skeleton in the plan's world frame (m, z up).

    ``world_rot`` (F, nb, 3, 3) and ``world_pos`` (F, nb, 3): each body frame; ``local_rot`` and
    ``local_pos``: each body frame in its parent's (the base's: in the world). ``q`` (F, nq) the
    coordinates of each frame in ``q_names`` order (a cycle's base x, y and yaw carried over the loops).
    ``contact_body`` (nc,) the body each contact point sits on, ``contact_local`` (nc, 3) the point in
    that body's frame. ``height`` m: the vertical extent of bodies and contacts at frame 0.
    ``events``: contact touch-downs and lift-offs over the frames, each ``(time s, contact, kind)``.
    ``loop_gap``: how far a cycle's last node is from its first (0 for a reach): the jump at each loop.
    """

    names: tuple[str, ...]
    parent: np.ndarray
    t: np.ndarray
    frame_time: float
    fps: float
    loops: int
    cycle: bool
    q_names: tuple[str, ...]
    q: np.ndarray
    world_rot: np.ndarray
    world_pos: np.ndarray
    local_rot: np.ndarray
    local_pos: np.ndarray
    contact_names: tuple[str, ...]
    contact_body: np.ndarray
    contact_local: np.ndarray
    height: float
    events: tuple[tuple[float, str, str], ...]
    loaded_at_start: tuple[str, ...]
    loop_gap: float = 0.0          # a cycle: largest |q(T) - q(0)| over the coordinates the loop does not
                                   # carry (all but base x, y and yaw), rad or m

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def children(self, b: int) -> list[int]:
        return [c for c in range(len(self.names)) if self.parent[c] == b]


def frame_grid(traj: Trajectory, fps: float, loops: int = 1) -> tuple[np.ndarray, np.ndarray, float]:
    """(frame times s (F,), plan times s (F,), frame time s). A reach's frame f is at f / fps, the last
    at or after its end T showing the pose at T. The plan time of a cycle's frame is its time within its
    period; frame ``loops n`` is the last node of the last period."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 10_000):
        raise OutputFormatError(f"--fps {fps!r}: must be a number above 0 and at most 10000")
    if not (isinstance(loops, int) and 1 <= loops <= 10_000):
        raise ExportError(f"--loops {loops!r}: must be a whole number from 1 to 10000")
    T = float(traj.t[-1])
    if traj.task != "cycle":
        if loops != 1:
            raise ExportError(f"--loops {loops}: only a cycle loops (task 'cycle'); this plan is a {traj.task}")
        # frame f at f / fps, and the last frame at or after the plan's end holding its final pose (the
        # frames stopped up to a frame short of it: --fps 1 on a 0.46 s reach gave one still frame)
        n = int(math.ceil(T * fps - 1e-9))
        if n + 1 > MAX_FRAMES:
            raise ExportError(f"--fps {fps:g}: {n + 1} frames, more than {MAX_FRAMES}")
        times = np.arange(n + 1) / fps
        return times, np.minimum(times, T), (1.0 / fps)
    n = max(1, int(round(T * fps)))
    if loops * n + 1 > MAX_FRAMES:
        raise ExportError(f"--loops {loops} at --fps {fps:g}: {loops * n + 1} frames, more than {MAX_FRAMES}")
    dt = T / n
    k = np.arange(loops * n + 1)
    loop = np.minimum(k // n, loops - 1)
    return k * dt, (k - loop * n) * dt, dt


def _tile_loops(traj: Trajectory, q: np.ndarray, loop: np.ndarray) -> tuple[np.ndarray, float]:
    """A cycle's frames ``q`` (F, nq; coordinates within the period) carried into loop ``loop`` (F,) by
    the planar move from its first node to its last: base x and y (3d) advance, base_yaw (3d) turns,
    base z climbs on a slope, every other coordinate repeats. The move is the rigid motion G(p) = Rz(a) (p - p0) + pN about the
    vertical (a = yaw_N - yaw_0; a straight cycle: a = 0, x advances), so loop l is G applied l times:
    a turning cycle (``--turn-rate``) walks its circle. Returns (q, gap), ``gap`` the largest
    |q(T) - G(q(0))| over the coordinates G does not carry (z off a slope, roll, pitch, joints), rad or m."""
    names = list(traj.q_names)
    ix = names.index("base_x")
    iy = names.index("base_y") if "base_y" in names else None
    iw = names.index("base_yaw") if "base_yaw" in names else None
    iz = names.index("base_z") if traj.terrain_model().kind == "slope" else None   # a cycle up a slope climbs
    carried = [i for i in (ix, iy, iw, iz) if i is not None]
    gap = float(np.delete(np.abs(traj.q[-1] - traj.q[0]), carried).max(initial=0.0))
    q = q.copy()
    p0 = np.array([traj.q[0, ix], traj.q[0, iy] if iy is not None else 0.0])
    pN = np.array([traj.q[-1, ix], traj.q[-1, iy] if iy is not None else 0.0])
    a = float(traj.q[-1, iw] - traj.q[0, iw]) if iw is not None else 0.0
    c, s_ = math.cos(a), math.sin(a)
    Ra = np.array([[c, -s_], [s_, c]])
    # G^l(p) = Rz(l a) p + t_l, t_0 = 0, t_{l+1} = Ra t_l + (pN - Ra p0)
    L = int(loop.max(initial=0)) + 1
    t = np.zeros((L, 2))
    for l in range(1, L):
        t[l] = Ra @ t[l - 1] + (pN - Ra @ p0)
    ang = loop * a
    xy = np.column_stack([q[:, ix], q[:, iy] if iy is not None else np.zeros(len(q))])
    ca_, sa = np.cos(ang), np.sin(ang)
    moved = np.column_stack([ca_ * xy[:, 0] - sa * xy[:, 1], sa * xy[:, 0] + ca_ * xy[:, 1]]) + t[loop]
    q[:, ix] = moved[:, 0]
    if iy is not None:
        q[:, iy] = moved[:, 1]
    if iw is not None:
        q[:, iw] += ang
    if iz is not None:
        q[:, iz] += loop * float(traj.q[-1, iz] - traj.q[0, iz])
    return q, gap


def _interp_q(traj: Trajectory, plan_t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(plan_t, traj.t, traj.q[:, i]) for i in range(traj.q.shape[1])])


def _fk(dyn: Dynamics, traj: Trajectory, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(world_rot (F, nb, 3, 3), world_pos (F, nb, 3)) of ``q`` (F, nq in the trajectory's order)."""
    names = list(traj.q_names)
    try:
        cols = [names.index(n) for n in dyn.layout.q_names]
    except ValueError as e:
        raise ExportError(f"the character's coordinates {dyn.layout.q_names} are not all in the plan ({e})") from None
    Q = q[:, cols].T                                         # (nq_layout, F)
    F, nb = q.shape[0], len(dyn.body_names)
    P = np.array(dyn.body_pos.map(F)(Q)).reshape(3, F, nb).transpose(1, 2, 0)
    R = np.array(dyn.body_rot.map(F)(Q)).reshape(3, F, nb, 3).transpose(1, 2, 0, 3)
    return R, P


def _contact_events(traj: Trajectory, times: np.ndarray, loops: int) -> tuple[tuple, tuple]:
    """Touch-downs and lift-offs from the normal forces (held over each step), at node times, over the
    loops; a cycle's stance that spans the period's end carries on into the next loop without events."""
    weight = traj.mass * GRAVITY
    loaded = normal_forces(traj) > LOADED_SHARE * weight                  # (N, nc), along the terrain's normal
    T = float(traj.t[-1])
    events = []
    for c, name in enumerate(traj.contact_names):
        for k in range(loops):
            for i in range(traj.n_intervals):
                prev = loaded[i - 1, c] if i > 0 else (loaded[-1, c] if (k > 0) else loaded[i, c])
                if loaded[i, c] != prev:
                    events.append((float(k * T + traj.t[i]), name, "touchdown" if loaded[i, c] else "liftoff"))
    end = float(times[-1]) + 1e-9
    events = sorted((e for e in events if e[0] <= end), key=lambda e: (e[0], e[1]))
    start = tuple(n for c, n in enumerate(traj.contact_names) if loaded[0, c])
    return tuple(events), start


def skeleton_pose(traj: Trajectory, dyn: Dynamics, fps: float = 30.0, loops: int = 1,
                  tol: float = 1e-6) -> SkeletonPose:
    """The plan's skeleton at ``fps`` frames per second (``loops`` periods of a cycle).

    ``dyn`` is the character's dynamics in the plan's mode; it must reproduce the plan's body positions
    at the nodes within ``tol`` m (else :class:`ExportError` names the body: the plan belongs to another
    character)."""
    if tuple(dyn.body_names) != tuple(traj.body_names):
        mine, theirs = list(dyn.body_names), list(traj.body_names)
        what = next((f"plan body '{b}' is not the character's" for b in theirs if b not in mine),
                    f"the character has {len(mine)} bodies, the plan {len(theirs)} (or another order)")
        raise ExportError(f"{what}: the plan was made for another character (give --character)")
    R_nodes, P_nodes = _fk(dyn, traj, traj.q)
    err = np.linalg.norm(P_nodes - traj.body_pos, axis=2)
    if err.max() > tol * max(1.0, float(np.abs(traj.body_pos).max())):
        k, b = np.unravel_index(int(np.argmax(err)), err.shape)
        raise ExportError(f"body '{traj.body_names[b]}' is {err[k, b]:.3g} m from the plan's position at t = "
                          f"{traj.t[k]:.3f} s: the plan was made for another character (give --character)")
    times, plan_t, dt = frame_grid(traj, fps, loops)
    q = _interp_q(traj, plan_t)
    gap = 0.0
    if traj.task == "cycle":
        n = int(round((len(times) - 1) / loops))
        q, gap = _tile_loops(traj, q, np.minimum(np.arange(len(times)) // n, loops - 1))
    R, P = _fk(dyn, traj, q)
    parent = np.asarray(traj.body_parent, dtype=int)
    Rl, Pl = R.copy(), P.copy()
    for b, p in enumerate(parent):
        if p >= 0:
            RpT = np.swapaxes(R[:, p], 1, 2)
            Rl[:, b] = RpT @ R[:, b]
            Pl[:, b] = np.einsum("fij,fj->fi", RpT, P[:, b] - P[:, p])
    cb = infer_contact_body(traj)
    nc = len(traj.contact_names)
    cl = np.array([R_nodes[0, cb[c]].T @ (traj.contact_pos[0, c] - P_nodes[0, cb[c]]) for c in range(nc)]).reshape(nc, 3)
    z = np.concatenate([P[0, :, 2], traj.contact_pos[0, :, 2]])
    events, start = _contact_events(traj, times, loops)
    return SkeletonPose(names=tuple(traj.body_names), parent=parent, t=times, frame_time=dt, fps=float(fps),
                        loops=loops, cycle=traj.task == "cycle", q_names=tuple(traj.q_names), q=q, world_rot=R,
                        world_pos=P, local_rot=Rl, local_pos=Pl, contact_names=tuple(traj.contact_names),
                        contact_body=np.asarray(cb, dtype=int), contact_local=cl,
                        height=float(np.ptp(z)), events=events, loaded_at_start=start, loop_gap=gap)


def moving_translation(pose: SkeletonPose, tol: float = 1e-9) -> np.ndarray:
    """(nb,) bool: bodies whose offset from their parent changes (sliding joints); the base always."""
    spread = np.ptp(pose.local_pos, axis=0).max(axis=1)
    out = spread > tol
    out[pose.parent < 0] = True
    return out


def to_y_up_rot(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) in plan axes as the same rotations in Y-up file axes."""
    return Y_UP @ R @ Y_UP.T


def to_y_up(v: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) in plan axes in Y-up file axes."""
    return np.asarray(v) @ Y_UP.T
