"""Servos that drive a MuJoCo robot: a single servo's step response and no-load speed, ``play --sim`` and
``mockbus --sim`` through the real dynamixel_sdk, a fault mid-walk, the host feedback law, bad input."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaitforge import exitcodes
from gaitforge.cli import main
from hw_export.actuator import TICKS_PER_RAD, ActuatorParams
from hw_export.errors import ServoNotResponding
from hw_export.mockbus import MockBus
from hw_export.models import MODE_PWM, get_model
from hw_export.servomap import load_servo_map, parse_servo_map
from hw_export.simservos import SimulatedServos
from hw_export.stream import play
from planner.schedule import Schedule
from hw_support import fast_sdk  # noqa: F401  (fixture)
from test_actuator import commands
from urdf_io import characters_dir, load_character
from urdf_io.morphology import PlanningDefaults
from urdf_io.skeleton import Skeleton

pytest.importorskip("mujoco")
pytestmark = pytest.mark.mujoco

ROOT = Path(__file__).resolve().parents[1]
# The simulated bus answers after its physics has caught up with the wall clock: on the 2-core test VM a
# run of this file had one of these tests time out 30-50% of the time (the simulator stalling for over a
# second, at the twelfth session's start commit too, each test passing alone), so they rerun up to twice
# (pytest-rerunfailures) and a rerun is reported as such.
REALTIME = pytest.mark.flaky(reruns=2)

QUAD_SERVOS = characters_dir() / "servo_quad" / "servos.toml"


def bench(axis):
    """One servo on a 20 kg block standing on four feet: an arm 0.1 m long, 0.05 kg, on ``axis``."""
    sk = Skeleton("bench").base("block", mass=20.0, size=(0.4, 0.4, 0.1))
    sk.segment("arm", "block", "arm_joint", at=(0.0, 0.0, 0.05), axis=axis, length=0.1, mass=0.05,
               direction=(1.0, 0.0, 0.0), lower=-50.0, upper=50.0, effort=4.1)
    feet = [(f"foot{i}", "block", (x, y, -0.05)) for i, (x, y) in enumerate([(.2, .2), (.2, -.2), (-.2, .2), (-.2, -.2)])]
    return sk.build(planning=PlanningDefaults(plane="3d", mu=1.0), extra_contacts=feet)


def bench_servo(axis):
    from sim_playback.servo_sim import ServoPlant

    plant = ServoPlant.standing(bench(axis), "3d")
    smap = parse_servo_map({"servos": {"arm_joint": {"id": 1, "model": "XM430-W350", "offset_deg": 180.0}}})
    return plant, SimulatedServos(smap, plant)


def run(servos, cmd, seconds, every=0.01):
    """Advance ``seconds`` of (fake) wall time; (t, position pulses, velocity rad/s) every ``every`` s."""
    servos.advance(0.0, cmd)
    out = []
    for k in range(1, int(round(seconds / every)) + 1):
        servos.advance(k * every, cmd)
        q, qd = servos.plant.joint_state()
        out.append((k * every, 2048 + float(q[0]) * TICKS_PER_RAD, float(qd[0])))
    return np.array(out)


def test_a_simulated_servo_reaches_its_no_load_speed_at_full_pwm():
    """Vertical axis (no gravity load): 46 rev/min less what the gear friction (0.03 N m) takes."""
    plant, servos = bench_servo((0.0, 0.0, 1.0))
    p = servos.params[0]
    rec = run(servos, commands(mode=[MODE_PWM], goal_pwm=[885]), 1.0)
    want = p.no_load_speed_rad_s * (1 - p.friction_nm / p.stall_torque_nm)
    assert rec[-1, 2] == pytest.approx(want, rel=0.01)
    assert rec[-1, 2] == pytest.approx(46 * 2 * math.pi / 60, rel=0.01)
    assert servos.stats()[0].peak_torque_nm == pytest.approx(4.1, rel=0.02)      # the stall torque at the start


def test_step_response_under_the_default_gains():
    """P 800, I 0, D 0 on the gear's armature (0.045 kg m^2) plus the arm: a second-order response whose
    overshoot and peak time follow K_P = 18.9 N m/rad and the back-EMF damping 0.851 N m s/rad."""
    plant, servos = bench_servo((0.0, 0.0, 1.0))
    p = servos.params[0]
    step = 100                                    # pulses: below PWM saturation (141 pulses), so linear
    rec = run(servos, commands(goal_position=[2048 + step]), 1.0, every=0.002)
    J = p.armature + 0.05 * 0.1 ** 2 / 3 + 0.05 * (3 * 0.01 ** 2 + 0.0) / 12     # the rod about its end
    k, c = p.kp_nm_per_rad(800), p.back_emf_nms
    wn, zeta = math.sqrt(k / J), c / (2 * math.sqrt(k * J))
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    t_peak = math.pi / (wn * math.sqrt(1 - zeta ** 2))
    pos = rec[:, 1] - 2048
    i = int(np.argmax(pos))
    assert pos[i] / step - 1 == pytest.approx(overshoot, abs=0.04)        # ~20 % with friction taking a little
    assert rec[i, 0] == pytest.approx(t_peak, rel=0.12)
    assert abs(pos[-1] - step) <= 2.0                                      # friction's dead band: ~1 pulse
    assert np.abs(rec[:, 2]).max() < p.no_load_speed_rad_s


def schedule_around_the_stance(seconds=2.0, rate=100.0, amp=0.08):
    """Small joint motions about servo_quad's standing pose (a schedule a standing robot can follow)."""
    m = load_character("servo_quad")
    q0 = m.q0_joints()
    n = int(round(seconds * rate)) + 1
    t = np.arange(n) / rate
    w = 2 * math.pi * 1.0
    pos = q0 + amp * np.sin(w * t)[:, None] * np.where(np.arange(len(q0)) % 2 == 0, 1.0, -1.0)
    vel = amp * w * np.cos(w * t)[:, None] * np.where(np.arange(len(q0)) % 2 == 0, 1.0, -1.0)
    return Schedule(t=t, joint_names=m.joint_names, pos=pos, vel=vel, tau=np.zeros_like(pos))


