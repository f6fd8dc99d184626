"""One figure of a plan: joint angles, joint torques against their limits, normal force per contact,
and the gait diagram (contact on/off per foot over time: the footfall pattern)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from planner.dynamics import GRAVITY
from planner.loads import normal_forces
from planner.trajectory import FLAT_JSON, Trajectory
from sim_playback.errors import OutputFormatError

PLOT_FORMATS = (".png", ".pdf", ".svg")
CONTACT_ON = 0.01   # a contact is "on" in a step when its normal force exceeds 1% of body weight


def gait_diagram(traj: Trajectory, threshold: float = CONTACT_ON) -> np.ndarray:
    """(N, nc) bool: contact c carries more than ``threshold`` body weights of normal force in step k."""
    return normal_forces(traj) > threshold * traj.mass * GRAVITY


def _intervals(on: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """(start, width) in s of the runs of True in ``on`` (per step k spanning t[k]..t[k+1])."""
    out, start = [], None
    for k, v in enumerate(on):
        if v and start is None:
            start = k
        if not v and start is not None:
            out.append((t[start], t[k] - t[start]))
            start = None
    if start is not None:
        out.append((t[start], t[len(on)] - t[start]))
    return out


def plot_trajectory(traj: Trajectory, out: str | Path, *, title: str | None = None) -> Path:
    """Write the figure to ``out`` (.png, .pdf or .svg); returns the path."""
    out = Path(out)
    if out.suffix.lower() not in PLOT_FORMATS:
        raise OutputFormatError(f"{out}: unknown figure format {out.suffix or '(none)'!r}; use .png, .pdf or .svg")
    fig = trajectory_figure(traj, title=title)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    fig.savefig(tmp)
    tmp.replace(out)
    return out


def trajectory_figure(traj: Trajectory, *, title: str | None = None):
    """The plan's figure (a matplotlib Figure on the Agg canvas): joint angles, torques, normal forces,
    the gait diagram, and over terrain a side view, in 3d a view from above."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    flat = traj.terrain == FLAT_JSON
    top = traj.mode == "3d"
    fig = Figure(figsize=(11, 8.5 if flat and not top else 11.5), dpi=110, constrained_layout=True)
    FigureCanvasAgg(fig)
    if flat and not top:
        axs = fig.subplots(2, 2, sharex=True)
    else:   # below the four panels: a side view over the terrain, and in 3d a view from above
        gs = fig.add_gridspec(3, 2, height_ratios=(1, 1, 0.9))
        a00 = fig.add_subplot(gs[0, 0])
        axs = np.array([[a00, fig.add_subplot(gs[0, 1], sharex=a00)],
                        [fig.add_subplot(gs[1, 0], sharex=a00), fig.add_subplot(gs[1, 1], sharex=a00)]])
        if not flat:
            _side_view(fig.add_subplot(gs[2, :] if not top else gs[2, 0]), traj, wide=not top)
        if top:
            _top_view(fig.add_subplot(gs[2, :] if flat else gs[2, 1]), traj)
    t, tk = traj.t, traj.t[:-1]
    active = [i for i in range(len(traj.tau_names)) if traj.joint_active[i]]
    jq = traj.joint_q()
    colors = [f"C{i % 10}" for i in range(len(traj.tau_names))]

    ax = axs[0, 0]
    for i in active:
        ax.plot(t, jq[:, i], color=colors[i], lw=1.3, label=traj.tau_names[i])
    ax.set_ylabel("joint position (rad; m for sliders)")
    ax.set_title("joint angles")
    if active:
        ax.legend(fontsize=7, ncol=2, loc="best")

    ax = axs[0, 1]
    for i in active:
        ax.step(tk, traj.tau[:, i], where="post", color=colors[i], lw=1.1, label=traj.tau_names[i])
        e = traj.joint_effort_max[i]
        if np.isfinite(e) and e > 0:
            ax.axhline(e, color=colors[i], ls="--", lw=0.7, alpha=0.6)
            ax.axhline(-e, color=colors[i], ls="--", lw=0.7, alpha=0.6)
    ax.set_ylabel("torque (N m; N for sliders)")
    ax.set_title("joint torques (dashed: effort limits)")

    ax = axs[1, 0]
    fn = normal_forces(traj)
    for c, name in enumerate(traj.contact_names):
        ax.step(tk, fn[:, c], where="post", lw=1.1, label=name)
    ax.axhline(traj.mass * GRAVITY, color="0.5", ls=":", lw=0.8, label="body weight")
    ax.set_ylabel("normal force (N)")
    ax.set_xlabel("time (s)")
    ax.set_title("ground reaction, normal component" + ("" if flat else " (along the terrain's normal)"))
    ax.legend(fontsize=7, loc="best")

    ax = axs[1, 1]
    on = gait_diagram(traj)
    for c, name in enumerate(traj.contact_names):
        ax.broken_barh(_intervals(on[:, c], t), (c - 0.35, 0.7), color=f"C{c % 10}")
    ax.set_yticks(range(len(traj.contact_names)), labels=list(traj.contact_names))
    ax.set_ylim(-0.6, max(len(traj.contact_names), 1) - 0.4)
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_title(f"gait diagram (contact on: > {100 * CONTACT_ON:.0f}% body weight)")
    for a in axs.flat:
        a.grid(alpha=0.3)
    ax.set_xlim(t[0], t[-1])
    name = Path(traj.character).stem if traj.character else "plan"
    d = traj.base_pos[-1] - traj.base_pos[0]
    if top:
        yaw = base_yaw(traj)
        moved = f"to ({d[0]:.2f}, {d[1]:.2f}) m, heading {np.degrees(yaw[-1] - yaw[0]):.0f} deg"
    else:
        moved = f"{d[0]:.2f} m"
    fig.suptitle(title or f"{name}: {traj.mode}, {moved} in {t[-1]:.2f} s")
    return fig


