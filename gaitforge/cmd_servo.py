"""Sub-commands ``schedule``, ``play`` and ``mockbus`` (servo playback)."""
from __future__ import annotations

import math
import signal
import sys
import threading
from pathlib import Path

from gaitforge import exitcodes
from hw_export.errors import HardwareFault, PlaybackInterrupted, PreflightError, ServoMapError
from sim_playback.errors import SimPlaybackError
from planner.schedule import DEFAULT_RATE_HZ, ScheduleError
from planner.trajectory import TrajectoryFileError

ERRORS = [
    (ScheduleError, exitcodes.BAD_INPUT),
    (TrajectoryFileError, exitcodes.BAD_INPUT),
    (ServoMapError, exitcodes.BAD_INPUT),
    (PreflightError, exitcodes.PREFLIGHT_REFUSED),
    (HardwareFault, exitcodes.HARDWARE_FAULT),
    (PlaybackInterrupted, exitcodes.INTERRUPTED),
    (SimPlaybackError, exitcodes.BAD_INPUT),
]


def register(sub) -> None:
    p = sub.add_parser("schedule", help="resample a trajectory to a uniform-rate schedule CSV")
    p.add_argument("trajectory", help="DIR/trajectory.npz, or the plan's folder DIR")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"frame rate (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--loops", type=int, default=1, metavar="N", help="repeat a cycle plan N times")
    p.add_argument("--out", default=None, help="output CSV (default: schedule.csv beside the trajectory)")
    p.set_defaults(func=cmd_schedule)

    p = sub.add_parser("play", help="stream a schedule to Dynamixel servos")
    p.add_argument("schedule", help="schedule.csv")
    p.add_argument("--servos", required=True, help="servos.toml, or a character (folder or bundled name) that has one")
    p.add_argument("--port", default=None, help="serial port (overrides servos.toml)")
    p.add_argument("--dry-run", action="store_true", help="pre-flight and timing only; no port opened")
    p.add_argument("--log", default=None, help="log CSV (default runs/play-<UTC time>.csv)")
    p.add_argument("--ramp", type=float, default=None, metavar="S", help="ramp time to frame 0 (s)")
    p.add_argument("--mock", action="store_true",
                   help="play on an in-process emulated bus built from servos.toml (no hardware)")
    p.add_argument("--realtime", action="store_true",
                   help="stream under SCHED_FIFO when permitted (Linux, CAP_SYS_NICE)")
    sim = p.add_argument_group("simulated robot (--sim)")
    sim.add_argument("--sim", action="store_true",
                     help="play on an in-process emulated bus whose servos drive a MuJoCo model of the robot "
                          "through the Dynamixel actuator model (needs --plan or --character)")
    sim.add_argument("--plan", type=Path, metavar="DIR", help="--sim: the plan the schedule was made from: its robot, "
                     "its starting state (default ramp 0 s), its distance and its feedback law")
    sim.add_argument("--character", help="--sim without --plan: this robot, standing still in its initial pose")
    sim.add_argument("--feedback", nargs="?", const="full", choices=("full", "joints"),
                     help="--sim --plan: run the plan's feedback law (DIR/gains.npz) on the host, in current mode, "
                          "from every servo's feedback each frame; 'full' (default) adds the base state from the "
                          "simulation (an ideal estimator), 'joints' takes the base to be on its reference")
    sim.add_argument("--sim-plane", choices=("sagittal", "3d"), help="--sim: hold the robot's base in the plan's "
                     "sagittal plane (default for a sagittal plan, as the plan assumes) or leave it free in 3d")
    sim.add_argument("--animation", type=Path, metavar="GIF",
                     help="--sim: animation of the simulated robot (default: the log's name with .gif)")
    sim.add_argument("--no-animation", action="store_true", help="--sim: no animation")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("mockbus", help="emulate the servos of servos.toml on a pseudo-terminal")
    p.add_argument("--servos", required=True, help="servos.toml, or a character (folder or bundled name) that has one")
    p.add_argument("--no-pace", action="store_true", help="do not pace bytes at the baud rate")
    p.add_argument("--tau", type=float, default=0.02, metavar="S", help="position response time constant")
    p.add_argument("--latency-ms", type=float, default=0.0, metavar="MS",
                   help="hold every reply this long, as a USB adapter's latency timer does (default 0)")
    p.add_argument("--realtime", action="store_true",
                   help="run the emulator thread under SCHED_FIFO when permitted (as real servos never wait)")
    p.add_argument("--sim", metavar="CHARACTER", help="the servos drive a MuJoCo model of CHARACTER (standing "
                   "still in its initial pose until every servo has torque on) through the actuator model")
    p.add_argument("--plan", type=Path, metavar="DIR", help="with --sim: start in this plan's state instead")
    p.add_argument("--animation", type=Path, metavar="GIF", help="with --sim: write an animation on exit")
    p.set_defaults(func=cmd_mockbus)


