"""The Trajectory contract: what a plan hands to schedules, animation and replay.

Saved as ``trajectory.npz`` of plain arrays (read with ``allow_pickle=False``, strings as fixed-width
unicode arrays) plus ``report.json`` written beside it by the planner.

Arrays (N intervals, N+1 nodes; nq coordinates; nj joints; nc contacts; nb bodies):

- ``t`` (N+1,) node times in s from 0; steps are variable, not uniform.
- ``q_names`` (nq,), ``q`` (N+1, nq): floating-base coordinates first (``sagittal``: base_x, base_z,
  base_pitch; ``3d``: base_x, base_y, base_z, base_roll, base_pitch, base_yaw, ZYX Euler), then every
  joint of the URDF that moves, by URDF name. Joints held in sagittal mode stay in ``q`` at their value.
- ``qd`` (N+1, nq) rates of ``q`` (rad/s, m/s).
- ``base_pos`` (N+1, 3) m, ``base_quat_wxyz`` (N+1, 4): the base pose, for any consumer.
- ``tau_names`` (nj,) joint names (= the joint part of ``q_names``), ``tau`` (N, nj) N m, constant over
  each step. Held joints have tau 0 and ``joint_active`` False.
- ``joint_lower``, ``joint_upper`` (nj,) rad or m; ``joint_vel_max``, ``joint_effort_max`` (nj,); an effort
  limit of 0 marks a passive joint (no actuator: its tau is 0, it moves by the body's dynamics).
- ``contact_names`` (nc,), ``contact_pos`` (N+1, nc, 3) world m, ``contact_force`` (N, nc, 3) world N.
- ``body_names`` (nb,), ``body_parent`` (nb,) index of the parent body (-1 for the base),
  ``body_pos`` (N+1, nb, 3) world position of each body frame origin (= its joint origin), for drawing.
- ``character`` (), ``mode`` () ``sagittal|3d``, ``task`` () ``reach|cycle``, ``mass`` () kg.
- ``terrain`` () the ground the plan was made on, as the JSON of ``planner.terrain.Terrain``
  (``{"kind": "flat"}``; older files without it load as flat). Contact forces stay world forces.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

_STR_FIELDS = ("q_names", "tau_names", "contact_names", "body_names")
_SCALAR_STR = ("character", "mode", "task", "terrain")
FLAT_JSON = '{"kind": "flat"}'
OPTIONAL = {"terrain": FLAT_JSON}     # fields added after the first files were written: their default


def loop_nodes(N: int, loops: int) -> tuple[np.ndarray, np.ndarray]:
    """(node k, period r) of every node of ``loops`` periods of N intervals played on end: N nodes per
    period, then the last period's end node."""
    return np.append(np.tile(np.arange(N), loops), N), np.append(np.repeat(np.arange(loops), N), loops - 1)


