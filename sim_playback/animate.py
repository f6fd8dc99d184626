"""Animations of a plan (and optionally its MuJoCo replay) with matplotlib, headless (Agg).

A 3D skeleton: segments between body frame origins (via ``body_parent``) and from each body to its
contact points, contacts marked, a ground grid so forward motion reads, the camera following the
base, ground-reaction-force arrows at loaded contacts and the time in the corner. Frames are drawn
at a uniform ``fps`` in real time, resampled from the plan's variable-step nodes (positions linear
between nodes, forces held over each step as the planner assumes them).

Outputs by extension: ``.gif`` (Pillow only), ``.mp4`` (imageio-ffmpeg, the ``video`` extra) and
``.png`` (a filmstrip: ``frames`` evenly spaced instants side by side in one row).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.dynamics import GRAVITY
from planner.terrain import Terrain
from planner.trajectory import FLAT_JSON, Trajectory
from sim_playback.errors import OutputFormatError, VideoBackendMissing

FORMATS = (".gif", ".mp4", ".png")


@dataclass(frozen=True, eq=False)
class Motion:
    """What is drawn: body origins and contact points over time, and contact forces held from
    ``force_t[i]`` until the next one. Positions in m, forces in N (world frame)."""

    label: str
    t: np.ndarray                  # (M,) s
    body_pos: np.ndarray           # (M, nb, 3)
    contact_pos: np.ndarray        # (M, nc, 3)
    force_t: np.ndarray            # (K,) s
    force: np.ndarray              # (K, nc, 3)
    body_parent: np.ndarray        # (nb,)
    contact_body: np.ndarray       # (nc,) index of the body each contact point sits on
    weight: float                  # N, m g (scales the force arrows)
    terrain: str = FLAT_JSON       # the ground drawn under it (planner.terrain JSON, as the Trajectory's)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(body_pos (nb, 3), contact_pos (nc, 3), force (nc, 3)) at time ``t`` s."""
        t = float(np.clip(t, self.t[0], self.t[-1]))
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2))
        h = self.t[i + 1] - self.t[i]
        s = 0.0 if h <= 0 else float(np.clip((t - self.t[i]) / h, 0.0, 1.0))
        bp = self.body_pos[i] + s * (self.body_pos[i + 1] - self.body_pos[i])
        cp = self.contact_pos[i] + s * (self.contact_pos[i + 1] - self.contact_pos[i])
        k = int(np.clip(np.searchsorted(self.force_t, t, side="right") - 1, 0, len(self.force_t) - 1))
        return bp, cp, self.force[k]


def infer_contact_body(traj: Trajectory) -> np.ndarray:
    """Body each contact point sits on, from the arrays alone: the point keeps a constant distance to
    the origin of its own body (and of that body's children), so it is the rigid candidate whose
    parent is not itself rigid with the point."""
    nb = len(traj.body_names)
    out = np.zeros(len(traj.contact_names), dtype=int)
    for c in range(len(traj.contact_names)):
        d = np.linalg.norm(traj.contact_pos[:, c, None, :] - traj.body_pos, axis=2)  # (N+1, nb)
        spread = d.max(axis=0) - d.min(axis=0)
        rigid = spread <= 1e-6 * max(1.0, float(d.max()))
        cands = [b for b in range(nb) if rigid[b] and not (traj.body_parent[b] >= 0 and rigid[traj.body_parent[b]])]
        out[c] = cands[0] if cands else int(np.argmin(spread))
    return out


def plan_motion(traj: Trajectory, contact_body: np.ndarray | None = None) -> Motion:
    """The plan as a :class:`Motion` (forces held over each step)."""
    cb = infer_contact_body(traj) if contact_body is None else np.asarray(contact_body, dtype=int)
    return Motion("plan", traj.t, traj.body_pos, traj.contact_pos, traj.t[:-1], traj.contact_force,
                  traj.body_parent, cb, traj.mass * GRAVITY, traj.terrain)


