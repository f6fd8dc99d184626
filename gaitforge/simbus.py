"""Wiring of the simulated servo bus: a MuJoCo robot (sim_playback.servo_sim) behind the mock bus's
emulated servos (hw_export.simservos), and what ``play --sim`` reports about it.

This is the only place that joins the two: hw_export never imports MuJoCo and sim_playback never
imports hw_export.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from gaitforge.cmd_sim import with_armature
from hw_export.errors import ServoMapError
from hw_export.servomap import ServoMap

SIM_DT = 5e-4          # s, the physics step (as a replay's)
GIF_FPS = 20.0         # frames per second of the animation (a GIF plays 10 ms multiples exactly)
# ms, the player's read-timeout margin on the simulated bus (timeout = 2 x this + 2 ms per attempt). A
# real servo answers in microseconds; the simulated one answers after the physics has caught up with the
# bus clock, which on a loaded machine took 134 ms once (a 16 ms margin gives 3 attempts of 34 ms: the
# player then stopped on "servo not answering", a fault of the simulator, not of a servo). A stall shows
# as a late frame in the summary instead.
SIM_LATENCY_MS = 250.0


class SimInputError(ServoMapError):
    """``--sim`` cannot be set up from what was given (no robot, a plan that does not fit the servos)."""


@dataclass
class SimRig:
    """A simulated robot and its servos: ``plant`` (sim_playback.servo_sim.ServoPlant), ``servos``
    (hw_export.simservos.SimulatedServos), the plan it came from (or None)."""

    plant: object
    servos: object
    traj: object = None
    report: dict | None = None
    gains: object = None


def sim_servo_map(smap: ServoMap) -> ServoMap:
    """``smap`` as the player should use it on the simulated bus: read timeouts that wait for the physics
    (see SIM_LATENCY_MS); everything else unchanged."""
    return smap.replace(latency_ms=max(float(smap.latency_ms), SIM_LATENCY_MS))


def load_plan(plan_dir: Path):
    """(Trajectory, report, Gains or None) of a plan folder or its trajectory.npz."""
    from planner.gains import Gains
    from planner.trajectory import Trajectory, load_report

    p = Path(plan_dir)
    path = p / "trajectory.npz" if p.is_dir() else p
    traj = Trajectory.load(path)
    report = load_report(path)
    g = path.with_name("gains.npz")
    return traj, report, (Gains.load(g) if g.is_file() else None)


def build_rig(smap: ServoMap, *, character: str | None = None, plan_dir: Path | None = None,
              supply_voltage_v: float | None = None, plane: str | None = None) -> SimRig:
    """The robot for ``--sim``: the plan's (starting in the plan's state at t = 0) when ``plan_dir`` is
    given, else ``character`` standing still in its initial pose."""
    from hw_export.simservos import SimulatedServos
    from sim_playback.replay import plan_settings
    from sim_playback.servo_sim import ServoPlant
    from urdf_io import load_character

    traj = report = gains = None
    if plan_dir is not None:
        traj, report, gains = load_plan(plan_dir)
        from gaitforge.plan_character import plan_character

        morph = with_armature(load_character(character or plan_character(traj.character,
                                                                         Path(plan_dir) / "trajectory.npz")), report)
        _, mu = plan_settings(traj, report, morph)
        if plane == "sagittal" and traj.mode == "3d":
            raise SimInputError("--sim-plane sagittal: the plan is a 3d plan; it cannot be held in a plane")
        if plane == "3d" and traj.mode == "sagittal":
            from sim_playback.servo_sim import sagittal_in_3d
            plant = ServoPlant.from_plan(morph, sagittal_in_3d(traj), mu=mu, dt=SIM_DT)
        else:
            plant = ServoPlant.from_plan(morph, traj, mu=mu, dt=SIM_DT)
    elif character is not None:
        morph = load_character(character)
        plant = ServoPlant.standing(morph, plane, dt=SIM_DT)
    else:
        raise SimInputError("--sim needs the robot: give --plan DIR (the plan the schedule was made from) "
                            "or --character NAME")
    servos = SimulatedServos(smap, plant, supply_voltage_v=supply_voltage_v)
    return SimRig(plant=plant, servos=servos, traj=traj, report=report, gains=gains)


@dataclass(frozen=True)
class SimSummary:
    """What the simulated robot did while the schedule played (simulated time, s; metres)."""

    played_s: float
    distance_m: float
    planned_distance_m: float | None
    fell: bool
    fell_at_s: float | None              # from the first frame
    fell_reason: str
    touched: tuple[tuple[str, float], ...]
    servos: tuple                        # hw_export.simservos.ServoStats
    steps: int
    max_catch_up_ms: float
    lost_s: float
    control: str
    animation: str | None = None
    late_max_ms: float | None = None     # the latest frame (the player's figure): the robot felt it too
    realtime: bool = False               # the player streamed under SCHED_FIFO

    @property
    def distance_ratio(self) -> float | None:
        if not self.planned_distance_m:
            return None
        return self.distance_m / self.planned_distance_m

    def to_dict(self) -> dict:
        return {"played_s": self.played_s, "distance_m": self.distance_m, "planned_distance_m": self.planned_distance_m,
                "distance_ratio": self.distance_ratio, "fell": self.fell, "fell_at_s": self.fell_at_s,
                "fell_reason": self.fell_reason, "touched": [list(t) for t in self.touched],
                "servos": [s.to_dict() for s in self.servos], "physics_steps": self.steps,
                "max_catch_up_ms": self.max_catch_up_ms, "lost_s": self.lost_s, "control": self.control,
                "late_max_ms": self.late_max_ms, "realtime": self.realtime, "animation": self.animation}

    def text(self) -> str:
        lines = [f"simulated robot ({self.control}): {self.played_s:.2f} s played, walked {self.distance_m:+.3f} m"
                 + (f" of {self.planned_distance_m:+.3f} m planned ({100 * self.distance_ratio:.1f}%)"
                    if self.distance_ratio is not None else ""),
                 "  fell: " + (f"yes, {self.fell_at_s:.2f} s after the first frame ({self.fell_reason})"
                               if self.fell else "no")
                 + ("; limbs on the ground: " + ", ".join(f"{b} at {t:.2f} s" for b, t in self.touched)
                    if self.touched else ""),
                 "  per servo: peak current / heat proxy I^2 R dt (R = rated voltage / stall current, 5.2 ohm for "
                 "an XM430-W350) / peak torque / time at the PWM limit:"]
        for s in self.servos:
            lines.append(f"    {s.joint:<18} id {s.id:>3}  {s.peak_current_a:5.2f} A  {s.heat_j:7.2f} J  "
                         f"{s.peak_torque_nm:5.2f} N m  {s.saturated_s:6.2f} s")
        lines.append(f"  physics: {self.steps} steps of {SIM_DT * 1e3:g} ms locked to the bus clock (longest "
                     f"catch-up {self.max_catch_up_ms:.1f} ms" + (f", {self.lost_s:.2f} s not simulated" if self.lost_s else "")
                     + ")" + (f"; animation: {self.animation}" if self.animation else ""))
        if self.late_max_ms is not None and self.late_max_ms > 20.0:
            lines.append(f"  WARNING: a frame went out {self.late_max_ms:.0f} ms late and the simulated robot, on the "
                         "bus's clock, went that long without it: a busy machine, not the robot"
                         + ("" if self.realtime else " (try --realtime)"))
        return "\n".join(lines)


class FrameClock:
    """``on_tick`` for the player: when the first and the last play frame went out (monotonic s)."""

    def __init__(self, n_frames: int, chain=None):
        self.n = n_frames
        self.first: float | None = None
        self.last: float | None = None
        self.chain = chain

    def __call__(self, k, bus):
        now = time.monotonic()
        if self.first is None:
            self.first = now
        self.last = now
        if self.chain is not None:
            self.chain(k, bus)


def summarise(rig: SimRig, clock: FrameClock, schedule, control: str, animation: Path | None,
              quiet: bool = True, late_max_ms: float | None = None, realtime: bool = False) -> SimSummary:
    """The playback window of the simulated run: from the first frame to the last frame plus a period."""
    plant, servos = rig.plant, rig.servos
    rec = plant.record()
    if servos.released_at is None or clock.first is None:
        t0 = t1 = 0.0
    else:
        t0 = clock.first - servos.released_at
        t1 = (clock.last if clock.last is not None else clock.first) - servos.released_at + schedule.dt
    win = rec.window(t0, t1)
    planned = None
    if rig.traj is not None:
        tr = rig.traj
        per_loop = float(tr.base_pos[-1, 0] - tr.base_pos[0, 0])
        planned = per_loop * (schedule.duration + schedule.dt) / float(tr.t[-1]) if tr.t[-1] > 0 else None
    fell_at = rec.fell_at - t0 if rec.fell_at is not None else None
    fell = rec.fell_at is not None and rec.fell_at <= t1
    path = None
    if animation is not None and len(win.t) > 1:
        from sim_playback.animate import animate

        path = str(animate([plant.motion(win, f"{plant.morph.name} on simulated servos ({control})")], animation,
                           fps=GIF_FPS, size=(480, 360), progress=not quiet))
    return SimSummary(played_s=max(0.0, t1 - t0), distance_m=win.distance(), planned_distance_m=planned, fell=fell,
                      fell_at_s=fell_at if fell else None, fell_reason=rec.fell_reason if fell else "",
                      touched=tuple((b, t - t0) for b, t in rec.touched if t <= t1), servos=servos.stats(),
                      steps=servos.steps, max_catch_up_ms=servos.max_catch_up_s * 1e3, lost_s=servos.lost_s,
                      control=control, animation=path, late_max_ms=late_max_ms, realtime=realtime)


def write_summary(summary: SimSummary, log_path: Path) -> Path:
    out = Path(log_path).with_suffix(".sim.json")
    tmp = out.with_name(out.name + ".part")
    tmp.write_text(json.dumps(summary.to_dict(), indent=2, allow_nan=False) + "\n")
    tmp.replace(out)
    return out


def simulated_run_text(rig: SimRig, animation: Path | None) -> str:
    """``mockbus --sim`` on exit: what the robot did from its release to the end (and an animation)."""
    plant, servos = rig.plant, rig.servos
    if servos.released_at is None:
        return "mockbus: the simulated robot was never released (torque never on for every servo)"
    rec = plant.record()
    lines = [f"mockbus: simulated {plant.time:.2f} s ({servos.steps} physics steps); the base moved "
             f"{rec.distance():+.3f} m; fell: " + (f"yes, at {rec.fell_at:.2f} s ({rec.fell_reason})"
                                                  if rec.fell_at is not None else "no")]
    for s in servos.stats():
        lines.append(f"  {s.joint:<18} id {s.id:>3}  peak {s.peak_current_a:5.2f} A, I^2 R {s.heat_j:7.2f} J, "
                     f"peak {s.peak_torque_nm:5.2f} N m")
    if animation is not None and len(rec.t) > 1:
        from sim_playback.animate import animate

        lines.append(f"  animation: {animate([plant.motion(rec)], animation, fps=GIF_FPS, size=(480, 360), progress=False)}")
    return "\n".join(lines)
