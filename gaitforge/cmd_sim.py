"""``gaitforge animate | plot | verify DIR/trajectory.npz``: see a plan, and prove it in MuJoCo."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from gaitforge import exitcodes
from planner.trajectory import Trajectory, TrajectoryFileError, load_report
from sim_playback.errors import GainsMismatchError, SimPlaybackError

CONTROLS = ("feedback", "pd", "open-loop", "wbc")   # = sim_playback.control.CONTROLS (that module needs numpy only)
from urdf_io import MorphologyError, load_character

ERRORS = [(TrajectoryFileError, exitcodes.BAD_INPUT), (MorphologyError, exitcodes.BAD_INPUT),
          (SimPlaybackError, exitcodes.BAD_INPUT)]


def register(sub) -> None:
    p = sub.add_parser("animate", help="3D animation (.gif/.mp4) or filmstrip (.png) of a plan")
    p.add_argument("trajectory", type=Path, help="DIR/trajectory.npz or the plan folder DIR")
    p.add_argument("--out", type=Path, help="run.gif | run.mp4 | frames.png (default DIR/animation.gif)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of real time (default 25)")
    p.add_argument("--frames", type=int, default=6, help="filmstrip: number of evenly spaced frames (default 6)")
    p.add_argument("--size", default=None, help="pixels of one panel, WxH (default 640x480; filmstrip 320x320)")
    p.add_argument("--replay", action="store_true", help="the MuJoCo replay side by side with the plan (the plan's "
                   "feedback law when DIR/gains.npz exists, else joint PD)")
    p.add_argument("--character", help="character file (default: the one recorded in the trajectory)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_animate)

    p = sub.add_parser("plot", help="joint angles, torques, normal forces and gait diagram of a plan")
    p.add_argument("trajectory", type=Path, help="DIR/trajectory.npz or the plan folder DIR")
    p.add_argument("--out", type=Path, help="figure .png/.pdf/.svg (default DIR/plot.png)")
    p.set_defaults(func=run_plot)

    p = sub.add_parser("verify", help="residuals and a physics replay in MuJoCo; exit 5 when it fails")
    p.add_argument("trajectory", type=Path, help="DIR/trajectory.npz or the plan folder DIR")
    p.add_argument("--kp", type=float, help="PD stiffness relative to m g L, per rad (default 2)")
    p.add_argument("--kd", type=float, help="PD damping relative to m g L sqrt(L/g), per rad/s (default 0.2)")
    p.add_argument("--dt", type=float, help="physics time step, s (default 0.0005; shortened where the control "
                   "needs it)")
    p.add_argument("--mu", type=float, help="the simulated ground's friction coefficient (default: the plan's); the "
                   "residuals keep the plan's")
    p.add_argument("--contact-timeconst", type=float, help="the simulated contacts' time constant, s (MuJoCo solref; "
                   "default 0.002): how soft the ground and feet are")
    p.add_argument("--control", choices=CONTROLS, help="the checked replay's control: the plan's feedback law "
                   "(default when there are gains), joint PD (default without), planned torques only, or wbc: a "
                   "contact-aware QP that tracks the plan with the feet that really touch (a simulation controller: "
                   "it needs torques and foot contact sensing)")
    p.add_argument("--gains", type=Path, help="feedback law file (default DIR/gains.npz when present)")
    p.add_argument("--perturb", action="store_true", help="also replay with model error (masses +-10%%, friction "
                   "x 0.8, torque limits x 0.9, a push of 0.2 body weights for 0.1 s at a third of the plan), "
                   "each its own check")
    p.add_argument("--loops", type=int, metavar="N", help="a cycle: replay N periods on end, as a looping player "
                   "runs it (default 1; a turning cycle replays one)")
    p.add_argument("--json", type=Path, help="also write the full report as JSON here")
    p.add_argument("--character", help="character file (default: the one recorded in the trajectory)")
    p.set_defaults(func=run_verify)


def _load(args):
    if args.trajectory.is_dir():              # a plan's folder: its trajectory.npz
        args.trajectory = args.trajectory / "trajectory.npz"
    traj = Trajectory.load(args.trajectory)
    return traj, load_report(args.trajectory)


def _morph(args, traj, report=None):
    return plan_morph(traj, args.trajectory, report, getattr(args, "character", None))


def plan_morph(traj, traj_path, report=None, character: str | None = None):
    """The plan's character (``character``, else the one its trajectory at ``traj_path`` records), with
    the drives' armature the plan was made with (report.json ``joint_armature``, written for ``plan
    --servos``: the URDF has no such field)."""
    from gaitforge.plan_character import plan_character

    return with_armature(load_character(character or plan_character(traj.character, traj_path)), report)


def with_armature(morph, report):
    from dataclasses import replace

    arm = (report or {}).get("joint_armature") or {}
    if not arm:
        return morph
    return replace(morph, joints=tuple(replace(j, armature=float(arm.get(j.name, j.armature))) for j in morph.joints))


def _gains(args):
    """(Gains or None, the file it came from or None): ``--gains``, else DIR/gains.npz when present."""
    from planner.gains import Gains

    path = getattr(args, "gains", None) or args.trajectory.with_name("gains.npz")
    if getattr(args, "gains", None) is None and not path.exists():
        return None, None
    return Gains.load(path), path


def run_animate(args) -> int:
    from sim_playback.animate import animate, filmstrip, parse_size, plan_motion, replay_motion
    from sim_playback.errors import OutputFormatError

    traj, report = _load(args)
    out = args.out or args.trajectory.with_name("animation.gif")
    ext = out.suffix.lower()
    if ext not in (".gif", ".mp4", ".png"):
        raise OutputFormatError(f"--out {out}: use .gif, .mp4 or .png (filmstrip)")
    size = parse_size(args.size) if args.size else ((320, 320) if ext == ".png" else (640, 480))
    try:
        morph = _morph(args, traj, report)
    except MorphologyError:
        if args.replay or args.character:
            raise
        morph = None  # drawing needs only which body carries each contact, and the arrays tell that too
    cb = None
    if morph is not None and tuple(c.name for c in morph.contacts) == traj.contact_names \
            and morph.body_names == traj.body_names:
        cb = [morph.body_names.index(c.body) for c in morph.contacts]
    motions = [plan_motion(traj, cb)]
    if args.replay:
        from sim_playback.replay import ReplaySettings, length_scale, plan_settings, replay

        _, mu = plan_settings(traj, report, morph)
        gains, gains_path = _gains(args)
        try:
            rep = replay(traj, morph, ReplaySettings(mu=mu), length=length_scale(traj, report), gains=gains)
        except GainsMismatchError as e:
            raise GainsMismatchError(f"{gains_path}: {e}") from None
        motions.append(replay_motion(rep, traj, cb))
    if ext == ".png":
        if args.replay:
            raise OutputFormatError("--replay makes an animation; write a .gif or .mp4")
        path = filmstrip(motions[0], out, frames=args.frames, size=size, progress=not args.quiet)
    else:
        path = animate(motions, out, fps=args.fps, size=size, progress=not args.quiet)
    print(f"wrote {path}")
    return exitcodes.OK


def run_plot(args) -> int:
    from sim_playback.plots import plot_trajectory

    traj, _ = _load(args)
    path = plot_trajectory(traj, args.out or args.trajectory.with_name("plot.png"))
    print(f"wrote {path}")
    return exitcodes.OK


def _replay_lines(rep, title: str) -> list[str]:
    s = rep.summary()
    soft, used = rep.settings.contact_timeconst, rep.settings.timeconst_used
    asked = soft != type(rep.settings).contact_timeconst
    ground = f", contact time constant {used * 1e3:g} ms" if asked or used != soft else ""
    if used != soft:    # MuJoCo's solref safety rule: at least twice the physics step
        ground += f" ({'asked' if asked else 'the default'} {soft * 1e3:g} ms; MuJoCo's least at this step)"
    return [f"{title} ({rep.control_detail}; step {rep.settings.dt * 1e3:.3g} ms, mu {rep.settings.mu:g}{ground}):",
            f"  distance            {rep.distance:8.3f} m of {rep.planned_distance:.3f} m planned "
            f"({100 * rep.distance_ratio:.1f}%)",
            f"  base position error max {s['max_base_error_m']:.3f} m; over time "
            + ", ".join(f"{e:.3f} m at {t:.2f} s" for t, e in rep.base_error_samples()),
            f"  joint tracking error max {rep.max_joint_error:.3f} rad; largest torque {s['max_torque_Nm']:.3g} N m",
            "  other geoms on ground " + (", ".join(f"{b} (t = {t:.2f} s)" for b, t in rep.touched)
                                          if rep.touched else "none"),
            "  fell                " + (f"yes, at t = {rep.fell_at:.3f} s ({rep.fell_reason})" if rep.fell else "no")] + \
        _contact_lines(rep)


def _contact_lines(rep) -> list[str]:
    """Where the replay's contacts part from the plan's (sim_playback.contact_match)."""
    a = rep.contact_agreement
    if not np.isfinite(a):
        return []
    firsts = rep.first_mismatches()
    upto = " until the fall" if rep.fell else ""
    return [f"  contacts            loaded as planned {100 * a:.0f}% of the time{upto}"
            + ("; first " + "; ".join(m.describe() for m in firsts) if firsts else "; no lasting mismatch")]


def format_verify(v, note: str = "") -> str:
    """The verify report as lines for people; ``note`` says where the control came from."""
    lines = [f"control: {v.control}" + (f" ({note})" if note else ""), "residuals (recomputed from the arrays):"]
    for k, val in v.residuals.items():
        mark = "" if k not in v.residuals_within else ("  ok" if v.residuals_within[k] else "  OUT OF TOLERANCE")
        lines.append(f"  {k:<30} {val:11.3g}{mark}")
    for c, rep in v.replays.items():
        lines += _replay_lines(rep, f"MuJoCo replay, {c}" + (", checked" if c == v.control else ", for comparison"))
    loc = v.local.summary()
    if loc["segments"]:
        b, j = loc["base_error_per_L"], loc["joint_error"]
        lines += [f"MuJoCo local replays, {loc['control']}: {loc['segments']} of {loc['horizon_s']:.3g} s, each from the "
                  "plan's own state (separates the plan's errors from the gait's open-loop instability):",
                  f"  base error / L      median {b['median']:.3f}, 90% {b['p90']:.3f}, max {b['max']:.3f} "
                  f"(the base moved {loc['base_moved_per_L']['median']:.3f} L per replay)",
                  f"  joint error         median {j['median']:.3f}, 90% {j['p90']:.3f}, max {j['max']:.3f} rad"]
    if v.perturbed:
        lines.append(f"MuJoCo replays with model error, {v.control} (the control is not told):")
        for p in v.perturbed:
            r = p.replay
            extra = f", push impulse {float(np.linalg.norm(r.push_impulse)):.3g} N s" if p.perturbation.push_bw else ""
            lines.append(f"  {p.perturbation.name:<18} {100 * r.distance_ratio:6.1f}% of the distance, "
                         + (f"fell at {r.fell_at:.3f} s" if r.fell else "no fall")
                         + f", max joint error {r.max_joint_error:.3f} rad{extra}"
                         + (f", contacts as planned {100 * r.contact_agreement:.0f}%"
                            if np.isfinite(r.contact_agreement) else ""))
    lines.append("checks:")
    width = max(10, *(len(c.name) for c in v.checks))
    for c in v.checks:
        mark = ("PASS" if c.ok else "FAIL") if c.gate else ("info" if c.ok else "INFO")
        lines.append(f"  {mark} {c.name:<{width}} {c.detail}")
    unperturbed_ok = all(c.ok for c in v.checks if c.gate and not c.name.startswith("perturb:"))
    lines.append(f"verified ({v.control})" if v.verifies else f"NOT verified ({v.control}): failed "
                 + ", ".join(v.failed)
                 + ("; passes unperturbed" if unperturbed_ok else
                    "; locally consistent (the full replay drifts off an open-loop-unstable gait)"
                    if v.locally_consistent else ""))
    return "\n".join(lines)


def run_verify(args) -> int:
    from dataclasses import replace

    from sim_playback.replay import ReplaySettings, plan_settings, verify

    traj, report = _load(args)
    morph = _morph(args, traj, report)
    _, mu = plan_settings(traj, report, morph)
    s = ReplaySettings(mu=mu)
    for name in ("kp", "kd", "dt", "mu", "contact_timeconst"):
        v = getattr(args, name)
        if v is not None:
            if not (v > 0 and math.isfinite(v)):
                print(f"gaitforge verify: error: --{name.replace('_', '-')} {v!r}: must be a positive number",
                      file=sys.stderr)
                return exitcodes.BAD_INPUT
            s = replace(s, **{name: v})
    if args.json and args.json.is_dir():
        print(f"gaitforge verify: error: --json {args.json}: is a folder; name a file (e.g. {args.json / 'verify.json'})",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    if args.json and not args.json.parent.is_dir():
        print(f"gaitforge verify: error: --json {args.json}: folder {args.json.parent} does not exist",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    loops = args.loops if args.loops is not None else 1
    if not 1 <= loops <= 100:
        print(f"gaitforge verify: error: --loops {loops}: must be a whole number of periods from 1 to 100",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    if loops > 1 and (traj.task != "cycle" or traj.turns):
        what = "a reach" if traj.task != "cycle" else "a turning cycle (its loop turns the reference; not replayed)"
        print(f"gaitforge verify: note: --loops {loops} is for a straight cycle; {what}: one replay of the plan",
              file=sys.stderr)
    gains, gains_path = _gains(args)
    if args.control == "feedback" and gains is None:
        print(f"gaitforge verify: error: --control feedback: no {args.trajectory.with_name('gains.npz')} "
              "(give --gains PATH)", file=sys.stderr)
        return exitcodes.BAD_INPUT
    control = args.control or ("feedback" if gains is not None else "pd")
    if gains is None:
        note = "no gains.npz beside the plan: joint PD" if args.control is None else "asked; no feedback law"
    else:
        note = (f"feedback law {gains_path}" if control == "feedback"
                else f"asked; feedback law {gains_path} for comparison")
    try:
        v = verify(traj, morph, report, replace(s, control=control), gains=gains, perturb=args.perturb, loops=loops)
    except GainsMismatchError as e:
        raise GainsMismatchError(f"{gains_path}: {e}") from None
    if args.json:                       # first: the record survives a reader that closes the pipe early
        d = v.to_dict() | {"gains_file": str(gains_path) if gains_path else None, "control_note": note}
        tmp = args.json.with_name(args.json.name + ".part")
        tmp.write_text(json.dumps(d, indent=2, allow_nan=False) + "\n")
        tmp.replace(args.json)
    T = traj.terrain_model()
    if not T.is_flat:         # the plan's own ground, stored in trajectory.npz (a map file changed since does not count)
        print(f"terrain: {T.describe()}, the plan's own (stored with it), simulated the same in MuJoCo")
    print(format_verify(v, note))
    return exitcodes.OK if v.verifies else exitcodes.VERIFY_FAILED