def _side_view(ax, traj: Trajectory, wide: bool) -> None:
    """x-z view: the terrain under y = 0, the base's path and each contact's, loaded steps marked. The
    terrain's description goes in the title, wrapped to the panel (``wide``: the figure's full width),
    so that a height map's long name cannot push the legend off the figure."""
    T = traj.terrain_model()
    P = traj.contact_pos
    lo = float(min(traj.base_pos[:, 0].min(), P[:, :, 0].min(initial=0.0))) - 0.2
    hi = float(max(traj.base_pos[:, 0].max(), P[:, :, 0].max(initial=0.0))) + 0.2
    xs = np.linspace(lo, hi, 800)
    hs = T.heights_np(xs, np.zeros_like(xs))
    ax.fill_between(xs, hs, hs.min() - 0.05, color="0.85")
    ax.plot(xs, hs, color="0.3", lw=1.2, label="terrain")
    for c in range(len(traj.contact_names)):
        ax.plot(P[:, c, 0], P[:, c, 2], color=f"C{c % 10}", lw=0.8, alpha=0.8)
    title = textwrap.fill(f"side view (y = 0) over {T.describe()}", 110 if wide else 60)
    _paths(ax, traj, 2, title, ncol=3 if wide else 2)


def _paths(ax, traj: Trajectory, axis: int, title: str, ncol: int) -> None:
    """The base's path and each contact's loaded positions (at the end of each loaded step) in the
    x-``axis`` plane (2: side view, 1: from above), equal scales."""
    P = traj.contact_pos
    ax.plot(traj.base_pos[:, 0], traj.base_pos[:, axis], color="navy", lw=1.2, label="base")
    on = gait_diagram(traj)
    for c, name in enumerate(traj.contact_names):
        ax.plot(P[1:, c, 0][on[:, c]], P[1:, c, axis][on[:, c]], "o", color=f"C{c % 10}", ms=3,
                label=f"{name} loaded")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("xyz"[axis] + " (m)")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="best", ncol=ncol)
    ax.grid(alpha=0.3)


def base_yaw(traj: Trajectory) -> np.ndarray:
    """(N+1,) the base's heading about z, rad, from its quaternion (w, x, y, z), unwrapped."""
    w, x, y, z = traj.base_quat_wxyz.T
    return np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _top_view(ax, traj: Trajectory) -> None:
    """x-y view (3d plans): the base's path with its heading every few steps, and each contact's
    footfalls (its position at the end of each loaded step)."""
    B, P = traj.base_pos, traj.contact_pos
    yaw = base_yaw(traj)
    k = np.unique(np.linspace(0, len(yaw) - 1, 12).round().astype(int))
    span = float(np.ptp(np.concatenate([B[:, :2], P[:, :, :2].reshape(-1, 2)]), axis=0).max(initial=0.1))
    ax.quiver(B[k, 0], B[k, 1], np.cos(yaw[k]), np.sin(yaw[k]), color="navy", angles="xy", scale_units="xy",
              scale=1 / (0.06 * span), width=0.004, label="heading")
    _paths(ax, traj, 1, "from above: base path, heading and footfalls", ncol=2)
