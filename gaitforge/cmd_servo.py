"""Sub-commands ``schedule``, ``play`` and ``mockbus`` (servo playback)."""
from __future__ import annotations

import math
import signal
import sys
import threading
from pathlib import Path

from gaitforge import exitcodes
from hw_export.errors import HardwareFault, PlaybackInterrupted, PreflightError, ServoMapError
from planner.schedule import DEFAULT_RATE_HZ, ScheduleError
from planner.trajectory import TrajectoryFileError

ERRORS = [
    (ScheduleError, exitcodes.BAD_INPUT),
    (TrajectoryFileError, exitcodes.BAD_INPUT),
    (ServoMapError, exitcodes.BAD_INPUT),
    (PreflightError, exitcodes.PREFLIGHT_REFUSED),
    (HardwareFault, exitcodes.HARDWARE_FAULT),
    (PlaybackInterrupted, exitcodes.INTERRUPTED),
]


def register(sub) -> None:
    p = sub.add_parser("schedule", help="resample a trajectory to a uniform-rate schedule CSV")
    p.add_argument("trajectory", help="DIR/trajectory.npz")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"frame rate (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--loops", type=int, default=1, metavar="N", help="repeat a cycle plan N times")
    p.add_argument("--out", default=None, help="output CSV (default: schedule.csv beside the trajectory)")
    p.set_defaults(func=cmd_schedule)

    p = sub.add_parser("play", help="stream a schedule to Dynamixel servos")
    p.add_argument("schedule", help="schedule.csv")
    p.add_argument("--servos", required=True, help="servos.toml")
    p.add_argument("--port", default=None, help="serial port (overrides servos.toml)")
    p.add_argument("--dry-run", action="store_true", help="pre-flight and timing only; no port opened")
    p.add_argument("--log", default=None, help="log CSV (default runs/play-<UTC time>.csv)")
    p.add_argument("--ramp", type=float, default=None, metavar="S", help="ramp time to frame 0 (s)")
    p.add_argument("--mock", action="store_true",
                   help="play on an in-process emulated bus built from servos.toml (no hardware)")
    p.add_argument("--realtime", action="store_true",
                   help="stream under SCHED_FIFO when permitted (Linux, CAP_SYS_NICE)")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("mockbus", help="emulate the servos of servos.toml on a pseudo-terminal")
    p.add_argument("--servos", required=True, help="servos.toml")
    p.add_argument("--no-pace", action="store_true", help="do not pace bytes at the baud rate")
    p.add_argument("--tau", type=float, default=0.02, metavar="S", help="position response time constant")
    p.add_argument("--realtime", action="store_true",
                   help="run the emulator thread under SCHED_FIFO when permitted (as real servos never wait)")
    p.set_defaults(func=cmd_mockbus)


def cmd_schedule(args) -> int:
    from planner.schedule import from_trajectory
    from planner.trajectory import Trajectory

    from planner.trajectory import load_report

    traj = Trajectory.load(args.trajectory)
    report = load_report(args.trajectory)
    if report and not report.get("converged", False):
        print(f"gaitforge schedule: warning: {args.trajectory} is a plan that did not converge "
              f"({report.get('status', 'unknown status')}); its motion may not be physically possible",
              file=sys.stderr)
    sched = from_trajectory(traj, rate_hz=args.rate, loops=args.loops)
    out = Path(args.out) if args.out else Path(args.trajectory).with_name("schedule.csv")
    sched.write_csv(out)
    print(f"{out}: {sched.n_frames} frames, {len(sched.joint_names)} joints, {sched.rate_hz:.6g} Hz, "
          f"{sched.duration:.3f} s" + (f" ({args.loops} loops)" if args.loops > 1 else ""))
    return exitcodes.OK




def cmd_play(args) -> int:
    from hw_export.servomap import load_servo_map
    from hw_export.stream import dry_run
    from planner.schedule import Schedule

    if args.ramp is not None and not (math.isfinite(args.ramp) and 0 <= args.ramp <= 600):
        print(f"gaitforge play: error: --ramp {args.ramp!r}: must be a number of seconds from 0 to 600",
              file=sys.stderr)
        return exitcodes.BAD_INPUT
    smap = load_servo_map(args.servos)
    sched = Schedule.read_csv(args.schedule)
    if args.dry_run:
        print(dry_run(sched, smap).text())
        return exitcodes.OK
    # Ctrl-C and SIGTERM (kill, systemd stop) set an event that the player checks at every frame
    # boundary, then takes the safe stop: torque off, log kept. A second Ctrl-C interrupts at once.
    stop = threading.Event()

    def request_stop(signum, _frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.reason = "SIGTERM" if signum == signal.SIGTERM else "Ctrl-C"
        stop.set()

    in_main = threading.current_thread() is threading.main_thread()
    old = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    try:
        return _play(args, smap, sched, stop)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _play(args, smap, sched, stop=None) -> int:
    from hw_export.mockbus import MockBus
    from hw_export.stream import play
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
    return exitcodes.OK


def cmd_mockbus(args) -> int:
    from hw_export.mockbus import MockBus
    from hw_export.servomap import load_servo_map

    smap = load_servo_map(args.servos)
    if not (math.isfinite(args.tau) and args.tau > 0):
        print(f"gaitforge mockbus: error: --tau {args.tau!r}: must be a positive number of seconds", file=sys.stderr)
        return exitcodes.BAD_INPUT
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        with MockBus.from_servo_map(smap, pace=not args.no_pace, tau_s=args.tau,
                                    realtime=args.realtime) as bus:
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
    return exitcodes.OK