def replay_motion(rep, traj: Trajectory, contact_body: np.ndarray | None = None) -> Motion:
    """A :class:`sim_playback.replay.ReplayReport` as a :class:`Motion`."""
    cb = infer_contact_body(traj) if contact_body is None else np.asarray(contact_body, dtype=int)
    return Motion(f"MuJoCo replay ({rep.control})", rep.t, rep.body_pos, rep.contact_pos, rep.t,
                  rep.contact_force, traj.body_parent, cb, traj.mass * GRAVITY, traj.terrain)


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Real-time frame instants 0, 1/fps, ... up to ``duration`` s (inclusive when it falls on one)."""
    if not (fps > 0 and math.isfinite(fps)):
        raise OutputFormatError(f"--fps {fps!r}: must be a positive number")
    n = int(math.floor(duration * fps + 1e-9)) + 1
    return np.arange(n) / fps


def gif_fps(fps: float) -> float:
    """The frame rate a GIF really plays at: GIF delays are whole centiseconds, so the frame interval
    is rounded to 10 ms (25 fps and 20 fps are exact, 12 fps plays as 12.5 fps)."""
    if not (fps > 0 and math.isfinite(fps)):
        raise OutputFormatError(f"--fps {fps!r}: must be a positive number")
    return 100.0 / max(1, round(100.0 / fps))


def _nice_step(span: float) -> float:
    raw = span / 8
    p = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 2.5, 5, 10):
        if m * p >= raw:
            return m * p
    return 10 * p


class _Scene:
    """One 3D axes drawing a Motion; the camera window follows the base."""

    def __init__(self, fig, rect, motion: Motion, title: str | None):
        self.ax = fig.add_axes(rect, projection="3d")
        self.m = motion
        self.title = title
        pts = np.concatenate([motion.body_pos[0], motion.contact_pos[0]])
        size = float(max(np.ptp(pts, axis=0).max(), 0.05))
        self.half = 1.1 * size                       # half-length of the window along x, m
        self.depth = 0.6                             # y extent relative to x
        top = max(float(motion.body_pos[:, :, 2].max()), float(motion.contact_pos[:, :, 2].max(initial=0.0)))
        self.zmax = max(top + 0.15 * size, 2 * self.depth * self.half)
        self.grid = _nice_step(2 * self.half)
        self.terrain = None if motion.terrain == FLAT_JSON else Terrain.from_json(motion.terrain)
        self.zmin = 0.0
        if self.terrain is not None:
            lo, hi = self.terrain.height_range(float(motion.body_pos[:, 0, 0].min()) - self.half,
                                               float(motion.body_pos[:, 0, 0].max()) + self.half)
            self.zmin = min(0.0, lo)
        fmax = float(np.linalg.norm(motion.force, axis=2).max(initial=0.0))
        self.arrow = 0.8 * size / max(fmax, motion.weight)   # m per N: the largest force is 0.8 size long

    def draw(self, t: float) -> None:
        ax, m = self.ax, self.m
        ax.cla()
        ax.set_axis_off()
        bp, cp, F = m.at(t)
        cx, cy = float(bp[0, 0]), float(bp[0, 1])
        hy = self.depth * self.half
        x0, x1, y0, y1 = cx - self.half, cx + self.half, cy - hy, cy + hy
        g = self.grid
        if self.terrain is None:
            for x in np.arange(math.ceil(x0 / g) * g, x1 + 1e-9, g):
                ax.plot([x, x], [y0, y1], [0, 0], color="0.8", lw=0.6)
            for y in np.arange(math.ceil(y0 / g) * g, y1 + 1e-9, g):
                ax.plot([x0, x1], [y, y], [0, 0], color="0.8", lw=0.6)
        else:   # grid lines draped over the terrain, sampled finely enough to show stair edges
            xs_f, ys_f = np.linspace(x0, x1, 241), np.linspace(y0, y1, 61)
            for x in np.arange(math.ceil(x0 / g) * g, x1 + 1e-9, g):
                ax.plot(np.full_like(ys_f, x), ys_f, self.terrain.heights_np(np.full_like(ys_f, x), ys_f),
                        color="0.75", lw=0.6)
            for y in np.arange(math.ceil(y0 / g) * g, y1 + 1e-9, g):
                ax.plot(xs_f, np.full_like(xs_f, y), self.terrain.heights_np(xs_f, np.full_like(xs_f, y)),
                        color="0.55", lw=0.9)
        for b, p in enumerate(m.body_parent):
            if p >= 0:
                ax.plot(*np.stack([bp[p], bp[b]]).T, color="tab:blue", lw=2.2, solid_capstyle="round")
        for c, b in enumerate(m.contact_body):
            ax.plot(*np.stack([bp[b], cp[c]]).T, color="tab:blue", lw=2.2, solid_capstyle="round")
        ax.scatter(*bp.T, color="navy", s=10, depthshade=False)
        ax.scatter(*bp[0], color="navy", s=40, depthshade=False)
        if len(cp):
            loaded = F[:, 2] > 0.02 * m.weight
            ax.scatter(*cp.T, color=np.where(loaded, "tab:red", "tab:orange").tolist(), s=22, depthshade=False)
            if loaded.any():
                v = F[loaded] * self.arrow
                ax.quiver(*cp[loaded].T, *v.T, color="tab:red", lw=1.5, arrow_length_ratio=0.15)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_zlim(self.zmin, self.zmax)
        ax.set_box_aspect((1, self.depth, (self.zmax - self.zmin) / (2 * self.half)), zoom=1.35)
        ax.view_init(elev=12, azim=-68)
        if self.title:
            ax.set_title(self.title, fontsize=9, y=0.92)


def _figure(motions: list[Motion], width: int, height: int, titles: bool):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    n = len(motions)
    scenes = [_Scene(fig, [i / n, 0.0, 1.0 / n, 1.0], m, m.label if titles else None) for i, m in enumerate(motions)]
    txt = fig.text(0.015, 0.96, "", fontsize=10, family="monospace", va="top")
    return fig, scenes, txt


def _render(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()


class _Progress:
    """A one-line progress bar on stderr; where stderr is not a terminal (a log file), a line at each
    tenth of the way instead of one carriage-return update per frame."""

    def __init__(self, total: int, label: str, enabled: bool):
        self.total, self.label, self.enabled = total, label, enabled
        self.tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.tenth = -1

    def __call__(self, done: int) -> None:
        if not self.enabled:
            return
        if not self.tty:
            tenth = int(10 * done / max(self.total, 1))
            if tenth > self.tenth:
                self.tenth = tenth
                sys.stderr.write(f"{self.label}: {done}/{self.total} frames\n")
            return
        w = 30
        k = int(w * done / max(self.total, 1))
        end = "\n" if done >= self.total else ""
        sys.stderr.write(f"\r{self.label} [{'#' * k}{'.' * (w - k)}] {done}/{self.total} frames{end}")
        sys.stderr.flush()


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> (640, 480) pixels."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OutputFormatError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 640x480") from None
    if not (16 <= w <= 8000 and 16 <= h <= 8000):
        raise OutputFormatError(f"--size {text!r}: each side must be 16 to 8000 pixels")
    return w, h


def _check_format(out: Path) -> str:
    ext = out.suffix.lower()
    if ext not in FORMATS:
        raise OutputFormatError(f"{out}: unknown output format {ext or '(none)'!r}; use .gif, .mp4 or .png (filmstrip)")
    return ext


def _video_writer(out: Path, fps: float):
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (ships the ffmpeg binary)
    except ImportError:
        raise VideoBackendMissing("MP4 needs imageio-ffmpeg, which is not installed: "
                                  "pip install 'gaitforge[video]', or write a .gif instead") from None
    return imageio.get_writer(str(out), fps=fps, codec="libx264", quality=7, macro_block_size=1,
                              ffmpeg_log_level="error")


def animate(motions: list[Motion], out: str | Path, *, fps: float = 25.0, size: tuple[int, int] = (640, 480),
            progress: bool = True) -> Path:
    """Write a real-time animation of ``motions`` side by side to ``out`` (.gif or .mp4).

    ``size`` is the pixel size of one panel; the frame is ``len(motions)`` panels wide. A GIF plays at
    :func:`gif_fps` (its delays are whole centiseconds), so it stays real time. Returns the path.
    """
    out = Path(out)
    ext = _check_format(out)
    if ext == ".png":
        raise OutputFormatError(f"{out}: a .png is a filmstrip; use filmstrip()")
    if ext == ".gif" and abs(gif_fps(fps) - fps) > 1e-9:
        if progress:
            sys.stderr.write(f"note: GIF delays are whole centiseconds; {fps:g} fps plays as {gif_fps(fps):g} fps\n")
        fps = gif_fps(fps)
    times = frame_times(max(m.duration for m in motions), fps)
    writer = _video_writer(out, fps) if ext == ".mp4" else None
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, scenes, txt = _figure(motions, size[0] * len(motions), size[1], titles=len(motions) > 1)
    bar = _Progress(len(times), f"rendering {out.name}", progress)
    frames = []
    try:
        for i, t in enumerate(times):
            for s in scenes:
                s.draw(t)
            txt.set_text(f"t = {t:5.2f} s")
            img = _render(fig)
            if writer is not None:
                writer.append_data(img)
            else:
                frames.append(img)
            bar(i + 1)
    finally:
        if writer is not None:
            writer.close()
    if writer is None:
        from PIL import Image

        ims = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames]
        tmp = out.with_name(out.name + ".part")
        ims[0].save(tmp, format="GIF", save_all=True, append_images=ims[1:], duration=int(round(1000.0 / fps)), loop=0,
                    optimize=False, disposal=1)
        tmp.replace(out)
    return out


def filmstrip(motion: Motion, out: str | Path, *, frames: int = 6, size: tuple[int, int] = (320, 320),
              progress: bool = True) -> Path:
    """Write a PNG of ``frames`` evenly spaced instants (first to last) in one row, each ``size`` pixels.

    The PNG carries text chunks ``frames`` (the count) and ``times`` (s, comma separated).
    """
    out = Path(out)
    if _check_format(out) != ".png":
        raise OutputFormatError(f"{out}: a filmstrip is written as .png")
    if not (isinstance(frames, int) and 1 <= frames <= 64):
        raise OutputFormatError(f"--frames {frames!r}: must be an integer from 1 to 64")
    from PIL import Image, PngImagePlugin

    times = np.linspace(0.0, motion.duration, frames) if frames > 1 else np.array([0.0])
    fig, scenes, txt = _figure([motion], size[0], size[1], titles=False)
    strip = Image.new("RGB", (size[0] * frames, size[1]), "white")
    bar = _Progress(frames, f"rendering {out.name}", progress)
    for i, t in enumerate(times):
        scenes[0].draw(t)
        txt.set_text(f"t = {t:.2f} s")
        strip.paste(Image.fromarray(_render(fig)), (i * size[0], 0))
        bar(i + 1)
    info = PngImagePlugin.PngInfo()
    info.add_text("frames", str(frames))
    info.add_text("times", ",".join(f"{t:.4f}" for t in times))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    strip.save(tmp, format="PNG", pnginfo=info, optimize=True)
    tmp.replace(out)
    return out
