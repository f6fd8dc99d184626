"""``gaitforge export DIR/trajectory.npz --out run.glb|run.gltf|run.bvh``: an animated skeleton for
Blender, game engines and motion tools."""
from __future__ import annotations

from pathlib import Path

from gaitforge import exitcodes
from planner.trajectory import Trajectory, TrajectoryFileError, load_report
from sim_playback.errors import OutputFormatError, SimPlaybackError
from urdf_io import MorphologyError, load_character

FORMATS = (".glb", ".gltf", ".bvh")
ERRORS = [(TrajectoryFileError, exitcodes.BAD_INPUT), (MorphologyError, exitcodes.BAD_INPUT),
          (SimPlaybackError, exitcodes.BAD_INPUT)]


def register(sub) -> None:
    p = sub.add_parser("export", help="the plan as an animated skeleton: glTF (.glb/.gltf, with a skinned capsule "
                       "mesh) or BVH")
    p.add_argument("trajectory", type=Path, help="DIR/trajectory.npz or the plan folder DIR")
    p.add_argument("--out", type=Path, help="run.glb | run.gltf | run.bvh (default DIR/animation.glb)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30; a cycle rounds it so "
                   "that its period is a whole number of frames)")
    p.add_argument("--loops", type=int, default=1, help="a cycle: periods to export, the base's advance "
                   "accumulated (default 1)")
    p.add_argument("--character", help="character file (default: the one recorded in the trajectory)")
    p.set_defaults(func=run_export)


def plan_metadata(traj: Trajectory, report: dict) -> dict:
    """What the glTF carries about the plan (plain JSON)."""
    settings = report.get("settings", {}) if isinstance(report.get("settings"), dict) else {}
    dist = report.get("distance_m", float(traj.base_pos[-1, 0] - traj.base_pos[0, 0]))
    return {
        "character": str(report.get("character") or Path(traj.character).stem),
        "character_source": str(traj.character),
        "task": traj.task, "mode": traj.mode,
        "distance_m": float(dist),
        "distance_requested_m": settings.get("distance") if traj.task == "reach" else None,
        "speed_m_s": settings.get("speed") if traj.task == "cycle" else None,
        "converged": report.get("converged"),          # None: no report.json beside the plan
        "plan_duration_s": float(traj.t[-1]), "plan_nodes": int(len(traj.t)),
        "mass_kg": float(traj.mass),
    }


def run_export(args) -> int:
    from planner.dynamics import get_dynamics
    from sim_playback.skeleton_pose import skeleton_pose

    if args.trajectory.is_dir():
        args.trajectory = args.trajectory / "trajectory.npz"
    out = args.out or args.trajectory.with_name("animation.glb")
    ext = out.suffix.lower()
    if ext not in FORMATS:
        raise OutputFormatError(f"--out {out}: use .glb, .gltf or .bvh")
    traj = Trajectory.load(args.trajectory)
    report = load_report(args.trajectory)
    from gaitforge.plan_character import plan_character

    morph = load_character(args.character or plan_character(traj.character, args.trajectory))
    pose = skeleton_pose(traj, get_dynamics(morph, traj.mode), fps=args.fps, loops=args.loops)
    meta = plan_metadata(traj, report)
    name = meta["character"]
    if ext == ".bvh":
        from sim_playback.bvh_export import write_bvh

        path = write_bvh(pose, out)
    else:
        from sim_playback.gltf_export import write_gltf

        meta["animation"] = f"{name} {traj.task}"
        path = write_gltf(pose, out, meta, name=name)
    moved = float(pose.world_pos[-1, 0, 0] - pose.world_pos[0, 0, 0])
    span = "" if pose.cycle else f" for the plan's {traj.t[-1]:.3f} s"
    loop = (f", {pose.loops} loop{'s' if pose.loops > 1 else ''} of the cycle (seamless; its {traj.t[-1]:.3f} s "
            f"period is a whole number of frames)") if pose.cycle else ""
    print(f"wrote {path}: {len(pose.names)} bones, {pose.n_frames} frames at {1 / pose.frame_time:.3f} fps "
          f"({pose.duration:.3f} s of animation{span}){loop}; the base moves {moved:.3f} m"
          + ("" if meta["converged"] is not False else "; note: the plan did NOT converge"))
    if pose.cycle and pose.loop_gap > 1e-4:
        print(f"note: the cycle does not close: its last node is {pose.loop_gap:.3g} (rad or m) from its first, "
              "so each loop jumps by that much")
    return exitcodes.OK
