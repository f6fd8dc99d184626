"""Faults found against an independent emulator: late and malformed replies, a servo that resets
mid-run, --ramp 0 far from frame 0, a stop during pre-flight, signals during the safe stop, log names.
All through the real SDK over the byte-level mock bus (its fault injection)."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time

import dynamixel_sdk as sdk
import pytest

from hw_export.errors import CorruptPacket, PlaybackInterrupted, PreflightError, ServoErrorStatus, TorqueLost
from hw_export.mockbus import MockBus
from hw_export.sdkbus import SdkBus
from hw_export.stream import StopSignal, default_log_path, play
from hw_export.units import rad_to_ticks
from hw_support import fast_sdk, joint_names, servo_map, sine_schedule, torque_enables, write_servos_toml  # noqa: F401

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
J4 = joint_names(4)


def rows_of(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def open_bus(mb, smap):
    bus = SdkBus(mb.path, smap.baudrate, latency_ms=smap.latency_ms, retries=smap.retries,
                 names={s.id: s.joint for s in smap.servos})
    bus.open()
    return bus


@pytest.mark.timeout(30)
def test_a_late_reply_is_drained_and_never_answers_the_next_read(fast_sdk):
    """One reply held back past the timeout: the retry's answer and the next READ's are the right
    registers (before: the values slid by one register)."""
    smap = servo_map(J4)
    with MockBus.from_servo_map(smap) as mb:
        mb.set_register(1, "max_position_limit", 3900)
        mb.set_register(1, "min_position_limit", 150)
        bus = open_bus(mb, smap)
        try:
            mb.delay_replies(1, 1.5 * bus.timeout_s)
            mb.delay_replies(1, 0.01)                   # the retry's answer comes a little late too
            assert bus.read(1, 48, 4, signed=True) == 3900
            assert bus.read(1, 52, 4, signed=True) == 150
            assert bus.read(1, 11, 1) == 3 and bus.retries_used == 1
        finally:
            bus.close()


@pytest.mark.timeout(30)
def test_a_stale_reply_of_another_length_is_rejected_not_read_as_the_register(fast_sdk):
    """A PING's late status packet (3 parameter bytes) arrives while a 4-byte READ waits: it is rejected
    (before: model number, firmware and a CRC byte were read as the register)."""
    smap = servo_map(J4)
    with MockBus.from_servo_map(smap) as mb:
        bus = open_bus(mb, smap)
        try:
            mb.delay_replies(1, 0.03)
            tx = [0] * 10
            tx[4], tx[5], tx[7] = 1, 3, 0x01                  # PING, its reply left on the wire
            assert bus.ph.txPacket(bus.port, tx) == sdk.COMM_SUCCESS
            bus.port.is_using = False
            assert bus.read(1, 48, 4, signed=True) == 4095
            assert bus.retries_used == 1
        finally:
            bus.close()


@pytest.mark.timeout(30)
def test_a_late_ping_reply_gives_no_false_preflight_refusal(fast_sdk, tmp_path):
    j = J4[:2]
    sched = sine_schedule(j, rate=100, duration=0.2)
    smap = servo_map(j)
    with MockBus.from_servo_map(smap) as mb:
        mb.delay_replies(1, 0.08)
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "l.csv")
    assert summary.frames_sent == sched.n_frames


def _play_with(tmp_path, inject, n=4, duration=1.0, **top):
    """Play; ``inject(k, mb)`` after each frame. Returns (exception, log rows, summary dict)."""
    j = joint_names(n)
    sched = sine_schedule(j, rate=100, duration=duration)
    smap = servo_map(j, **top)
    log = tmp_path / "f.csv"
    with MockBus.from_servo_map(smap) as mb:
        with pytest.raises(Exception) as ei:
            play(sched, smap, port=mb.path, log_path=log, on_tick=lambda k, bus: inject(k, mb))
        assert not any(mb.torque_enabled(i) for i in mb.ids), "torque left on"
    return ei.value, rows_of(log), json.loads(log.with_suffix(".summary.json").read_text())


@pytest.mark.timeout(30)
def test_a_short_reply_is_retried_and_a_persistent_one_names_the_servo(fast_sdk, tmp_path):
    j = J4
    sched = sine_schedule(j, rate=100, duration=0.4)
    smap = servo_map(j)
    with MockBus.from_servo_map(smap) as mb:            # once: retried like a bad CRC
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "once.csv",
                       on_tick=lambda k, bus: mb.short_replies(2, 1) if k == 10 else None)
    assert summary.frames_sent == sched.n_frames and summary.retries >= 1
    err, rows, summ = _play_with(tmp_path, lambda k, mb: mb.short_replies(2, 100) if k == 20 else None)
    assert isinstance(err, CorruptPacket), repr(err)
    msg = str(err)
    assert "servo 2 (j02): malformed status packet to SYNC READ 126 (0 parameter bytes, expected 10)" in msg, msg
    assert "negative shift" not in msg and "torque disabled on ids 1, 2, 3, 4" in msg
    assert len(rows) - 1 == summ["frames_sent"]          # the frame sent when the fault hit is logged


@pytest.mark.timeout(30)
def test_a_servo_that_resets_mid_run_is_caught(fast_sdk, tmp_path):
    err, rows, summ = _play_with(tmp_path, lambda k, mb: mb.brown_out(3) if k == 20 else None)
    assert isinstance(err, TorqueLost), repr(err)
    msg = str(err)
    assert "servo 3 (j03): Torque Enable reads 0 mid-run" in msg and "power supply" in msg, msg
    assert err.servo_id == 3 and err.joint == "j03"
    assert 20 < err.frame <= 20 + 26                      # within about TORQUE_CHECK_S (0.25 s)
    assert "torque disabled on ids 1, 2, 3, 4" in msg and summ["completed"] is False


@pytest.mark.timeout(30)
def test_ramp_0_far_from_frame_0_is_refused_and_near_it_plays(fast_sdk, tmp_path):
    j = J4[:2]
    sched = sine_schedule(j, rate=100, duration=0.2)
    smap = servo_map(j)
    with MockBus.from_servo_map(smap) as mb:
        with pytest.raises(PreflightError, match=r"j02.*stands [+-]0\.\d+ rad from frame 0.*ramp time is 0.*--ramp"):
            play(sched, smap, port=mb.path, log_path=tmp_path / "r.csv", ramp_s=0)
        assert mb.goal_writes() == [] and not any(mb.torque_enabled(i) for i in mb.ids)
        for s in smap.servos:
            mb.set_position(s.id, rad_to_ticks(sched.pos[0, sched.joint_index(s.joint)], s.offset_deg, s.direction))
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "r.csv", ramp_s=0)
    assert summary.ramp_frames == 0 and summary.frames_sent == sched.n_frames


@pytest.mark.timeout(30)
@pytest.mark.parametrize("held_before", [False, True])
def test_a_stop_during_preflight_never_enables_torque(fast_sdk, tmp_path, held_before):
    """A stop while pre-flight runs: no goal is sent, torque is never enabled, and servos still holding
    torque from an earlier run (at_end = "hold") are released by the safe stop."""
    j = J4
    smap = servo_map(j)
    stop = StopSignal()
    with MockBus.from_servo_map(smap) as mb:
        if held_before:
            for i in mb.ids:
                mb.set_register(i, "torque_enable", 1)
            assert all(mb.torque_enabled(i) for i in mb.ids)
        mb.delay_replies(4, 0.03)                         # pre-flight still running when the stop comes
        threading.Timer(0.01, lambda: stop.on_signal(signal.SIGTERM, None)).start()
        with pytest.raises(PlaybackInterrupted) as ei:
            play(sine_schedule(j), smap, port=mb.path, log_path=tmp_path / "s.csv", stop=stop)
        assert mb.goal_writes() == [] and not any(mb.torque_enabled(i) for i in mb.ids)
    assert "stopped (SIGTERM) during pre-flight, before this run enabled torque; torque disabled" in str(ei.value)


def test_stop_signal_never_interrupts_a_safe_stop_once_begun():
    stop = StopSignal()
    stop.on_signal(signal.SIGINT, None)
    assert stop.is_set() and stop.reason == "Ctrl-C"
    stop.stopping = True                                   # the player has begun its safe stop
    for _ in range(20):
        stop.on_signal(signal.SIGTERM, None)               # counted, never raised
    assert stop.signals == 21
    early = StopSignal()
    early.on_signal(signal.SIGTERM, None)
    with pytest.raises(KeyboardInterrupt):                 # a second one before stopping: at once
        early.on_signal(signal.SIGINT, None)
    assert early.stopping


@pytest.mark.timeout(90)
@pytest.mark.parametrize("sig, times", [(signal.SIGINT, [0.0, 0.06]), (signal.SIGINT, [0.006 * i for i in range(15)]),
                                        (signal.SIGTERM, [0.006 * i for i in range(25)])],
                         ids=["double-ctrl-c", "int-burst", "term-burst"])
def test_repeated_signals_keep_the_safe_stop_report_and_exit_4(tmp_path, sig, times):
    """`gaitforge play` as a process: a double Ctrl-C or a burst of signals still gives torque off on
    every servo, the report (torque, log), the summary file, and exit 4 (not -2/-15)."""
    j = joint_names(6)
    long = sine_schedule(j, rate=100, duration=5.0).write_csv(tmp_path / "long.csv")
    toml = write_servos_toml(tmp_path / "servos.toml", j)
    env = dict(os.environ, PYTHONPATH=ROOT)
    bus = subprocess.Popen([sys.executable, "-m", "gaitforge", "mockbus", "--servos", toml],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, cwd=tmp_path)
    log = tmp_path / "p.csv"
    try:
        path = bus.stdout.readline().strip()
        p = subprocess.Popen([sys.executable, "-m", "gaitforge", "play", str(long), "--servos", toml, "--port", path,
                              "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env, cwd=tmp_path)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 30):
            time.sleep(0.02)
        t0 = time.monotonic()
        for t in times:
            while time.monotonic() - t0 < t:
                time.sleep(0.001)
            if p.poll() is None:
                p.send_signal(sig)
        out, err = p.communicate(timeout=30)
        assert p.returncode == 4, err
        assert "interrupted" in err and "torque disabled on ids 1, 2, 3, 4, 5, 6" in err and f"log kept: {log}" in err
        assert json.loads(log.with_suffix(".summary.json").read_text())["completed"] is False
        assert torque_enables(path, range(1, 7)) == [(0, 0)] * 6
    finally:
        bus.send_signal(signal.SIGTERM)
        bus.communicate(timeout=10)


def test_default_log_names_are_unique(tmp_path):
    first = default_log_path(tmp_path)
    first.write_text("x")
    names = {first}
    for _ in range(5):
        p = default_log_path(tmp_path)
        assert not p.exists() and p not in names
        p.write_text("x")
        names.add(p)
    assert len({n.name for n in names}) == 6


@pytest.mark.timeout(30)
def test_a_dead_servo_is_not_reported_as_torque_disabled(fast_sdk, tmp_path):
    err, rows, summ = _play_with(tmp_path, lambda k, mb: mb.drop_replies(2) if k == 20 else None)
    msg = str(err)
    assert "torque disabled on ids 1, 2, 3, 4 (torque-off sent to all; id 2 did NOT confirm it" in msg, msg
    assert "may still hold torque" in msg
    assert "watchdog_ms" in msg and len(rows) - 1 == summ["frames_sent"]


@pytest.mark.timeout(30)
def test_a_latched_hardware_error_refusal_says_to_reboot(fast_sdk, tmp_path):
    j = J4[:2]
    smap = servo_map(j)
    with MockBus.from_servo_map(smap) as mb:
        mb.set_hardware_error(2, 0x20)
        with pytest.raises(PreflightError, match=r"servo 2 \(j02\).*overload.*reboot it \(Reboot in the Dynamixel Wizard"):
            play(sine_schedule(j), smap, port=mb.path, log_path=tmp_path / "h.csv")