@REALTIME
@pytest.mark.timeout(120)
def test_play_sim_end_to_end_through_the_sdk(fast_sdk, tmp_path, capsys):
    csv = schedule_around_the_stance().write_csv(tmp_path / "schedule.csv")
    log = tmp_path / "run" / "play.csv"
    rc = main(["play", str(csv), "--servos", str(QUAD_SERVOS), "--sim", "--character", "servo_quad", "--ramp", "0.2",
               "--log", str(log), "--animation", str(tmp_path / "run" / "sim.gif")])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "played 201/201 frames" in out and "simulated robot" in out and "fell: no" in out
    sim = json.loads(log.with_suffix(".sim.json").read_text())
    # the simulation follows the bus's wall clock: the 2 s schedule, plus whatever a loaded machine's late
    # frames add (up to 0.5 s measured at load 8)
    assert sim["fell"] is False and 1.95 <= sim["played_s"] <= 3.0, sim["played_s"]
    assert abs(sim["distance_m"]) < 0.05                          # swaying in place, not walking off
    assert len(sim["servos"]) == 8 and all(s["peak_current_A"] > 0.02 and s["heat_I2R_J"] > 0 for s in sim["servos"])
    assert all(s["peak_current_A"] < 2.5 for s in sim["servos"])
    assert (tmp_path / "run" / "sim.gif").stat().st_size > 10_000
    summary = json.loads(log.with_suffix(".summary.json").read_text())
    # the joints follow the schedule through the simulated servos' P gain, lagging as servos do
    assert max(summary["tracking_rms_rad"].values()) < 0.06
    assert summary["frames_sent"] == 201 and summary["completed"]


