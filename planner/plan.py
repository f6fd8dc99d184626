"""plan(): Morphology + PlanSettings -> Trajectory + report, with coarse-to-fine and honest results."""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from planner.dynamics import GRAVITY, Dynamics, base_position, base_rotation, get_dynamics, quat_wxyz
from planner.errors import ImpossibleTaskError, PlannerError, WarmStartError
from planner.gains import Gains
from planner.guess import default_guess, fill_extra, gait_guess, resample, settle_contacts
from planner.ipopt import StopOnSignal, solve
from planner.nlp import (NLP, build_nlp, characteristic_length, initial_pose, min_duration, nominal_band, nominal_grf,
                         reach_length)
from planner.residuals import TOLERANCES, compute_residuals
from planner.settings import PlanSettings
from planner.step_accuracy import finer_step, nominal_step
from planner.terrain import frame_components, world_forces
from planner.trajectory import Trajectory
from urdf_io.morphology import Morphology

SLOPE_FOOT_EDGES = 10     # a cycle on a slope starts with every contact this many edge roundings past its foot


@dataclass(frozen=True)
class PlanResult:
    trajectory: Trajectory
    report: dict
    converged: bool
    interrupted: bool
    status: str
    out_dir: Path | None
    gains: Gains | None = None         # the plan's feedback law (None when interrupted)