def cmd_schedule(args) -> int:
    from planner.schedule import from_trajectory
    from planner.trajectory import Trajectory

    from planner.trajectory import load_report, unconverged_reason

    if Path(args.trajectory).is_dir():        # a plan's folder, as verify, animate, plot and export take
        args.trajectory = str(Path(args.trajectory) / "trajectory.npz")
    traj = Trajectory.load(args.trajectory)
    report = load_report(args.trajectory)
    why = unconverged_reason(report) if report else ""
    if why:
        print(f"gaitforge schedule: warning: {args.trajectory} is a plan that did not converge ({why}); its motion "
              "may not be physically possible", file=sys.stderr)
    sched = from_trajectory(traj, rate_hz=args.rate, loops=args.loops)
    out = Path(args.out) if args.out else Path(args.trajectory).with_name("schedule.csv")
    sched.write_csv(out)
    print(f"{out}: {sched.n_frames} frames, {len(sched.joint_names)} joints, {sched.rate_hz:.6g} Hz, "
          f"{sched.duration:.3f} s" + (f" ({args.loops} loops)" if args.loops > 1 else ""))
    return exitcodes.OK




def cmd_play(args) -> int:
    from gaitforge.servo_maps import load_servo_map
    from hw_export.stream import StopSignal, dry_run
    from planner.schedule import Schedule

    if args.ramp is not None and not (math.isfinite(args.ramp) and 0 <= args.ramp <= 600):
        print(f"gaitforge play: error: --ramp {args.ramp!r}: must be a number of seconds from 0 to 600",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    why = _check_sim_args(args)
    if why:
        print(f"gaitforge play: error: {why}", file=sys.stderr)
        return exitcodes.BAD_INPUT
    smap = load_servo_map(args.servos)
    sched = Schedule.read_csv(args.schedule)
    if args.dry_run:
        print(dry_run(sched, smap).text())
        return exitcodes.OK
    if args.log and Path(args.log).exists():
        print(f"gaitforge play: warning: {args.log} exists: overwriting it and its .summary.json", file=sys.stderr)
    # Ctrl-C and SIGTERM (kill, systemd stop) set an event that the player checks at every frame
    # boundary and before torque-on, then takes the safe stop: torque off, log kept. A second one before
    # that stop has begun interrupts at once; once it has begun, none interrupts it (StopSignal).
    stop = StopSignal()
    in_main = threading.current_thread() is threading.main_thread()
    old = {sig: signal.signal(sig, stop.on_signal) for sig in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    try:
        try:
            return _play(args, smap, sched, stop)
        except PlaybackInterrupted as e:     # reported here, while further signals are still only counted
            print(f"gaitforge play: error: {e}", file=sys.stderr, flush=True)
            if _is_the_command():
                # the command was stopped by a signal and has reported; it ends now, before the handlers
                # are put back: Python's teardown takes tens of ms, and the rest of a burst of signals (or
                # a second Ctrl-C just after the safe stop) would end it by SIGINT/SIGTERM, not exit 4
                from gaitforge.cli import _exit_now
                _exit_now(exitcodes.INTERRUPTED)
            return exitcodes.INTERRUPTED
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _is_the_command() -> bool:
    """True when this process is the ``gaitforge`` command itself (its ``__main__`` runs gaitforge's
    ``main``), not a program or a test that calls ``main`` in-process."""
    from gaitforge.cli import main
    top = sys.modules.get("__main__")
    spec = getattr(top, "__spec__", None)
    return getattr(top, "main", None) is main or getattr(spec, "name", None) in ("gaitforge.cli", "gaitforge.__main__")


def _check_sim_args(args) -> str | None:
    """A one-line reason when the --sim options do not fit together (None when they do)."""
    sim_only = [n for n in ("plan", "character", "feedback", "animation", "sim_plane") if getattr(args, n) is not None]
    if args.no_animation:
        sim_only.append("no_animation")
    if not args.sim:
        if sim_only:
            return f"--{sim_only[0].replace('_', '-')} needs --sim"
        if args.mock and args.port:
            return "--mock plays on its own emulated bus: drop --port"
        return None
    if args.mock:
        return "--sim and --mock: choose one (--sim is the mock bus with a simulated robot behind it)"
    if args.port:
        return "--sim plays on its own emulated bus: drop --port"
    if args.plan is None and args.character is None:
        return "--sim needs the robot: give --plan DIR (the plan the schedule was made from) or --character NAME"
    if args.feedback and args.plan is None:
        return "--feedback needs --plan DIR (its gains.npz is the law)"
    if args.animation is not None and args.no_animation:
        return "--animation and --no-animation: choose one"
    if args.animation is not None and args.animation.suffix.lower() not in (".gif", ".mp4"):
        return f"--animation {args.animation}: use .gif or .mp4"
    return None


def _play(args, smap, sched, stop=None) -> int:
    from hw_export.mockbus import MockBus
    from hw_export.stream import play
    if args.sim:
        return _play_sim(args, smap, sched, stop)
    if args.mock:
        # the emulator thread shares this process's GIL with the SDK's busy-wait for replies: a short
        # switch interval keeps its replies prompt (restored afterwards)
        old = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        try:
            with MockBus.from_servo_map(smap) as bus:
                print(f"mock bus on {bus.path}", file=sys.stderr)
                summary = play(sched, smap, port=bus.path, log_path=args.log, ramp_s=args.ramp,
                               realtime=args.realtime, stop=stop)
        finally:
            sys.setswitchinterval(old)
    else:
        from hw_export.preflight import usb_latency_warning
        warning = usb_latency_warning(args.port or smap.port or "")
        if warning:
            print(f"gaitforge play: warning: {warning}", file=sys.stderr)
        summary = play(sched, smap, port=args.port, log_path=args.log, ramp_s=args.ramp,
                       realtime=args.realtime, stop=stop)
    print(summary.text())
    if summary.slow_motion:
        return _slow_motion(summary)
    return exitcodes.OK


def _slow_motion(summary) -> int:
    print(f"gaitforge play: the playback ran in slow motion (at {summary.pace:.0%} of the schedule's pace): exit "
          f"{exitcodes.HARDWARE_FAULT}", file=sys.stderr)
    return exitcodes.HARDWARE_FAULT


def _play_sim(args, smap, sched, stop=None) -> int:
    """``play --sim``: the schedule on an emulated bus whose servos drive a MuJoCo robot."""
    from hw_export.hostlaw import HostFeedbackLaw
    from hw_export.mockbus import MockBus
    from hw_export.preflight import plan_playback
    from hw_export.stream import default_log_path, play
    from gaitforge.simbus import FrameClock, SimInputError, build_rig, sim_servo_map, summarise, write_summary

    smap = sim_servo_map(smap)
    if args.feedback:
        smap = smap.replace(mode="current", torque_feedforward=False)
    rig = build_rig(smap, character=args.character, plan_dir=args.plan, supply_voltage_v=smap.supply_v,
                    plane=args.sim_plane)
    missing = [j for j in sched.joint_names if j not in rig.plant.joint_names and j not in smap.ignore]
    if missing:
        raise SimInputError(f"{args.schedule}: joint '{missing[0]}' of the schedule is not a moving joint of the "
                            f"simulated robot (its joints: {', '.join(rig.plant.joint_names)})")
    log = Path(args.log) if args.log else default_log_path()
    animation = None if args.no_animation else (args.animation or log.with_suffix(".gif"))
    ramp = args.ramp if args.ramp is not None else (0.0 if args.plan is not None else None)
    law, control = None, "servo position control" + (", torque feed-forward in the goals"
                                                       if smap.torque_feedforward else "")
    if args.feedback:
        if rig.gains is None:
            raise SimInputError(f"--feedback: no feedback law beside the plan ({Path(args.plan) / 'gains.npz'})")
        tr = rig.traj
        servo_joints = tuple(s.joint for s in plan_playback(sched, smap).servos)
        control = "host feedback law in current mode" + (", base state from the simulation"
                                                          if args.feedback == "full" else ", joints only")
    clock = FrameClock(sched.n_frames)
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)          # the emulator thread answers promptly (as in --mock)
    try:
        with MockBus.from_servo_map(smap, backend=rig.servos, realtime=args.realtime) as bus:
            if args.feedback:
                def base_state():
                    with bus.lock:
                        return rig.plant.base_state()
                law = HostFeedbackLaw(rig.gains, servo_joints, period_s=float(tr.t[-1]),
                                      advance={tr.q_names[0]: float(tr.q[-1, 0] - tr.q[0, 0])},
                                      base_state=base_state if args.feedback == "full" else None)
            print(f"simulated bus on {bus.path}: {rig.plant.morph.name} in MuJoCo, {control}", file=sys.stderr)
            try:
                summary = play(sched, smap, port=bus.path, log_path=log, ramp_s=ramp, realtime=args.realtime,
                               stop=stop, on_tick=clock, law=law)
            except (HardwareFault, PlaybackInterrupted):
                bus.stop()
                sim = summarise(rig, clock, sched, control, None)   # what the robot did until the stop
                write_summary(sim, log)
                print(sim.text(), file=sys.stderr)
                raise
    finally:
        sys.setswitchinterval(old)
    print(summary.text(), flush=True)
    sim = summarise(rig, clock, sched, control, animation, quiet=False, late_max_ms=summary.lateness_max_ms,
                    realtime=summary.realtime)
    write_summary(sim, log)
    print(sim.text())
    if sim.fell:                # the playback itself went through; what it drove did not stay up
        print(f"gaitforge play: the simulated robot fell ({sim.fell_reason}): exit {exitcodes.VERIFY_FAILED}, as a "
              "failed verify", file=sys.stderr)
        return exitcodes.VERIFY_FAILED
    if summary.slow_motion:     # the host's load, not a bus: the simulated robot runs on the bus's clock
        print(f"gaitforge play: note: the playback ran at {summary.pace:.0%} of the schedule's pace; under --sim that "
              "is this machine's load (the simulated robot ran on the bus's clock), so it does not fail the run",
              file=sys.stderr)
    return exitcodes.OK


def cmd_mockbus(args) -> int:
    from hw_export.mockbus import MockBus
    from gaitforge.servo_maps import load_servo_map

    smap = load_servo_map(args.servos)
    if not (math.isfinite(args.tau) and args.tau > 0):
        print(f"gaitforge mockbus: error: --tau {args.tau!r}: must be a positive number of seconds", file=sys.stderr)
        return exitcodes.BAD_INPUT
    if not (math.isfinite(args.latency_ms) and 0 <= args.latency_ms <= 1000):
        print(f"gaitforge mockbus: error: --latency-ms {args.latency_ms!r}: must be a number of ms from 0 to 1000",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    rig = None
    if args.sim is None and (args.plan is not None or args.animation is not None):
        print(f"gaitforge mockbus: error: --{'plan' if args.plan is not None else 'animation'} needs --sim CHARACTER",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    if args.sim is not None:
        from gaitforge.simbus import build_rig

        rig = build_rig(smap, character=args.sim, plan_dir=args.plan, supply_voltage_v=smap.supply_v)
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        with MockBus.from_servo_map(smap, pace=not args.no_pace, tau_s=args.tau, realtime=args.realtime,
                                    backend=rig.servos if rig else None, latency_s=args.latency_ms / 1e3) as bus:
            print(bus.path, flush=True)
            ids = ", ".join(str(i) for i in bus.ids)
            print(f"mockbus: servos {ids} at {smap.baudrate} baud on {bus.path} "
                  f"(pass it as --port); Ctrl-C to stop", file=sys.stderr, flush=True)
            try:
                while not stop.wait(0.2):
                    pass
            except KeyboardInterrupt:
                pass
    finally:
        signal.signal(signal.SIGTERM, old)
    if rig is not None:
        from gaitforge.simbus import simulated_run_text

        print(simulated_run_text(rig, args.animation), file=sys.stderr)
    return exitcodes.OK