@REALTIME
@pytest.mark.timeout(120)
def test_mockbus_sim_serves_a_player_in_another_process(fast_sdk, tmp_path, capsys):
    csv = schedule_around_the_stance(seconds=1.5).write_csv(tmp_path / "schedule.csv")
    proc = subprocess.Popen([sys.executable, "-m", "gaitforge", "mockbus", "--servos", str(QUAD_SERVOS),
                             "--sim", "servo_quad"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/"), proc.stderr.read()
        rc = main(["play", str(csv), "--servos", str(QUAD_SERVOS), "--port", port, "--ramp", "0.2",
                   "--log", str(tmp_path / "play.csv")])
        assert rc == 0, capsys.readouterr().err
        assert "played 151/151 frames" in capsys.readouterr().out
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "mockbus: simulated" in err and "fell: no" in err, err
    simulated = float(err.split("mockbus: simulated ")[1].split(" s")[0])
    assert 1.5 <= simulated <= 3.0, err                           # ramp + schedule, on the bus's clock


# ---- a servo-capped plan of the prototype: the torque-speed line, play --sim --plan, the feedback law ----

@pytest.fixture(scope="module")
def quad_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("servo_quad_plan")
    rc = main(["plan", "servo_quad", "--cycle", "--nodes", "16", "--servos", str(QUAD_SERVOS), "--out", str(out),
               "--tries", "1", "--quiet"])
    assert rc == 0
    rc = main(["schedule", str(out / "trajectory.npz"), "--rate", "100", "--loops", "3", "--out",
               str(out / "schedule.csv")])
    assert rc == 0
    return out


@REALTIME
@pytest.mark.timeout(60)
def test_a_servo_that_stops_answering_mid_walk_ends_in_torque_off(fast_sdk, quad_plan, tmp_path):
    from gaitforge.simbus import build_rig

    smap = load_servo_map(QUAD_SERVOS).replace(retries=1)
    sched = Schedule.read_csv(quad_plan / "schedule.csv")
    rig = build_rig(smap, plan_dir=quad_plan)
    log = tmp_path / "fault.csv"

    def fault(k, bus):
        if k == 45:                       # the second loop of the walk
            mb.drop_replies(3)

    with MockBus.from_servo_map(smap, backend=rig.servos) as mb:
        with pytest.raises(ServoNotResponding) as e:
            play(sched, smap, port=mb.path, log_path=log, ramp_s=0.0, on_tick=fault)
        assert not any(mb.torque_enabled(i) for i in mb.ids)
    msg = str(e.value)
    assert "servo 3 (front_right_hip)" in msg and "torque disabled on ids 1, 2, 3, 4, 5, 6, 7, 8" in msg
    assert f"log kept: {log}" in msg and len(log.read_text().splitlines()) > 40
    assert rig.servos.steps > 0 and rig.servos.released_at is not None
    partial = json.loads(log.with_suffix(".summary.json").read_text())
    assert partial["completed"] is False and "servo 3 (front_right_hip)" in partial["fault"]


@REALTIME
@pytest.mark.timeout(90)
def test_a_physics_stall_is_a_late_frame_not_a_silent_servo(fast_sdk, quad_plan, tmp_path):
    """The simulated servos answer once the physics has caught up with the bus clock; a 0.3 s stall of
    the physics (a loaded machine) outlasts a servo map's read timeouts (3 x 34 ms) and, with them, stops
    the player on "no status packet". ``play --sim`` waits for the simulator instead (sim_servo_map)."""
    import time

    from gaitforge.simbus import build_rig, sim_servo_map

    smap = load_servo_map(QUAD_SERVOS)
    sched = Schedule.read_csv(quad_plan / "schedule.csv")
    results = {}
    for name, m in (("servo map", smap), ("simulated bus", sim_servo_map(smap))):
        rig = build_rig(m, plan_dir=quad_plan)
        step, stall = rig.plant.step, []

        def slow_step(tau, step=step, stall=stall):
            if stall:
                stall.clear()
                time.sleep(0.3)
            step(tau)

        rig.plant.step = slow_step

        def on_tick(k, bus, stall=stall):
            if k == 40:
                stall.append(True)

        with MockBus.from_servo_map(m, backend=rig.servos) as mb:
            try:
                results[name] = play(sched, m, port=mb.path, log_path=tmp_path / f"{len(results)}.csv", ramp_s=0.0,
                                     on_tick=on_tick)
            except ServoNotResponding as e:
                results[name] = e
    assert isinstance(results["servo map"], ServoNotResponding), results
    done = results["simulated bus"]
    assert not isinstance(done, Exception), done
    assert done.completed and done.frames_sent == sched.n_frames
    assert done.lateness_max_ms > 200.0                  # the stall is reported, as a late frame


def test_plan_servos_respects_the_torque_speed_line(quad_plan):
    from planner.trajectory import Trajectory, load_report

    traj = Trajectory.load(quad_plan / "trajectory.npz")
    rep = load_report(quad_plan / "trajectory.npz")
    p = ActuatorParams.for_model(get_model("XM430-W350"))
    box = 0.85 * 0.8 * p.stall_torque_nm                  # effort fraction x the servo cap (80 % of stall)
    tau, qd = traj.tau, traj.joint_qd()
    for v in (qd[:-1], qd[1:]):                           # the torque is held over the step, the rate is not
        assert np.abs(tau + p.back_emf_nms * v).max() <= box * (1 + 1e-6)
    # that is the motor's line at full voltage moved in by the feedback's share: tau <= stall (1 - w / w0)
    assert np.all(tau * np.sign(qd[1:]) <= p.stall_torque_nm * (1 - np.abs(qd[1:]) / p.no_load_speed_rad_s) + 1e-9)
    assert rep["joint_armature"] == {j: 0.045 for j in traj.tau_names}
    assert [n for n, _ in rep["settings"]["torque_speed"]] == list(traj.tau_names)


@REALTIME
@pytest.mark.timeout(120)
def test_play_sim_plan_with_and_without_the_feedback_law(fast_sdk, quad_plan, tmp_path, capsys):
    """Three loops of the prototype's servo-capped cycle: positions with the torque feed-forward (the
    bundled servos.toml), then the plan's law on the host in current mode. Both walk forward."""
    ratios = {}
    for name, extra in (("position", []), ("feedback", ["--feedback"])):
        log = tmp_path / name / "play.csv"
        rc = main(["play", str(quad_plan / "schedule.csv"), "--servos", str(QUAD_SERVOS), "--sim", "--plan",
                   str(quad_plan), "--log", str(log), "--no-animation", "--realtime", *extra])
        out, err = capsys.readouterr()
        assert rc == 0, err
        sim = json.loads(log.with_suffix(".sim.json").read_text())
        assert sim["planned_distance_m"] > 0.1
        ratios[name] = sim["distance_ratio"]
        assert ("current mode" in sim["control"]) == (name == "feedback")
        assert not sim["fell"], sim
    # (--realtime where permitted: a late frame is late for the simulated robot too; figures: bench/)
    assert all(0.6 < r < 1.4 for r in ratios.values()), ratios


def test_bad_sim_input_is_refused_with_one_line(tmp_path, capsys, quad_plan):
    csv = str(quad_plan / "schedule.csv")
    servos = str(QUAD_SERVOS)
    cases = [
        (["--sim"], "--sim needs the robot"),
        (["--sim", "--mock", "--character", "servo_quad"], "--sim and --mock"),
        (["--sim", "--character", "servo_quad", "--port", "/dev/null"], "drop --port"),
        (["--plan", str(quad_plan)], "--plan needs --sim"),
        (["--sim", "--character", "servo_quad", "--feedback"], "--feedback needs --plan"),
        (["--sim", "--plan", str(tmp_path / "nowhere")], "no such trajectory file"),
        (["--sim", "--character", "servo_quad", "--animation", str(tmp_path / "a.png")], "use .gif or .mp4"),
        (["--sim", "--character", "finger_runner"], "not a moving joint of the simulated robot"),
    ]
    for extra, words in cases:
        rc = main(["play", csv, "--servos", servos, *extra])
        err = capsys.readouterr().err
        assert rc == exitcodes.BAD_INPUT, (extra, err)
        assert words in err and len(err.strip().splitlines()) == 1, (extra, err)
    bad = tmp_path / "servos.toml"
    bad.write_text(QUAD_SERVOS.read_text().replace('mode = "position"', 'mode = "current"'))
    assert main(["play", csv, "--servos", str(bad), "--dry-run"]) == exitcodes.BAD_INPUT
    assert "'torque_feedforward' works through the position P gain" in capsys.readouterr().err
    bad.write_text(QUAD_SERVOS.read_text().replace("supply_v = 12.0", "supply_v = -3"))
    assert main(["play", csv, "--servos", str(bad), "--dry-run"]) == exitcodes.BAD_INPUT
    assert "'supply_v' must be > 0" in capsys.readouterr().err
    assert main(["mockbus", "--servos", servos, "--plan", str(quad_plan)]) == exitcodes.BAD_INPUT
    assert "--plan needs --sim CHARACTER" in capsys.readouterr().err


@REALTIME
@pytest.mark.timeout(120)
def test_play_sim_exits_5_when_the_robot_falls(fast_sdk, tmp_path, capsys):
    """The left legs fold to their limits and the right legs stretch in half a second, with a free base:
    the body rolls over. The playback completes; the exit code says the robot did not stay up."""
    m = load_character("servo_quad")
    q0 = m.q0_joints()
    lo, hi = np.array([j.lower for j in m.joints]), np.array([j.upper for j in m.joints])
    target = np.where(["_left_" in j.name for j in m.joints], lo, hi)
    t = np.arange(151) / 100.0
    pos = q0 + np.clip(t / 0.5, 0, 1)[:, None] * (target - q0)
    csv = Schedule(t=t, joint_names=m.joint_names, pos=pos, vel=np.gradient(pos, t, axis=0),
                   tau=np.zeros_like(pos)).write_csv(tmp_path / "fall.csv")
    log = tmp_path / "run" / "play.csv"
    rc = main(["play", str(csv), "--servos", str(QUAD_SERVOS), "--sim", "--character", "servo_quad", "--sim-plane",
               "3d", "--ramp", "0.2", "--no-animation", "--log", str(log)])
    out, err = capsys.readouterr()
    assert rc == exitcodes.VERIFY_FAILED, err
    assert "played 151/151 frames" in out and "simulated robot fell" in err
    assert json.loads(log.with_suffix(".sim.json").read_text())["fell"] is True


def test_the_simulated_robot_keeps_its_clock_through_mujocos_resets(tmp_path, monkeypatch):
    """Absurd torques make MuJoCo reset the state and clock, again and again (a reset clears its warning
    counters, so only the clock tells): the plant's time keeps going forward and the robot is marked
    fallen at the first reset."""
    from sim_playback.servo_sim import ServoPlant
    from urdf_io import load_character

    monkeypatch.chdir(tmp_path)
    plant = ServoPlant.standing(load_character("servo_quad"))
    n = len(plant.joint_names)
    times = []
    for k in range(60):
        plant.step(np.full(n, 1e12 if k in (10, 30, 50) else 0.0))
        times.append(plant.time)
    assert np.all(np.diff(times) > 0)
    assert plant.fell_at is not None and plant.fell_at < times[11] and "went unstable" in plant.fell_reason
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