class TrajectoryFileError(ValueError):
    """A trajectory file is missing, unreadable, or breaks the contract (the message says which)."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    t: np.ndarray
    q_names: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    base_pos: np.ndarray
    base_quat_wxyz: np.ndarray
    tau_names: tuple[str, ...]
    tau: np.ndarray
    joint_active: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    joint_vel_max: np.ndarray
    joint_effort_max: np.ndarray
    contact_names: tuple[str, ...]
    contact_pos: np.ndarray
    contact_force: np.ndarray
    body_names: tuple[str, ...]
    body_parent: np.ndarray
    body_pos: np.ndarray
    character: str
    mode: str
    task: str
    mass: float
    terrain: str = FLAT_JSON

    def terrain_model(self):
        """The plan's ground as a ``planner.terrain.Terrain``."""
        from planner.terrain import Terrain

        return Terrain.from_json(self.terrain)

    @property
    def n_intervals(self) -> int:
        return len(self.t) - 1

    @property
    def n_base(self) -> int:
        """Number of floating-base entries at the start of ``q``."""
        return len(self.q_names) - len(self.tau_names)

    @property
    def joint_passive(self) -> np.ndarray:
        """(nj,) bool: the passive joints (an effort limit of 0: no actuator), in ``tau_names`` order."""
        return np.asarray(self.joint_effort_max) == 0

    def joint_q(self) -> np.ndarray:
        """(N+1, nj) joint positions in ``tau_names`` order."""
        return self.q[:, self.n_base:]

    def joint_qd(self) -> np.ndarray:
        return self.qd[:, self.n_base:]

    @property
    def turns(self) -> bool:
        """A cycle whose yaw advances over its period (a turning cycle: its periods are rotated copies)."""
        names = list(self.q_names)
        return "base_yaw" in names and abs(self.q[-1, names.index("base_yaw")] - self.q[0, names.index("base_yaw")]) > 1e-6

    def looped(self, loops: int) -> "Trajectory":
        """A straight cycle played ``loops`` times on end: each period repeats the first moved on by its
        advance (q[N] - q[0]: the stride, and on a slope its climb), times, torques and forces repeated.
        A reach, or ``loops`` 1, is returned as it is; a turning cycle (its yaw advances) raises
        ValueError (its periods are rotated copies, not translated ones)."""
        if self.task != "cycle" or loops <= 1:
            return self
        if self.turns:
            raise ValueError("a turning cycle's periods are rotated copies: it is replayed one period")
        d = self.q[-1] - self.q[0]
        dp = self.base_pos[-1] - self.base_pos[0]
        T = float(self.t[-1] - self.t[0])
        k1, r1 = loop_nodes(self.n_intervals, loops)
        return replace(
            self, t=self.t[k1] + T * r1, q=self.q[k1] + r1[:, None] * d, qd=self.qd[k1],
            base_pos=self.base_pos[k1] + r1[:, None] * dp, base_quat_wxyz=self.base_quat_wxyz[k1],
            tau=np.tile(self.tau, (loops, 1)), contact_pos=self.contact_pos[k1] + r1[:, None, None] * dp,
            contact_force=np.tile(self.contact_force, (loops, 1, 1)),
            body_pos=self.body_pos[k1] + r1[:, None, None] * dp)

    def validate(self) -> None:
        if np.ndim(self.t) != 1:
            raise TrajectoryFileError(f"array 't' has shape {np.shape(self.t)}, expected one dimension (node times)")
        n1 = len(self.t)
        nq, nj, nc, nb = len(self.q_names), len(self.tau_names), len(self.contact_names), len(self.body_names)
        expect = {
            "q": (n1, nq), "qd": (n1, nq), "base_pos": (n1, 3), "base_quat_wxyz": (n1, 4),
            "tau": (n1 - 1, nj), "joint_active": (nj,), "joint_lower": (nj,), "joint_upper": (nj,),
            "joint_vel_max": (nj,), "joint_effort_max": (nj,), "contact_pos": (n1, nc, 3),
            "contact_force": (n1 - 1, nc, 3), "body_parent": (nb,), "body_pos": (n1, nb, 3),
        }
        if n1 < 2:
            raise TrajectoryFileError(f"t has {n1} nodes; a trajectory needs at least 2")
        for name, shape in expect.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise TrajectoryFileError(f"array '{name}' has shape {got}, expected {shape}")
        if tuple(self.q_names[nq - nj:]) != tuple(self.tau_names):
            raise TrajectoryFileError("the joint part of q_names differs from tau_names")
        if self.mode not in ("sagittal", "3d"):
            raise TrajectoryFileError(f"mode '{self.mode}' is not sagittal or 3d")
        if self.task not in ("reach", "cycle"):
            raise TrajectoryFileError(f"task '{self.task}' is not reach or cycle")
        if self.terrain != FLAT_JSON:
            from planner.errors import TerrainError

            try:
                self.terrain_model()
            except TerrainError as e:
                raise TrajectoryFileError(f"array 'terrain': {e}") from None
        parent = np.asarray(self.body_parent)
        if parent.size and (not np.issubdtype(parent.dtype, np.integer) or parent.min() < -1 or parent.max() >= nb
                            or np.any(parent >= np.arange(nb))):
            raise TrajectoryFileError("array 'body_parent' must hold -1 or the index of an earlier body")
        if np.any(np.diff(self.t) <= 0):
            raise TrajectoryFileError("node times 't' are not strictly increasing")
        for name in ("t", "q", "qd", "tau", "contact_pos", "contact_force"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise TrajectoryFileError(f"array '{name}' holds NaN or inf")

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (an .npz) atomically; returns the path."""
        self.validate()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in _STR_FIELDS:
                arrays[f.name] = np.array(list(v), dtype=np.str_)
            elif f.name in _SCALAR_STR:
                arrays[f.name] = np.array(str(v), dtype=np.str_)
            else:
                arrays[f.name] = np.asarray(v)
        tmp = path.with_name(path.name + ".part")
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        path = Path(path)
        if not path.is_file():
            raise TrajectoryFileError(f"{path}: no such trajectory file")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as e:  # zipfile, ValueError for object arrays, ...
            raise TrajectoryFileError(f"{path}: not a readable trajectory .npz: {npz_error_text(e)}") from None
        kw = {}
        for f in fields(cls):
            if f.name not in data and f.name in OPTIONAL:
                kw[f.name] = OPTIONAL[f.name]
                continue
            if f.name not in data:
                raise TrajectoryFileError(f"{path}: array '{f.name}' is missing")
            try:
                kw[f.name] = _convert(f.name, data[f.name])
            except (TypeError, ValueError) as e:
                raise TrajectoryFileError(f"{path}: array '{f.name}' has the wrong type ({e})") from None
        traj = cls(**kw)
        try:
            traj.validate()
        except TrajectoryFileError as e:
            raise TrajectoryFileError(f"{path}: {e}") from None
        return traj


def _convert(name: str, v: np.ndarray):
    """One stored array as the dataclass field wants it (raises TypeError/ValueError when it can't be)."""
    if name in _STR_FIELDS:
        if v.dtype.kind not in "US":
            raise TypeError(f"dtype {v.dtype} is not text")
        return tuple(str(s) for s in v.reshape(-1))
    if name in _SCALAR_STR:
        if v.dtype.kind not in "US" or v.shape != ():
            raise TypeError("not a text scalar")
        return str(v)
    if name == "mass":
        if v.shape != () or v.dtype.kind not in "fiu":
            raise TypeError("not a number")
        return float(v)
    if v.dtype.kind not in "biuf":
        raise TypeError(f"dtype {v.dtype} is not numeric")
    if name == "joint_active":
        return v.astype(bool)
    if name == "body_parent":
        return v.astype(int)
    return v.astype(float)



def npz_error_text(e: Exception) -> str:
    """Why ``np.load(..., allow_pickle=False)`` failed, for people (numpy's own advice to allow pickles is
    not passed on: pickles are never loaded)."""
    why = str(e) or type(e).__name__
    if "allow_pickle" in why:   # numpy's message for anything that is not an .npz/.npy, or holds objects
        why = "not an .npz archive of plain arrays (pickled objects are never loaded)"
    return why


def unconverged_reason(report: dict) -> str:
    """'' when report.json says the plan converged, else why not: interrupted, the residuals over
    tolerance, or the solver's status."""
    if report.get("interrupted"):
        return f"interrupted ({report.get('status', '?')})"
    if report.get("converged", False):
        return ""
    bad = [k for k, ok in (report.get("within_tolerance") or {}).items() if not ok]
    return f"residuals over tolerance: {', '.join(bad)}" if bad else f"solver: {report.get('status', 'unknown')}"


def load_report(traj_path: str | Path) -> dict:
    """The ``report.json`` beside a trajectory file, or {} when there is none."""
    p = Path(traj_path).with_name("report.json")
    if not p.is_file():
        return {}
    try:
        rep = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise TrajectoryFileError(f"{p}: not a readable report ({e})") from None
    if not isinstance(rep, dict):
        raise TrajectoryFileError(f"{p}: not a report (a JSON object was expected)")
    return rep