def _log(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def precheck(m: Morphology, dyn: Dynamics, s: PlanSettings, nlp: NLP) -> None:
    """Refuse tasks that no solver could do, with a reason."""
    if s.mode == "3d" and m.planar_root:
        raise ImpossibleTaskError(f"{m.name}'s model file moves its root only in x, z and pitch (a planar root): "
                                  "it has no 3d motion to plan; plan it in the sagittal plane (--plane sagittal)")
    if not m.contacts:
        raise ImpossibleTaskError(f"{m.name} has no contact points: it cannot push on the ground (write a character "
                                  "file NAME.toml beside the URDF with [[contacts]] link = ... point = [x, y, z])")
    # can any contact reach the ground? sample poses within the joint limits at the lowest base height
    rng = np.random.default_rng(0)
    lo, hi = nlp.vars.view(nlp.lbw, "q")[1], nlp.vars.view(nlp.ubw, "q")[1]
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    samples = rng.uniform(lo, hi, size=(400, len(lo)))
    samples[:, dyn.layout.q_names.index("base_z")] = lo[dyn.layout.q_names.index("base_z")]
    zmin = np.full(len(m.contacts), np.inf)
    for q in samples:
        zmin = np.minimum(zmin, s.terrain.gap(np.array(dyn.contact_pos(q))))
    if np.all(zmin > 0):
        raise ImpossibleTaskError(f"no contact point of {m.name} can reach the ground within the joint limits and "
                                  f"the height band (lowest reachable {zmin.min():.3f} m)")
    if s.task == "reach":
        zb = s.terrain.gap(np.array(dyn.clearance_points(nlp.q_init)))
        if zb.min() < -1e-6:
            i = int(np.argmin(zb))
            what = "the base's centre of mass" if i == 0 else f"the joint of body '{m.body_names[i]}'"
            raise ImpossibleTaskError(f"at the initial pose {what} is {-zb.min():.3f} m below the ground (the base "
                                      "is lowered until the lowest contact touches it): change [initial] joints "
                                      "or add a contact there")
    P0 = np.array(dyn.contact_pos(nlp.q_init))        # (3, nc) the contacts at the start pose
    if s.terrain.kind in ("heightmap", "stairs"):
        _check_ground_under(s, P0, base_position(nlp.q_init, dyn.layout)[:2])
    if s.task == "cycle" and s.terrain.kind == "slope":
        # a cycle repeats only where the ground does: on the incline, clear of the slope's rounded foot
        xc = P0[0]
        need = s.terrain.x0 + SLOPE_FOOT_EDGES * s.terrain.edge
        if xc.min() < need:
            fix = math.floor((xc.min() - SLOPE_FOOT_EDGES * s.terrain.edge - 0.1) * 10) / 10
            raise ImpossibleTaskError(
                f"a cycle on {s.terrain.describe()} walks on the incline, but at the start pose a contact is at "
                f"x = {xc.min():.3f} m, behind the slope's foot (it must be at least {need:.3f} m): put the foot "
                f"behind the character, e.g. --terrain slope:{s.terrain.angle_deg:g},{fix:g}")
    T_max = s.nodes * s.hm * s.h_max
    T_min = min_duration(s, nlp.scales.length)
    if T_min > T_max * (1 + 1e-9):
        v = reach_length(s) / T_min
        raise ImpossibleTaskError(
            f"{reach_length(s):g} m at a Froude number of at most {s.max_froude:g} (a mean speed of at most "
            f"{v:.2f} m/s for this body's length scale of {nlp.scales.length:.3f} m) takes at least {T_min:.2f} s, "
            f"and {s.nodes} nodes of at most {s.hm * s.h_max:g} s give {T_max:.2f} s: use --nodes "
            f"{nodes_for_duration(s, T_min)} or more, or a higher --max-froude")
    if s.task == "reach":
        what = (f"--to {s.goal[0]:g},{s.goal[1]:g} ({reach_length(s):g} m away)" if s.goal is not None
                else f"--distance {s.distance} m")
        v_needed = reach_length(s) / T_max
        if v_needed > 50.0:
            raise ImpossibleTaskError(f"{what} in at most {T_max:.2f} s needs {v_needed:.0f} m/s")
        # friction bound: the ground can accelerate the centre of mass by at most mu g
        if s.distance > 0.5 * s.mu * 9.81 * T_max**2 * 1.0 + 1e-9:
            raise ImpossibleTaskError(f"{what} is beyond what friction mu={s.mu} allows in "
                                      f"{T_max:.2f} s ({0.5 * s.mu * 9.81 * T_max**2:.2f} m)")


def _check_ground_under(s: PlanSettings, P0: np.ndarray, base0: np.ndarray) -> None:
    """Refuse a reach whose feet (``P0``: (3, nc) at the start pose, the base over ``base0``, m) start or
    end off a height map (the planner holds the border height outside it, MuJoCo has no ground there:
    the replay falls into a pit; the end is the start's footprint turned about the base by ``--heading``
    where one is given, and moved to the goal), or start on a stair's rounded edge (no replay stands
    there)."""
    t = s.terrain
    if t.kind == "heightmap":
        xs, ys = t.grid_axes()
        if s.goal is not None:
            end_base = np.asarray(s.goal, dtype=float)
        else:
            end_base = base0 + ((s.distance, 0.0) if s.task == "reach" else (0.0, 0.0))
        yaw = s.heading if (s.task == "reach" and s.heading is not None) else 0.0
        c, si = math.cos(yaw), math.sin(yaw)
        rx, ry = P0[0] - base0[0], P0[1] - base0[1]
        end_x, end_y = end_base[0] + c * rx - si * ry, end_base[1] + si * rx + c * ry
        end_remedy = ", plan a shorter distance or another heading" if yaw else ", or plan a shorter distance"
        for when, x, y, remedy in (("start", P0[0], P0[1], ""), ("end", end_x, end_y, end_remedy)):
            if x.min() < xs[0] or x.max() > xs[-1] or y.min() < ys[0] or y.max() > ys[-1]:
                raise ImpossibleTaskError(
                    f"the height map {t.source or ''} covers x {xs[0]:.3f} to {xs[-1]:.3f} m and y {ys[0]:.3f} to "
                    f"{ys[-1]:.3f} m, but at the {when} the feet are at x {x.min():.3f} to {x.max():.3f} m, y "
                    f"{y.min():.3f} to {y.max():.3f} m: off the map, where the replay has no ground; move the map "
                    f"(its x0 and y0), give a larger one{remedy}")
    elif t.kind == "stairs":
        edges = t.x0 + t.run * np.arange(t.steps)
        gap = np.abs(P0[0][:, None] - edges[None, :])
        if gap.min() < 2 * t.edge:
            c, i = np.unravel_index(int(np.argmin(gap)), gap.shape)
            raise ImpossibleTaskError(
                f"at the start pose a contact stands at x = {P0[0][c]:.3f} m, on the rounded edge of stair {i + 1} "
                f"(x = {edges[i]:.3f} m) of {t.describe()}: no replay stands there; move the stairs' x0 (e.g. "
                f"{math.ceil((P0[0].max() + 0.05) * 100) / 100:g}, in front of the feet)")


def trajectory_from_values(m: Morphology, nlp: NLP, vals: dict, task: str) -> Trajectory:
    dyn, s = nlp.dyn, nlp.settings
    lay = dyn.layout
    N = len(vals["h"])
    t = np.concatenate([[0.0], np.cumsum(vals["h"] * s.hm)])
    names = lay.q_names[:lay.n_base] + m.joint_names
    q0j = dict(zip(m.joint_names, m.q0_joints()))
    q = np.zeros((N + 1, len(names)))
    qd = np.zeros_like(q)
    q[:, :lay.n_base], qd[:, :lay.n_base] = vals["q"][:, :lay.n_base], vals["qd"][:, :lay.n_base]
    active = np.array([n in lay.joint_names for n in m.joint_names])
    tau = np.zeros((N, m.n_joints))
    for i, n in enumerate(m.joint_names):
        if n in lay.joint_names:
            k = lay.joint_names.index(n)
            q[:, lay.n_base + i] = vals["q"][:, lay.n_base + k]
            qd[:, lay.n_base + i] = vals["qd"][:, lay.n_base + k]
            tau[:, i] = vals["u"][:, k] * nlp.scales.tau_max[k]
        else:
            q[:, lay.n_base + i] = q0j[n]
    nc = len(m.contacts)
    mg = nlp.scales.mg
    ft = np.einsum("kcd,de->kce", vals["beta"], nlp.dirs)  # N x nc x 2
    P = np.stack([np.array(dyn.contact_pos(vals["q"][k])).T for k in range(N + 1)]) if nc else np.zeros((N + 1, 0, 3))
    F = world_forces(s.terrain, s.mode, vals["fn"] * mg, ft * mg, P[1:])   # in the terrain's frame at node k+1
    B = np.stack([np.array(dyn.body_pos(vals["q"][k])).T for k in range(N + 1)])
    base_pos = np.stack([base_position(vals["q"][k], lay) for k in range(N + 1)])
    base_quat = np.stack([quat_wxyz(base_rotation(vals["q"][k], lay)) for k in range(N + 1)])
    jm = {j.name: j for j in m.joints}
    return Trajectory(
        t=t, q_names=tuple(names), q=q, qd=qd, base_pos=base_pos, base_quat_wxyz=base_quat,
        tau_names=m.joint_names, tau=tau, joint_active=active,
        joint_lower=np.array([jm[n].lower for n in m.joint_names]),
        joint_upper=np.array([jm[n].upper for n in m.joint_names]),
        joint_vel_max=np.array([jm[n].velocity for n in m.joint_names]),
        joint_effort_max=np.array([jm[n].effort for n in m.joint_names]),
        contact_names=tuple(c.name for c in m.contacts), contact_pos=P, contact_force=F,
        body_names=m.body_names, body_parent=np.array(m.parent_index()), body_pos=B,
        character=m.source or m.name, mode=s.mode, task=task, mass=m.total_mass, terrain=s.terrain.to_json())


def values_from_trajectory(traj: Trajectory, nlp: NLP) -> dict:
    """Decision-variable values of an earlier plan (any node count), for a warm start."""
    dyn, s = nlp.dyn, nlp.settings
    lay = dyn.layout
    names = list(traj.q_names)
    tq, tqd = traj.q, traj.qd
    if traj.mode != s.mode:
        if not (traj.mode == "sagittal" and s.mode == "3d"):
            raise WarmStartError(f"the warm-start plan is in {traj.mode} mode, this plan is {s.mode} (a 3d plan "
                                 "can start from a sagittal one, not the other way)")
        # a sagittal plan is a 3d one that stays in its plane: no sideways motion, roll or yaw; its held
        # joints (the out-of-plane ones) are in the file at their held values
        extra = [n for n in lay.q_names[:lay.n_base] if n not in names]
        names += extra
        tq = np.hstack([tq, np.zeros((len(tq), len(extra)))])
        tqd = np.hstack([tqd, np.zeros((len(tqd), len(extra)))])
    missing = [n for n in lay.q_names if n not in names]
    if missing:
        raise WarmStartError(f"the warm-start plan lacks coordinates {', '.join(missing)} of this character")
    if tuple(traj.contact_names) != dyn.contact_names:
        raise WarmStartError(f"the warm-start plan's contacts {traj.contact_names} differ from {dyn.contact_names}")
    cols = [names.index(n) for n in lay.q_names]
    N = traj.n_intervals
    mg = nlp.scales.mg
    q, qd = tq[:, cols], tqd[:, cols]
    u = np.stack([traj.tau[:, list(traj.tau_names).index(n)] / nlp.scales.tau_max[k]
                  for k, n in enumerate(lay.joint_names)], axis=1) if lay.nj else np.zeros((N, 0))
    fn_w, ft_w = frame_components(s.terrain, s.mode, traj.contact_force, traj.contact_pos[1:])   # flat: F_z, F_xy
    fn = np.maximum(fn_w, 0) / mg
    dirs = nlp.dirs
    K = len(dirs)
    nc = len(traj.contact_names)
    beta = np.zeros((N, nc, K))
    gamma = np.zeros((N, nc))
    for k in range(N):
        v = np.array(dyn.contact_vel(q[k + 1], qd[k + 1])).T if nc else np.zeros((0, 3))
        for c in range(nc):
            f = ft_w[k, c] / mg
            proj = dirs @ f
            d = int(np.argmax(proj))
            beta[k, c, d] = max(proj[d], 0.0)
            gamma[k, c] = max(0.0, float(np.max(-(dirs @ v[c, :2]))))
    h = np.clip(np.diff(traj.t) / s.hm, float(nlp.vars.view(nlp.lbw, "h").min()), float(nlp.vars.view(nlp.ubw, "h").max()))
    return fill_extra({"q": q, "qd": qd, "u": np.clip(u, -1, 1), "fn": fn, "beta": beta, "gamma": gamma, "h": h,
                       "eps": np.array([0.01])}, nlp)


TIGHTEN = 0.5      # the fine stage's eps must end below this share of the complementarity tolerance ...
TIGHTEN_TOL = 0.01  # ... else it goes on at this share of its IPOPT tol, for at most
TIGHTEN_MAX_ITER = 400  # iterations (the canine's 8 m sprint crept from eps 1.7e-3 to 8e-4 in 730)
TIGHTEN_LAST = 0.9  # the last resort stops at this share of the tolerance (rows hold to 1e-7 of eps)
TIGHTEN_MORE = 1    # a tighten stage at its limit goes on from its last iterate this many times more, when
TIGHTEN_PROGRESS = 0.5  # its eps fell to at most this share of where it started
CAP_STEP = 5.0      # a capped stage bounds eps this many times lower than the last, down to the cap
CAP_MAX_ITER = 300  # a capped stage that has not held its level by then is taken to fail
ENERGY_MAX_ITER = 400  # the energy stage's budget: it converged in 105-317 on the four characters' plans, and
                       # the Finger Runner's 8 m ran 772 to a failed restoration (bench/NOTES.md, nineteenth session)


def _eps(nlp: NLP, x: np.ndarray) -> float:
    """The relaxation eps of the packed variables ``x``, body-weight metres."""
    return float(x[nlp.vars.slice("eps")][0])


def _resettled(nlp: NLP, **settings) -> NLP:
    """``nlp`` with some settings changed (tolerances, iteration limits) and the same rows: its
    derived constraint functions are reused, not rebuilt."""
    out = replace(nlp, settings=nlp.settings.with_(**settings))
    out.__dict__["_constraint_functions"] = nlp._constraint_functions
    return out


def solve_capped(nlp: NLP, x: np.ndarray, lam, cap: float, *, log_path: Path, stop=None, deadline=None,
                 quiet: bool = False, early: bool = True, accept=None):
    """Re-solve ``nlp`` from ``x`` with the relaxation eps bounded above by ``cap`` (body-weight
    metres), the objective unchanged, warm-started from ``x`` and its multipliers ``lam`` (lam_x,
    lam_g): every complementarity product is then held at the cap, and the solve only has to restore
    feasibility there. ``early``: stop at the first iterate with every row within
    ``constr_viol_tol`` (as ``stop_at_tolerance`` does), or with ``accept`` (x -> bool) at the first
    whose rows are near it and that ``accept`` passes (as the tighten stage does); at most CAP_MAX_ITER
    iterations."""
    lbw, ubw = nlp.lbw.copy(), nlp.ubw.copy()
    sl = nlp.vars.slice("eps")
    ubw[sl] = cap
    lbw[sl] = np.minimum(lbw[sl], cap)
    x0 = x.copy()
    x0[sl] = np.minimum(x0[sl], cap)
    capped = _resettled(nlp, max_iter=min(nlp.settings.max_iter, CAP_MAX_ITER))
    return solve(capped, x0, lbw=lbw, ubw=ubw, log_path=log_path, label="cap", mu_init=1e-6, stop=stop,
                 deadline=deadline, quiet=quiet, eps_target=cap if early else None, lam=lam, accept=accept)


def _guess(nlp: NLP, m: Morphology) -> dict:
    return gait_guess(nlp, m) if nlp.settings.guess == "gait" else default_guess(nlp)


def _coarse_settings(s: PlanSettings) -> PlanSettings | None:
    if s.coarse_factor <= 1 or s.nodes < 4 * s.coarse_factor:
        return None
    n = max(4, s.nodes // s.coarse_factor)
    n -= n % 2 if s.symmetric else 0       # a symmetric cycle's halves: an even count
    return s.with_(nodes=n, hm=s.hm * s.nodes / n, tol=s.coarse_tol, constr_viol_tol=s.coarse_constr_viol_tol,
                   mumps_pivot_order=7, integrator=s.coarse_integrator or s.integrator)


def effort_energy(traj: Trajectory) -> float:
    """sum tau^2 h over the plan, N^2 m^2 s (the second-stage objective, unscaled)."""
    return float(((traj.tau ** 2).sum(axis=1) * np.diff(traj.t)).sum())


def cost_of_transport(traj: Trajectory) -> float:
    dt = np.diff(traj.t)
    power = np.abs(traj.tau * traj.joint_qd()[1:]).sum(axis=1)
    dist = abs(traj.base_pos[-1, 0] - traj.base_pos[0, 0])
    return float((power * dt).sum() / (traj.mass * 9.81 * dist)) if dist > 1e-6 else math.inf


# reaches from rest at a higher Froude number have fallen in MuJoCo under their law (0.9-1.9), most at
# 0.6 and below have replayed (4 characters, 1-8 m; bench/NOTES.md, eleventh session)
REPLAYED_FROUDE = 0.8


def froude_number(traj: Trajectory, length: float) -> float:
    """The plan's mean horizontal speed squared over g L: how fast it moves for its size."""
    d = np.asarray(traj.base_pos[-1, :2] - traj.base_pos[0, :2], dtype=float)
    v = float(np.linalg.norm(d)) / float(traj.t[-1]) if traj.t[-1] > 0 else 0.0
    return v * v / (GRAVITY * length) if length > 0 else math.inf


FROUDE_NODE_MARGIN = 1.1   # nodes for a speed limit: its shortest horizon x this, so the steps keep a band


def nodes_for_duration(s: PlanSettings, duration: float) -> int:
    """Nodes of at most hm x h_max seconds that span ``duration`` s with FROUDE_NODE_MARGIN to spare."""
    return int(math.ceil(duration * FROUDE_NODE_MARGIN / (s.hm * s.h_max)))


def body_length(m: Morphology, mode: str = PlanSettings.mode, terrain=None) -> float:
    """``m``'s length scale, m: its base height above the lowest contact at the initial pose (on ``terrain``)."""
    dyn = get_dynamics(m, mode)
    pose = initial_pose(m, dyn) if terrain is None else initial_pose(m, dyn, terrain)
    return characteristic_length(m, dyn, pose)


def body_step(m: Morphology, mode: str = PlanSettings.mode, terrain=None) -> float:
    """The nominal step (s) for ``m`` when its character file gives none: ``nominal_step`` of its length
    scale (``body_length``), 20 ms from 0.4 m up."""
    return nominal_step(body_length(m, mode, terrain))


def body_band(m: Morphology, mode: str = PlanSettings.mode, terrain=None) -> float:
    """The base height band (m) for ``m`` when its character file gives none: ``nominal_band`` of its
    length scale (``body_length``), 0.4 m from a 0.8 m length scale up."""
    return nominal_band(body_length(m, mode, terrain))


def body_grf(m: Morphology) -> float:
    """The peak normal force per contact (body weights) for ``m`` when its character file gives none:
    ``nominal_grf`` of the number of bodies its contacts sit on (a foot's heel and toe are one limb)."""
    return nominal_grf(len({c.body for c in m.contacts}))


def reach_nodes(m: Morphology, s: PlanSettings) -> int:
    """The nodes a reach needs to keep within its ``max_froude``: ``s.nodes``, or more where the limit's
    shortest horizon is longer than they span."""
    if s.task != "reach" or s.max_froude is None:
        return s.nodes
    T_min = min_duration(s, body_length(m, s.mode, s.terrain))
    return s.nodes if T_min <= s.nodes * s.hm * s.h_max else max(s.nodes, nodes_for_duration(s, T_min))


INTERRUPTED_DIR = "interrupted"     # where an interrupted re-plan's iterate goes, beside the plan it did not replace
SOLVER_LOGS = "solver*.log"


def plan(m: Morphology, s: PlanSettings, out_dir: str | Path | None = None, *,
         warm_start: Trajectory | None = None, quiet: bool = False, stop: threading.Event | None = None,
         _seed_only: bool = False) -> PlanResult:
    """Plan a gait. Writes ``trajectory.npz``, ``report.json``, ``gains.npz`` and the solver logs to ``out_dir``.
    (``_seed_only``: the solve stages alone, for a seed: no physics report, law or files.) ``stop``: an
    event that Ctrl-C and SIGTERM set, installed by a caller from its own start (`gaitforge plan` before it
    loads the model: a KeyboardInterrupt raised inside CasADi can be lost); set, the solve stops.

    A folder that already holds a plan keeps it until this one ends: the run writes into a hidden
    folder inside it, whose files then replace the old plan's (stale logs and law removed); if the run
    is interrupted, its iterate goes to ``out_dir/interrupted/`` instead and the old plan stays whole."""
    final = Path(out_dir) if out_dir is not None else None
    if final is None or _seed_only or not (final / "trajectory.npz").is_file():
        return _plan(m, s, final, warm_start=warm_start, quiet=quiet, stop=stop, _seed_only=_seed_only)
    import tempfile

    for stale in final.glob(STAGING + "*"):      # a run killed outright (SIGKILL) left its staging behind
        shutil.rmtree(stale, ignore_errors=True)
    staging = Path(tempfile.mkdtemp(prefix=STAGING, dir=final))
    try:
        r = _plan(m, s, staging, warm_start=warm_start, quiet=quiet, stop=stop, _seed_only=_seed_only)
        if r.interrupted:
            dest = _interrupted_dir(final)
            staging.replace(dest)
            mask = os.umask(0)
            os.umask(mask)
            dest.chmod(0o777 & ~mask)        # mkdtemp's folder is private (0700); the iterate is the user's
            _log(f"  the plan already in {final} is kept; the interrupted iterate is in {dest}", quiet)
            return replace(r, out_dir=dest)
        replace_plan_files(staging, final)
        return replace(r, out_dir=final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


STAGING = ".planning-"


def _interrupted_dir(final: Path) -> Path:
    """``final/interrupted`` (an earlier interrupted iterate there is replaced), or a dated name beside it
    when that path holds anything else."""
    dest = final / INTERRUPTED_DIR
    ours = dest.is_dir() and all(f.is_file() and (f.name in PLAN_FILES or f.match(SOLVER_LOGS)) for f in dest.iterdir())
    if ours:
        shutil.rmtree(dest, ignore_errors=True)
    if dest.exists():
        dest = final / f"{INTERRUPTED_DIR}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    return dest


def replace_plan_files(src: Path, final: Path) -> None:
    """Move a finished plan's files from ``src`` into ``final``, removing the law and solver logs of an
    earlier plan there that this one did not write (they must not pass for this plan's)."""
    for old in [*final.glob(SOLVER_LOGS), final / "gains.npz"]:
        if old.is_file() and not (src / old.name).exists():
            old.unlink()
    for f in src.iterdir():
        if not f.is_file():
            continue
        try:
            f.replace(final / f.name)
        except OSError:                 # another file system: a copy beside the target, then a rename
            shutil.copyfile(f, final / (f.name + ".part"))
            (final / (f.name + ".part")).replace(final / f.name)


def write_report(out: Path, report: dict) -> None:
    """``out/report.json``, atomically (strict JSON: non-finite floats as strings)."""
    tmp = out / "report.json.part"
    tmp.write_text(json.dumps(_strict_json(report), indent=2, default=_json_default, allow_nan=False))
    tmp.replace(out / "report.json")


def _plan(m: Morphology, s: PlanSettings, out: Path | None, *, warm_start: Trajectory | None, quiet: bool,
          stop: threading.Event | None, _seed_only: bool) -> PlanResult:
    s = s.validate()
    with StopOnSignal(stop) as stop:  # from the start: a signal while the NLPs are built stops the first solve
        return _planned(m, s, out, warm_start=warm_start, quiet=quiet, _seed_only=_seed_only, stop=stop)


def _planned(m: Morphology, s: PlanSettings, out: Path | None, *, warm_start: Trajectory | None, quiet: bool,
             _seed_only: bool, stop) -> PlanResult:
    import tempfile

    t_all = time.monotonic()
    t0 = time.perf_counter()
    dyn = get_dynamics(m, s.mode)
    t_dyn = time.perf_counter() - t0
    _log(f"{m.name}: {s.mode}, {dyn.layout.nq} coordinates, {len(m.contacts)} contacts; dynamics "
         f"{'loaded' if dyn.from_cache else 'built'} in {t_dyn * 1e3:.0f} ms", quiet)
    _log(f"  contact rules: {contact_rules_text(s)}", quiet)
    t0 = time.perf_counter()
    # a plan from its own coarse stage builds that stage's NLP first and the fine one after its solve: the
    # first iterate then waits for one NLP, not two (the Giraffe's 0.63 s to its first iterate; issue 13)
    cs = _coarse_settings(s) if (warm_start is None and not sagittal_seed_applies(s)
                                 and not edge_seed_applies(s)) else None
    coarse = build_nlp(m, dyn, cs) if cs is not None else None
    fine = build_nlp(m, dyn, s) if coarse is None else None
    t_nlp = time.perf_counter() - t0
    precheck(m, dyn, s, fine if fine is not None else coarse)   # what it reads does not depend on the nodes
    if out is not None:        # only once the task is possible: a refused plan leaves no empty folder
        out.mkdir(parents=True, exist_ok=True)
    logdir = out if out is not None else Path(tempfile.mkdtemp(prefix="gaitforge-"))
    stages = []
    deadline = None if s.max_time is None else time.monotonic() + s.max_time
    interrupted = False
    seed, seeded = None, None
    if warm_start is None and sagittal_seed_applies(s):
        seed = _sagittal_seed(m, s, deadline, quiet, stop)
        seeded = ("sagittal", "3d stage: on from the sagittal plan, lifted into 3d", "3d from its own coarse stage")
    elif warm_start is None and edge_seed_applies(s):
        seed = _edge_free_seed(m, s, deadline, quiet, stop)
        seeded = ("edge-free", "edge stage: on from the edge-free plan, limbs and feet now clear the stair edges",
                  "planning with the edges from the seed")
    if seed is not None:
        name, on, fallback = seeded
        stages += [dict(st, stage=f"{name} " + st["stage"]) for st in seed.report["stages"]]
        if seed.interrupted:     # stopped there: the seed's iterate (a sagittal one lifted into 3d) is the result
            vals = values_from_trajectory(seed.trajectory, fine)
            traj = trajectory_from_values(m, fine, vals, s.task)
            return _finish(m, s, fine, dyn, traj, vals, stages, out, f"{seed.status} (in the {name} stage)",
                           False, True, t_dyn, t_nlp, t_all, _seed_only)
        if seed.converged:
            warm_start = seed.trajectory
            _log(f"  {on}", quiet)
        else:
            _log(f"  {name} stage: IPOPT did not succeed ({seed.status}); {fallback}", quiet)
    if warm_start is not None:
        old = values_from_trajectory(warm_start, fine)
        h_new = resample(old, s.nodes)["h"]
        vals = settle_contacts(resample(old, s.nodes, qd_scale=float(warm_start.t[-1]) / float(h_new.sum() * s.hm)),
                               fine)
        x0 = fine.vars.pack(vals)
        mu_init = 1e-4
    else:
        if coarse is None and (cs := _coarse_settings(s)) is not None:   # a seed that failed: from scratch
            coarse = build_nlp(m, dyn, cs)
        if coarse is not None:
            x0c = coarse.vars.pack(_guess(coarse, m))
            _log(f"  coarse stage: {cs.nodes} nodes of {cs.hm:.3g} s, {coarse.vars.n} variables, "
                 f"{coarse.ng} constraints", quiet)
            oc = solve(coarse, x0c, log_path=logdir / "solver_coarse.log", label="coarse", stop=stop,
                       deadline=deadline, quiet=quiet)
            stages.append(_stage("coarse", cs.nodes, oc, t_all))
            _log(f"  coarse stage: {oc.status} after {oc.iterations} iterations, {oc.wall:.1f} s (set-up {oc.t_setup:.2f} s)",
                 quiet)
            if oc.halted:
                interrupted = True
                vals_c = coarse.vars.unpack(oc.x)
                traj = trajectory_from_values(m, coarse, vals_c, s.task)
                return _finish(m, s, coarse, dyn, traj, vals_c, stages, out, oc.status, False, True,
                               t_dyn, t_nlp, t_all, _seed_only)
            if fine is None:
                t0 = time.perf_counter()
                fine = build_nlp(m, dyn, s)
                t_nlp += time.perf_counter() - t0
            vals = settle_contacts(resample(coarse.vars.unpack(oc.x), s.nodes), fine)
            mu_init = 1e-4
        else:
            vals = _guess(fine, m)
            mu_init = None
        x0 = fine.vars.pack(vals)
    _log(f"  fine stage: {s.nodes} nodes of {s.hm:.3g} s, {fine.vars.n} variables, {fine.ng} constraints",
         quiet)
    x0 = np.clip(x0, fine.lbw, fine.ubw)
    eps_cap = TIGHTEN * TOLERANCES["max_complementarity"]
    if s.solver == "fatrop":
        from planner.fatrop import solve_fatrop

        _log("  fine stage: FATROP (stage-wise Riccati interior point; not interruptible until it stops)", quiet)
        of = solve_fatrop(fine, x0, mu_init=mu_init, max_iter=min(s.max_iter, 1000), quiet=not s.verbose)
    else:
        of = solve(fine, x0, log_path=logdir / "solver.log", label="fine", mu_init=mu_init, stop=stop,
                   deadline=deadline, quiet=quiet, eps_target=eps_cap if s.stop_at_tolerance else None)
    stages.append(_stage("fine", s.nodes, of, t_all))
    _log(f"  fine stage: {of.status} after {of.iterations} iterations, {of.wall:.1f} s (set-up {of.t_setup:.2f} s)", quiet)
    status, success, x = of.status, of.success, of.x
    lam, interrupted = of.lam, of.halted
    # a seed needs no tighter eps than IPOPT's own stop gives it (the Finger Runner's sagittal sprint
    # spent 358 tighten iterations for nothing a 3d solve would keep)
    if (success and not interrupted and not _seed_only and _eps(fine, x) > eps_cap
            and _tighten_needed(s, fine, dyn, m, x, quiet)):
        # IPOPT's tol can be met while eps still sits above the complementarity tolerance (the
        # larger collocation NLPs stop at 1.2e-4 to 2e-3, still decreasing): go on from there with
        # a tighter tol, to the first iterate within 0.9 of the tolerance
        eps1 = _eps(fine, x)
        _log(f"  tighten stage: eps {eps1:.2e} is above {eps_cap:.1e}; going on at tol {s.tol * TIGHTEN_TOL:.0e}",
             quiet)
        tight = _resettled(fine, tol=s.tol * TIGHTEN_TOL, max_iter=min(s.max_iter, TIGHTEN_MAX_ITER))
        xt, lt = x, None
        for round_ in range(1 + TIGHTEN_MORE):
            ot = solve(tight, xt, log_path=logdir / f"solver_tighten{round_ or ''}.log", label="tighten",
                       mu_init=1e-6, stop=stop, deadline=deadline, quiet=quiet, lam=lt,
                       eps_target=TIGHTEN_LAST * TOLERANCES["max_complementarity"],
                       accept=lambda xi: _passes_check(s, fine, dyn, m, xi))
            stages.append(_stage("tighten", s.nodes, ot, t_all, stage1_eps=_eps(fine, xt)))
            _log(f"  tighten stage: {ot.status} after {ot.iterations} iterations, {ot.wall:.1f} s, eps "
                 f"{_eps(fine, ot.x):.2e}", quiet)
            if (ot.success or ot.halted or ot.status != "Maximum_Iterations_Exceeded"
                    or _eps(fine, ot.x) > TIGHTEN_PROGRESS * _eps(fine, xt)):
                break
            # at its limit but still on its way (HyQ's 8 m: 3.05e-4 to 1.07e-4 in 400 iterations, 10%
            # in its last 60, where a cap stage from the fine result then crawled): on from its last
            # iterate with its multipliers
            _log(f"  tighten stage: eps fell from {_eps(fine, xt):.2e} to {_eps(fine, ot.x):.2e}; going on "
                 "from there", quiet)
            xt, lt = ot.x, ot.lam
        interrupted = ot.halted
        if ot.success or interrupted:
            x, status, lam = ot.x, ot.status if interrupted else status, ot.lam
        else:
            status = f"{status} (tighten stage: {ot.status}; the fine stage's result kept)"
        level = _eps(fine, x)
        reached = level <= TIGHTEN_LAST * TOLERANCES["max_complementarity"]
        while not reached and not interrupted and lam is not None and level > eps_cap:
            # the last resort, where the weighted eps crept for the tighten stage's 400 iterations
            # too, or it converged above the tolerance: re-solve the last result with eps bounded
            # (a Scholtes relaxation at fixed levels, each CAP_STEP lower, warm-started with the
            # multipliers; the Giraffe's cycle with --no-slide --land-first: 1.5e-4 to 4.7e-5 in
            # 167 iterations, where the tighten stage had stopped at its limit; bench/NOTES.md)
            level = max(eps_cap, level / CAP_STEP)
            eps1 = _eps(fine, x)
            _log(f"  cap stage: eps {eps1:.2e}; re-solving with eps bounded at {level:.1e}", quiet)
            # stopping at the first iterate that passes the report's check, as the tighten stage does
            # (consistent with it; on HyQ's 8 m, where it was meant to help, the cap stage's rows stayed
            # 2e-4 off for all 300 iterations and it never applied; bench/NOTES.md, twenty-second session)
            oc = solve_capped(fine, x, lam, level, log_path=logdir / f"solver_cap{len(stages)}.log", stop=stop,
                              deadline=deadline, quiet=quiet, early=s.stop_at_tolerance,
                              accept=lambda xi: _passes_check(s, fine, dyn, m, xi))
            stages.append(_stage("cap", s.nodes, oc, t_all, stage1_eps=eps1, cap=level))
            _log(f"  cap stage: {oc.status} after {oc.iterations} iterations, {oc.wall:.1f} s, eps "
                 f"{_eps(fine, oc.x):.2e}", quiet)
            interrupted = oc.halted
            if oc.success or interrupted:
                x, lam = oc.x, oc.lam
                status = oc.status if interrupted else f"{of.status} (after the cap stage at eps {level:.1e})"
            if not oc.success:
                break
            level = min(level, _eps(fine, x))
            if level <= TOLERANCES["max_complementarity"] and _passes_check(s, fine, dyn, m, x):
                break      # converged as the report defines it: a lower level would buy nothing
    if s.energy_stage and success and not interrupted and _eps(fine, x) > TOLERANCES["max_complementarity"]:
        # the stage holds eps at most where it is and has no reason to lower it: the plan stays over
        # tolerance, and the stage would spend up to its 400 iterations on a plan that cannot converge
        # (creature21's 8 m ended its cap stage at eps 0.13, bench/NOTES.md, twenty-first session)
        _log(f"  energy stage: skipped (eps {_eps(fine, x):.2e} is over the complementarity tolerance, which "
             "the stage would not bring down)", quiet)
    elif s.energy_stage and success and not interrupted:
        vals1 = fine.vars.unpack(x)
        traj1 = trajectory_from_values(m, fine, vals1, s.task)
        stage1_energy = effort_energy(traj1)
        lbw, ubw = fine.lbw.copy(), fine.ubw.copy()
        ubw[fine.vars.slice("eps")] = max(vals1["eps"][0], 1e-9)
        lbw[fine.vars.slice("eps")] = 0.0
        f2 = fine.energy_expr / (fine.scales.mg * fine.scales.length) ** 2
        # warm-started from the last stage's multipliers at a small barrier: from the same point IPOPT
        # then needs fewer iterations and stops at lower effort than from a cold start at mu 1e-4
        # (Finger Runner cycle 192 against 234 iterations, cost of transport 0.54 against 0.82;
        # Canine cycle 86 against 89, 0.96 against 1.12; bench/NOTES.md)
        energy_nlp = _resettled(fine, max_iter=min(s.max_iter, ENERGY_MAX_ITER))
        oe = solve(energy_nlp, x, f=f2, lbw=lbw, ubw=ubw, log_path=logdir / "solver_energy.log", label="energy",
                   mu_init=1e-6 if lam is not None else 1e-4, stop=stop, deadline=deadline, quiet=quiet, lam=lam)
        stages.append(_stage("energy", s.nodes, oe, t_all, stage1_energy=stage1_energy,
                             stage1_eps=float(vals1["eps"][0])))
        _log(f"  energy stage: {oe.status} after {oe.iterations} iterations, {oe.wall:.1f} s", quiet)
        if oe.success and _breaks_a_residual(_residuals(s, fine, dyn, traj1), _residuals(
                s, fine, dyn, trajectory_from_values(m, fine, fine.vars.unpack(oe.x), s.task))):
            # eps bounds the complementarity rows, not every residual as the check measures it: a
            # 16-node plan's energy stage took its stick-slip from 2e-5 to 1.7e-4, over tolerance
            status = f"{status} (energy stage: a residual over tolerance; stage-1 result kept)"
            _log("  energy stage: its result breaks a residual the stage-1 result meets; stage-1 result kept",
                 quiet)
        elif oe.success:
            x = oe.x
        else:
            # at its iteration limit an iterate is not yet a plan: a 20-node plan's energy stage, which
            # converges after 180 iterations, broke a residual at every limit from 10 to 170
            status = f"{status} (energy stage: {oe.status}; stage-1 result kept)"
        interrupted = oe.halted
    vals = fine.vars.unpack(x)
    traj = trajectory_from_values(m, fine, vals, s.task)
    return _finish(m, s, fine, dyn, traj, vals, stages, out, status, success, interrupted, t_dyn, t_nlp, t_all,
                   _seed_only)


def sagittal_seed_applies(s: PlanSettings) -> bool:
    """A 3d plan starts from its sagittal twin (``sagittal_seed``) when the task lies in the plane: a reach
    or cycle without --heading, --to or --turn-rate."""
    return (s.mode == "3d" and s.sagittal_seed and s.heading is None and s.goal is None and not s.turn_rate)


def edge_seed_applies(s: PlanSettings) -> bool:
    """A plan on stairs with ``edge_clearance`` starts from the same task planned without it: its
    edge rows (limb points over the edges, feet over ridges along them) are met from there in a few
    hundred iterations and the gait stays near the edge-free plan's, where a solve with them from the
    gait seed found leaping gaits that fell at 0.4-0.8 s (bench/NOTES.md, sixteenth session)."""
    return s.edge_clearance and s.terrain.has_edges


def _edge_free_seed(m: Morphology, s: PlanSettings, deadline: float | None, quiet: bool, stop) -> PlanResult:
    """The plan without the stairs' edge rows (its coarse and fine stages only), to start from."""
    left = None if deadline is None else max(1.0, deadline - time.monotonic())
    _log("  edge-free stage: the plan without the stair-edge rows first, then on from it with them", quiet)
    return plan(m, s.with_(edge_clearance=False, energy_stage=False, max_time=left), None, quiet=quiet, stop=stop,
                _seed_only=True)


def _sagittal_seed(m: Morphology, s: PlanSettings, deadline: float | None, quiet: bool, stop) -> PlanResult | None:
    """The plan in the sagittal plane (its coarse and fine stages only), to start a 3d solve from: the 3d
    solve from it needs far fewer iterations than from the gait seed (the Humanoid's 8 m: 387 + a
    tighten stage against 389 coarse + 780 fine; bench/NOTES.md, ninth session). None when the
    sagittal model cannot take the task (e.g. legs that swing only sideways): the 3d solve then starts
    from its own seed."""
    left = None if deadline is None else max(1.0, deadline - time.monotonic())
    _log("  sagittal stage: the plan in the sagittal plane first, the 3d solve then starts from it", quiet)
    try:
        return plan(m, s.with_(mode="sagittal", energy_stage=False, max_time=left), None, quiet=quiet, stop=stop,
                    _seed_only=True)
    except PlannerError as e:
        _log(f"  sagittal stage: skipped ({e})", quiet)
        return None


def contact_rules_text(s: PlanSettings) -> str:
    """The contact rules of ``s`` in words, for the progress lines."""
    return ", ".join([
        "loaded feet stick" if s.no_slide else "loaded feet may slide on the cone",
        "feet land before they load" if s.contact_at_start else "force may come while a foot falls in",
        f"force changes at most {s.max_loading_rate:g} bw/s" if s.max_loading_rate else "no loading-rate limit",
        f"at most {s.max_grf:g} bw per contact" if s.max_grf else "no force cap"]
        + (["starts standing"] if s.standing_start and s.task == "reach" else [])
        + (["ends on its feet"] if s.landed_end and s.task == "reach" else [])
        + ([f"every contact carries at least {s.load_share:g} of its equal share"] if s.load_share else []))


def _residuals(s: PlanSettings, nlp: NLP, dyn: Dynamics, traj: Trajectory):
    """The residual check of ``traj`` as report.json has it (planner.residuals)."""
    return compute_residuals(traj, dyn, integrator=s.integrator, mu=s.mu, length=nlp.scales.length,
                             friction_directions=s.friction_directions, edges=s.edge_clearance)


def _tighten_needed(s: PlanSettings, nlp: NLP, dyn: Dynamics, m, x: np.ndarray, quiet: bool) -> bool:
    """Whether a fine stage that met IPOPT's tol with eps above ``TIGHTEN`` of the complementarity
    tolerance goes on: not when eps is within the complementarity tolerance and every residual is in
    tolerance, so the result is converged as the report defines it (3d sprints spent 150-360 iterations,
    a quarter of their solve, taking eps from 5e-5 or 7.5e-5 to 1e-5 there, eighth session; the 3d
    Humanoid's sprint from its sagittal twin 220+ iterations from 9.96e-5, ninth; bench/NOTES.md)."""
    eps = _eps(nlp, x)
    if eps > TOLERANCES["max_complementarity"] or not _passes_check(s, nlp, dyn, m, x):
        return True
    _log(f"  tighten stage: not needed (eps {eps:.2e} within the tolerance, every residual in tolerance)", quiet)
    return False


def _passes_check(s: PlanSettings, nlp: NLP, dyn: Dynamics, m, x: np.ndarray) -> bool:
    """Whether the iterate ``x`` of ``nlp`` passes the residual check as report.json makes it: the
    tighten stage stops there, with eps on its target, even while IPOPT's rows are above
    constr_viol_tol (its 1e-7 is 10x inside the residuals' 1e-6)."""
    res = _residuals(s, nlp, dyn, trajectory_from_values(m, nlp, nlp.vars.unpack(x), s.task))
    return all(res.within_tolerance().values())


def _breaks_a_residual(before, after) -> bool:
    """True when ``after`` fails a residual tolerance that ``before`` meets."""
    ok_after = after.within_tolerance()
    return any(ok and not ok_after[k] for k, ok in before.within_tolerance().items())


PLAN_FILES = ("trajectory.npz", "gains.npz", "report.json", "solver.log")


def plan_to_step_target(m: Morphology, s: PlanSettings, out_dir: str | Path | None = None, *,
                        warm_start: Trajectory | None = None, quiet: bool = False,
                        stop: threading.Event | None = None) -> PlanResult:
    """``plan``; then, when a converged plan's steps miss the continuous-time target (a body whose
    limbs are quicker than its nominal step), plan once more at the step ``finer_step`` gives, over the
    same horizon, warm-started from the first plan. The second plan replaces the first only when it
    converges; its report.json has ``step_refined_from`` (the first plan's hm, nodes and step error)."""
    t0 = time.monotonic()
    r = plan(m, s, out_dir, warm_start=warm_start, quiet=quiet, stop=stop)
    acc = (r.report.get("step_accuracy") or {})
    err = acc.get("joint_error_rad")
    if not r.converged or r.interrupted or not err or acc.get("meets_target", True):
        return r
    finer = finer_step(err["median"], err["p90"], s.hm, s.nodes)
    if finer is None:
        return r
    hm, nodes = finer
    if s.symmetric and nodes % 2:
        nodes += 1
        hm = s.hm * s.nodes / nodes
    left = None if s.max_time is None else s.max_time - (time.monotonic() - t0)    # --max-time covers both
    if left is not None and left <= 0:
        return r
    _log(f"  the step is too coarse for this body's motion (joint error per step median {err['median']:.1e}, "
         f"90% {err['p90']:.1e} rad): planning again at {hm * 1e3:g} ms, {nodes} nodes, from this plan", quiet)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="gaitforge-refine-") as tmp:
        r2 = plan(m, s.with_(hm=hm, nodes=nodes, max_time=left).validate(), Path(tmp) if out_dir is not None else None,
                  warm_start=r.trajectory, quiet=quiet, stop=stop)
        if not r2.converged:
            _log(f"  the finer plan {'was interrupted' if r2.interrupted else 'did not converge'} ({r2.status}): "
                 "the first plan is kept", quiet and not r2.interrupted)
            if r2.interrupted:          # the user stopped it: the kept plan says so, and the command exits 4
                r.report["step_refinement_interrupted"] = True
                if out_dir is not None:
                    write_report(Path(out_dir), r.report)
            return r
        r2.report["step_refined_from"] = {"hm": s.hm, "nodes": s.nodes, "joint_error_rad": err,
                                          "iterations": r.report["iterations"], "wall_s": r.report["wall_s"]["total"]}
        if out_dir is None:
            return r2
        out = Path(out_dir)
        write_report(Path(tmp), r2.report)
        replace_plan_files(Path(tmp), out)      # same file system or not: each file lands whole (os.replace
        return replace(r2, out_dir=out)         # within the temporary folder's, else a copy then rename)


def plan_free_if_mirror_fails(m: Morphology, s: PlanSettings, out_dir: str | Path | None = None, *,
                              planner=None, warm_start: Trajectory | None = None,
                              quiet: bool = False, stop: threading.Event | None = None) -> PlanResult:
    """``planner`` (default :func:`plan`) on ``s``; when ``s`` is a mirror-symmetric cycle that does not
    converge (and was not interrupted), plan the free cycle too (the same settings, ``symmetric`` off) and
    keep it if it converges: its report.json has ``mirror_tried`` (the mirrored plan's status, iterations
    and time). Real robots' mirrored cycles that stall where the free one converges: ODRI Solo12's, and
    the random creature07's (bench/NOTES.md, twenty-fifth session)."""
    planner = planner or plan
    t0 = time.monotonic()
    r = planner(m, s, out_dir, warm_start=warm_start, quiet=quiet, stop=stop)
    if not s.symmetric or r.converged or r.interrupted:
        return r
    left = None if s.max_time is None else s.max_time - (time.monotonic() - t0)    # --max-time covers both
    if left is not None and left <= 0:
        return r
    _log(f"  the mirror-symmetric cycle did not converge ({r.status}): planning the free cycle as well "
         "(--symmetric keeps the mirror only)", quiet)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="gaitforge-free-") as tmp:
        r2 = planner(m, s.with_(symmetric=False, max_time=left).validate(), Path(tmp) if out_dir is not None else None,
                     warm_start=warm_start, quiet=quiet, stop=stop)
        if not r2.converged:
            _log(f"  the free cycle {'was interrupted' if r2.interrupted else 'did not converge either'} "
                 f"({r2.status}): the mirrored plan is kept", quiet and not r2.interrupted)
            if r2.interrupted:          # the user stopped it: the kept plan says so, and the command exits 4
                r.report["free_cycle_interrupted"] = True
                if out_dir is not None:
                    write_report(Path(out_dir), r.report)
            return r
        r2.report["mirror_tried"] = {"status": r.status, "iterations": r.report["iterations"],
                                     "wall_s": r.report["wall_s"]["total"]}
        if out_dir is None:
            return r2
        out = Path(out_dir)
        write_report(Path(tmp), r2.report)
        replace_plan_files(Path(tmp), out)
        return replace(r2, out_dir=out)


def _stage(name: str, nodes: int, o, t_all: float, **extra) -> dict:
    """One stage's entry of report.json: its solve's figures; times in s (``first_iteration_s`` from the
    start of ``plan``)."""
    return {"stage": name, **extra, "nodes": nodes, "iterations": o.iterations, "wall_s": o.wall, "status": o.status,
            "t_eval_s": o.t_eval, "t_ipopt_s": o.t_ipopt, "t_setup_s": o.t_setup,
            "first_iteration_s": None if o.t_first is None else o.t_first - t_all}


def _finish(m, s, nlp, dyn, traj, vals, stages, out, status, success, interrupted, t_dyn, t_nlp, t_all,
            seed_only: bool = False) -> PlanResult:
    if seed_only:     # a seed for another solve: IPOPT's success is enough, no residual check or report
        ok = bool(success and not interrupted)
        return PlanResult(trajectory=traj, report={"stages": stages, "status": status, "converged": ok},
                          converged=ok, interrupted=bool(interrupted), status=status, out_dir=None)
    res = _residuals(s, nlp, dyn, traj)
    within = res.within_tolerance()
    converged = bool(success and not interrupted and all(within.values()))
    report = {
        "character": m.name,
        "source": m.source,
        "settings": nlp.settings.to_dict() | {"requested_nodes": s.nodes},
        "status": status,
        "converged": converged,
        "interrupted": bool(interrupted),
        "iterations": int(sum(st["iterations"] for st in stages)),
        "stages": stages,
        "wall_s": {"dynamics": t_dyn, "nlp_build": t_nlp, "total": time.monotonic() - t_all,
                   "setup": t_dyn + t_nlp + sum(st["t_setup_s"] for st in stages),
                   "first_iteration": next((st["first_iteration_s"] for st in stages
                                            if st["first_iteration_s"] is not None), None)},
        "dynamics_from_cache": dyn.from_cache,
        "nlp": {"variables": nlp.vars.n, "constraints": nlp.ng},
        "scales": {"mg": nlp.scales.mg, "length": nlp.scales.length},
        "eps": float(vals["eps"][0]),
        "residuals": res.to_dict(),
        "tolerances": TOLERANCES,
        "within_tolerance": within,
        "distance_m": float(traj.base_pos[-1, 0] - traj.base_pos[0, 0]),
        "duration_s": float(traj.t[-1]),
        "cost_of_transport": cost_of_transport(traj),
        "froude": froude_number(traj, nlp.scales.length),
        "effort_energy": effort_energy(traj),
        "mass_kg": m.total_mass,
    }
    arm = {j.name: j.armature for j in m.joints if j.armature}
    if arm:       # drives' armature is not in the URDF: a consumer rebuilding the dynamics needs it
        report["joint_armature"] = arm
    report.update(plan_physics(m, traj, dyn, s.integrator))
    gains = None
    if not interrupted:
        from planner.feedback import LQRWeights, lqr_gains

        t0 = time.perf_counter()
        gains, lin = lqr_gains(traj, dyn, s.integrator, nlp.scales.length)
        report["feedback"] = {"file": "gains.npz", "law": "finite-horizon discrete LQR on the plan's transcription"
                              + (" (periodic)" if s.task == "cycle" else ""),
                              "weights": LQRWeights().__dict__, "linearisation_residual": lin.max_residual,
                              "max_gain": float(np.abs(gains.K).max()), "wall_s": time.perf_counter() - t0}
        if s.task == "cycle":
            from planner.feedback import period_multiplier

            report["feedback"]["period_multiplier"] = period_multiplier(gains, lin, dyn)
    if out is not None:
        traj.save(out / "trajectory.npz")
        if gains is not None:
            gains.save(out / "gains.npz")
        elif (out / "gains.npz").exists():
            (out / "gains.npz").unlink()      # a stale law of an earlier plan must not pass for this one's
        write_report(out, report)
    return PlanResult(trajectory=traj, report=report, converged=converged, interrupted=bool(interrupted),
                      status=status, out_dir=out, gains=gains)


def plan_physics(m: Morphology, traj: Trajectory, dyn: Dynamics, integrator: str,
                 limits: dict[str, float] | None = None) -> dict:
    """What a plan asks of physics, for report.json: each step's continuous-time error (each step
    integrated finely under its held torque and force, against the next node), the contacts' loads
    (peak force, loading rate, duty factor) and, in sagittal mode, the torques the held joints need."""
    from planner.held_joints import held_torques
    from planner.loads import contact_loads
    from planner.step_accuracy import step_errors

    out = {"step_accuracy": step_errors(traj, dyn).to_dict(per_step=False),
           "loads": contact_loads(traj).to_dict()}
    if traj.mode == "sagittal":
        held = held_torques(traj, m, integrator, limits=limits)
        out["held_joints"] = held.to_dict()
        out["held_joints_within_limits"] = not held.over_limit
    return out


def _strict_json(o):
    """Non-finite floats become strings ('inf', 'nan') so that report.json is strict JSON."""
    if isinstance(o, dict):
        return {k: _strict_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_strict_json(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return str(o)
    return o


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return str(o)
    return str(o)
