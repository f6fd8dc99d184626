"""hw_export.stream: full playback against the byte-level mock bus through the real SDK, and faults."""
from __future__ import annotations

import csv
import json
import os
import time

import numpy as np
import pytest

from hw_export.errors import (CorruptPacket, HardwareFault, PlaybackInterrupted, PortFault, PreflightError, ServoErrorStatus,
                              ServoNotResponding)
from hw_export.mockbus import MockBus
from hw_export.stream import dry_run, play
from hw_export.units import rad_to_ticks
from hw_support import fast_sdk, joint_names, servo_map, sine_schedule  # noqa: F401 (fixture)

J12 = joint_names(12)


def expected_ticks(sched, smap):
    return {s.id: [rad_to_ticks(q, s.offset_deg, s.direction) for q in sched.pos[:, sched.joint_index(s.joint)]]
            for s in smap.servos}


def log_rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


@pytest.mark.timeout(30)
def test_play_12_servos_matches_schedule_frame_by_frame(fast_sdk, tmp_path):
    sched = sine_schedule(J12, rate=100, duration=1.0)
    smap = servo_map(J12)
    log = tmp_path / "log.csv"
    with MockBus.from_servo_map(smap) as mb:
        summary = play(sched, smap, port=mb.path, log_path=log)
        exp = expected_ticks(sched, smap)
        for s in smap.servos:
            writes = mb.goal_writes(s.id)
            assert len(writes) == summary.ramp_frames + sched.n_frames
            got = [w.ticks for w in writes[summary.ramp_frames:]]
            assert got == exp[s.id], f"servo {s.id}"
            stamps = np.array([w.t for w in writes[summary.ramp_frames:]])
            assert np.median(np.diff(stamps)) == pytest.approx(0.01, abs=0.003)
        # ramp starts near the present pose (2048) and ends on frame 0
        first = mb.goal_writes(1)[0].ticks
        assert abs(first - 2048) < abs(exp[1][0] - 2048) + 1
        assert mb.goal_writes(2)[summary.ramp_frames - 1].ticks == exp[2][0]
        assert not any(mb.torque_enabled(i) for i in mb.ids)              # at_end = disable
        assert all(mb.register(i, "return_delay_time") == 0 for i in mb.ids)
        assert all(mb.register(i, "operating_mode") == 3 for i in mb.ids)
    assert summary.frames_sent == summary.frames == 101 and summary.completed
    assert summary.achieved_rate_hz == pytest.approx(100, rel=0.05)
    assert summary.period_error_p50_ms < 5.0              # loose: the machine may be busy; see bench/
    assert set(summary.tracking_rms_rad) == set(J12) and all(v < 0.2 for v in summary.tracking_max_rad.values())
    rows = log_rows(log)
    assert rows[0][:4] == ["frame", "t_sched_s", "t_sent_s", "late_ms"] and len(rows) == 1 + 101
    values = [float(v) for r in rows[1:] for v in r if v != ""]      # every field is a plain number
    assert len(values) > 101 * 40
    late = [float(r[3]) for r in rows[1:]]
    assert np.allclose(late, (np.array([float(r[2]) for r in rows[1:]]) - sched.t) * 1e3, atol=1e-6)
    meas = [r for r in rows[1:] if r[6] != ""]
    assert len(meas) == summary.feedback_reads - 1 - summary.ramp_frames // 2 or len(meas) >= 50
    assert json.loads(log.with_suffix(".summary.json").read_text())["frames_sent"] == 101
    assert "achieved" in summary.text()


@pytest.mark.timeout(30)
def test_current_position_mode_and_hold(fast_sdk, tmp_path):
    j = J12[:4]
    sched = sine_schedule(j, rate=100, duration=0.3)
    smap = servo_map(j, mode="current_position", at_end="hold")
    with MockBus.from_servo_map(smap) as mb:
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "l.csv")
        assert all(mb.torque_enabled(i) for i in mb.ids)                   # held
        assert all(mb.register(i, "operating_mode") == 5 for i in mb.ids)
        s = smap.servos[1]
        from hw_export.units import torque_to_current_units
        cur = abs(torque_to_current_units(sched.tau[-1, 1], s.model, s.direction))
        assert mb.register(2, "goal_current") == round(cur * 1.5 + 0.1 * 1193)
        assert [w.ticks for w in mb.goal_writes(2)[summary.ramp_frames:]] == expected_ticks(sched, smap)[2]
    assert summary.at_end == "hold" and "torque held" in summary.text()


def _fault_run(tmp_path, inject, n=12):
    """Play a 1 s schedule; ``inject(k, bus, mb)`` runs after each frame. Returns (exc, mock, log)."""
    j = J12[:n]
    sched = sine_schedule(j, rate=100, duration=1.0)
    smap = servo_map(j)
    log = tmp_path / "fault.csv"
    with MockBus.from_servo_map(smap) as mb:
        with pytest.raises(Exception) as ei:
            play(sched, smap, port=mb.path, log_path=log, on_tick=lambda k, bus: inject(k, bus, mb))
        torque = [mb.torque_enabled(i) for i in mb.ids]
    assert not any(torque), "torque left on after the fault"
    rows = log_rows(log)
    assert len(rows) >= 1 + 20, "log lost"
    return ei.value, rows


def _at(frame, action):
    def inject(k, bus, mb):
        if k == frame:
            action(bus, mb)
    return inject


@pytest.mark.timeout(30)
@pytest.mark.parametrize("name, action, exc_type, words", [
    ("silent servo", lambda bus, mb: mb.drop_replies(5), ServoNotResponding, ["servo 5 (j05)", "no status packet"]),
    ("crc", lambda bus, mb: mb.corrupt_crc(7), CorruptPacket, ["servo 7 (j07)", "CRC error"]),
    ("overload", lambda bus, mb: mb.set_hardware_error(3, 0x20), ServoErrorStatus,
     ["servo 3 (j03)", "hardware error status: overload"]),
    ("stall", lambda bus, mb: mb.stall(9), ServoErrorStatus, ["servo 9 (j09)", "overload"]),
    ("closed port", lambda bus, mb: bus.port.ser.close(), PortFault, ["port", "SYNC"]),
])
def test_faults_end_safely(fast_sdk, tmp_path, name, action, exc_type, words):
    err, rows = _fault_run(tmp_path, _at(20, action))
    assert isinstance(err, exc_type), repr(err)
    msg = str(err)
    for w in words:
        assert w in msg, msg
    assert "torque disabled on ids 1, 2, 3" in msg and "log kept: " in msg and "at frame" in msg
    assert err.frame is not None and err.frame >= 20 and os.path.exists(err.log_path)
    assert int(rows[-1][0]) == err.frame - 1 or int(rows[-1][0]) >= 20


@pytest.mark.timeout(30)
def test_keyboard_interrupt_ends_safely(fast_sdk, tmp_path):
    def ctrl_c(bus, mb):
        raise KeyboardInterrupt
    err, rows = _fault_run(tmp_path, _at(25, ctrl_c))
    assert isinstance(err, PlaybackInterrupted) and err.frame == 25
    assert "interrupted" in str(err) and "torque disabled" in str(err) and int(rows[-1][0]) == 25


@pytest.mark.timeout(30)
def test_any_other_error_mid_play_still_turns_torque_off(fast_sdk, tmp_path):
    """Not a bus fault (say the log's disk fills up): the same safe stop, never torque left on."""
    from hw_export.errors import PlaybackAborted

    def disk_full(bus, mb):
        raise OSError(28, "No space left on device")
    err, rows = _fault_run(tmp_path, _at(22, disk_full))
    assert isinstance(err, PlaybackAborted) and isinstance(err, HardwareFault)
    assert "No space left on device" in str(err) and "torque disabled on ids 1, 2, 3" in str(err)


@pytest.mark.timeout(30)
def test_safe_stop_confirms_torque_off_on_a_healthy_bus(fast_sdk, tmp_path):
    """The torque-off writes are answered; those replies must not be read back as the register."""
    def ctrl_c(bus, mb):
        raise KeyboardInterrupt
    err, _ = _fault_run(tmp_path, _at(25, ctrl_c), n=4)
    assert "torque disabled on ids 1, 2, 3, 4" in str(err)
    assert "not confirmed" not in str(err), str(err)


def test_bad_ramp_is_refused_before_the_port(tmp_path):
    j = J12[:2]
    with pytest.raises(PreflightError, match="ramp"):
        play(sine_schedule(j), servo_map(j), port=str(tmp_path / "nope"), ramp_s=float("nan"))


def test_falling_behind_is_flagged():
    from dataclasses import fields

    from hw_export.stream import PlaySummary

    base = {f.name: 0.0 for f in fields(PlaySummary) if f.default is f.default_factory is __import__("dataclasses").MISSING}
    base.update(frames=100, frames_sent=100, ramp_frames=0, feedback_reads=0, retries=0, rate_hz=100.0)
    on_time = PlaySummary(**(base | {"achieved_rate_hz": 100.0, "lateness_max_ms": 3.0}))
    late = PlaySummary(**(base | {"achieved_rate_hz": 99.0, "lateness_max_ms": 25.0}))      # a hiccup, caught up
    slow = PlaySummary(**(base | {"achieved_rate_hz": 50.4, "lateness_max_ms": 1595.0, "pace": 0.504}))
    # a stall right before the last frame: the rate from first to last frame drops, the pace does not
    last = PlaySummary(**(base | {"achieved_rate_hz": 93.5, "lateness_max_ms": 35.0, "pace": 0.995}))
    assert not last.slow_motion and "FAILED" not in last.text()
    assert not on_time.behind_schedule and "WARNING" not in on_time.text() and not on_time.slow_motion
    assert late.behind_schedule and "fell behind" in late.text() and late.to_dict()["behind_schedule"]
    assert not late.slow_motion and "FAILED" not in late.text()
    assert slow.slow_motion and "FAILED" in slow.text() and slow.to_dict()["slow_motion"]


@pytest.mark.timeout(30)
def test_a_single_corrupt_reply_is_retried(fast_sdk, tmp_path):
    j = J12[:4]
    sched = sine_schedule(j, rate=100, duration=0.4)
    smap = servo_map(j)
    with MockBus.from_servo_map(smap) as mb:
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "l.csv",
                       on_tick=lambda k, bus: mb.corrupt_crc(2, 1) if k == 10 else None)
    assert summary.frames_sent == sched.n_frames and summary.retries >= 1


@pytest.mark.timeout(30)
def test_preflight_refusal_enables_no_torque(fast_sdk, tmp_path):
    j = J12[:4]
    sched = sine_schedule(j)
    smap = servo_map(j)
    from hw_export.models import get_model
    with MockBus({1: get_model("XM430-W350"), 2: get_model("XM430-W350"), 3: get_model("XM430-W350")}) as mb:
        with pytest.raises(PreflightError, match="j04"):
            play(sched, smap, port=mb.path, log_path=tmp_path / "l.csv")
        assert not any(mb.torque_enabled(i) for i in mb.ids) and mb.goal_writes() == []
    assert not (tmp_path / "l.csv").exists()


def test_dry_run_opens_no_port():
    sched = sine_schedule(J12, rate=200)
    smap = servo_map(J12, port="/dev/does-not-exist")
    rep = dry_run(sched, smap)
    assert rep.servos == 12 and rep.write_bytes == 14 + 12 * 9
    assert rep.wire_ms_per_tick < rep.period_ms and "no port opened" in rep.text()


@pytest.mark.timeout(30)
def test_port_gone_for_good_is_reported_honestly(fast_sdk, tmp_path):
    """The adapter disappears (the pty is gone): torque-off cannot be delivered and the message says so."""
    j = J12[:4]
    sched = sine_schedule(j, rate=100, duration=1.0)
    smap = servo_map(j)
    mb = MockBus.from_servo_map(smap).start()

    def unplug(k, bus):
        if k == 20:
            mb.stop()
            bus.port.ser.close()
    try:
        with pytest.raises(PortFault) as ei:
            play(sched, smap, port=mb.path, log_path=tmp_path / "gone.csv", on_tick=unplug)
    finally:
        mb.stop()
    msg = str(ei.value)
    assert "COULD NOT reach ids 1, 2, 3, 4" in msg and "at frame 21" in msg, msg
    assert len(log_rows(tmp_path / "gone.csv")) == 1 + 21
    summary = json.loads((tmp_path / "gone.summary.json").read_text())
    assert summary["completed"] is False and summary["frames_sent"] == 21 and "COULD NOT" in summary["fault"]


@pytest.mark.timeout(30)
def test_bus_watchdog_stops_servos_when_the_host_goes_silent(fast_sdk, tmp_path):
    """With watchdog_ms set, servos the player can no longer reach stop on their own."""
    j = J12[:4]
    sched = sine_schedule(j, rate=100, duration=1.0)
    smap = servo_map(j, watchdog_ms=100)
    mb = MockBus.from_servo_map(smap).start()

    def unplug(k, bus):
        if k == 30:
            mb.stop()
            bus.port.ser.close()
    try:
        with pytest.raises(PortFault):
            play(sched, smap, port=mb.path, log_path=tmp_path / "wd.csv", on_tick=unplug)
    finally:
        mb.stop()
    time.sleep(0.15)
    assert all(mb.register(i, "bus_watchdog") == -1 for i in mb.ids)       # fired: reads -1
    assert all(mb.torque_enabled(i) for i in mb.ids)                      # unreachable: torque stays on
    before = [mb.register(i, "present_position") for i in mb.ids]
    time.sleep(0.05)
    assert [mb.register(i, "present_position") for i in mb.ids] == before  # ...but nothing moves
    assert [mb.register(i, "goal_position") for i in mb.ids] == before


@pytest.mark.timeout(30)
def test_ramp_is_lengthened_for_a_long_way(fast_sdk, tmp_path):
    j = J12[:2]
    sched = sine_schedule(j, rate=100, duration=0.2)
    smap = servo_map(j, ramp_s=0.05)
    with MockBus.from_servo_map(smap) as mb:
        mb.set_position(1, 2048 + 1500)     # 2.3 rad away from frame 0
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "r.csv")
    # peak smoothstep speed 1.875 d / T <= 0.5 x 4.817 rad/s -> T >= 1.79 s
    assert summary.ramp_frames >= 179


def test_usb_latency_warning_only_for_usb_serial(tmp_path):
    from hw_export.preflight import usb_latency_warning
    assert usb_latency_warning("/dev/pts/0") is None and usb_latency_warning(str(tmp_path / "x")) is None


@pytest.mark.timeout(30)
def test_current_mode_sends_torque_only(fast_sdk, tmp_path):
    from hw_export.units import torque_to_current_units
    j = J12[:3]
    sched = sine_schedule(j, rate=100, duration=0.3)
    smap = servo_map(j, mode="current", at_end="hold")
    with MockBus.from_servo_map(smap) as mb:
        for s in smap.servos:          # posed within 0.1 rad of frame 0: current mode has no ramp
            mb.set_position(s.id, expected_ticks(sched, smap)[s.id][0] + 40)
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "c.csv")
        assert mb.goal_writes() == [] and summary.ramp_frames == 0
        for s in smap.servos:
            want = torque_to_current_units(sched.tau[-1, sched.joint_index(s.joint)], s.model, s.direction)
            assert mb.register(s.id, "goal_current") == want
            assert mb.register(s.id, "operating_mode") == 0


@pytest.mark.timeout(30)
def test_current_mode_refuses_a_robot_that_stands_away_from_frame_0(fast_sdk, tmp_path):
    """Current mode streams torques with no ramp: a joint 0.3 rad from frame 0, or a whole turn (a
    multi-turn count a host feedback law would read as 2 pi of error), is refused in pre-flight, naming
    it, with torque never enabled."""
    j = J12[:2]
    sched = sine_schedule(j, rate=100, duration=0.3)
    smap = servo_map(j, mode="current", at_end="hold")
    first = expected_ticks(sched, smap)
    with MockBus.from_servo_map(smap) as mb:
        mb.set_position(1, first[1][0] + 4096)
        with pytest.raises(PreflightError, match=r"j01.*: it stands \+6\.28\d* rad from frame 0's position \(whole turns"):
            play(sched, smap, port=mb.path, log_path=tmp_path / "c.csv")
        mb.set_position(1, first[1][0])
        mb.set_position(2, first[2][0] + round(0.3 * 4096 / (2 * np.pi)))
        with pytest.raises(PreflightError, match=r"j02.*: it stands -0\.3\d* rad from frame 0.*current_position") as e:
            play(sched, smap, port=mb.path, log_path=tmp_path / "c.csv")
        assert e.value.joint == "j02"
        assert all(mb.register(s.id, "torque_enable") == 0 for s in smap.servos)
        assert mb.register(1, "goal_current") == 0


@pytest.mark.timeout(30)
def test_mixed_models_with_an_xl430(fast_sdk, tmp_path):
    from hw_export.servomap import parse_servo_map
    sched = sine_schedule(("a", "b"), rate=100, duration=0.5)
    smap = parse_servo_map({"latency_ms": 25, "retries": 3, "ramp_s": 0.1, "servos": {
        "a": {"id": 1, "model": "XL430-W250", "offset_deg": 180.0},
        "b": {"id": 2, "model": "XM430-W350", "offset_deg": 180.0, "direction": -1}}})
    with MockBus.from_servo_map(smap) as mb:
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "x.csv")
        assert [w.ticks for w in mb.goal_writes(1)[summary.ramp_frames:]] == expected_ticks(sched, smap)[1]
    rows = log_rows(tmp_path / "x.csv")
    head = rows[0]
    meas = [r for r in rows[1:] if r[head.index("a.meas_pos")] != ""]
    assert meas and all(abs(float(r[head.index("a.meas_tau")])) <= 1.4 for r in meas)   # load % x stall
    assert summary.tracking_max_rad["a"] < 0.2


@pytest.mark.timeout(30)
def test_realtime_is_restored_afterwards(fast_sdk, tmp_path):
    from hw_export.stream import RealtimeSwitch
    before = os.sched_getscheduler(0)
    sw = RealtimeSwitch(True)
    assert os.sched_getscheduler(0) == before
    sw.fast()
    permitted = sw.active and os.sched_getscheduler(0) == os.SCHED_FIFO
    sw.normal()
    assert os.sched_getscheduler(0) == before and not RealtimeSwitch(False).active
    j = J12[:2]
    sched = sine_schedule(j, rate=100, duration=0.2)
    smap = servo_map(j)
    with MockBus.from_servo_map(smap) as mb:
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "rt.csv", realtime=True)
    assert summary.realtime == permitted and os.sched_getscheduler(0) == before
    assert json.loads((tmp_path / "rt.summary.json").read_text())["realtime"] == permitted


@pytest.mark.timeout(60)
def test_a_bus_too_slow_for_the_rate_is_refused_before_torque_and_plays_at_the_rate_it_names(fast_sdk, tmp_path):
    """Every reply 12 ms late (a USB adapter's default-ish latency timer) cannot keep 100 Hz: pre-flight
    times real reads, refuses before any torque, names the cause and the highest rate that fits; at that
    rate the same bus plays on time."""
    import re

    j = J12[:4]
    smap = servo_map(j)
    with MockBus.from_servo_map(smap, latency_s=0.012) as mb:
        with pytest.raises(PreflightError, match="slow motion") as e:
            play(sine_schedule(j, rate=100), smap, port=mb.path, log_path=tmp_path / "a.csv")
        msg = str(e.value)
        assert "latency timer" in msg and "before torque was enabled" in msg, msg
        assert not any(mb.torque_enabled(i) for i in mb.ids) and mb.goal_writes() == []
        rate = int(re.search(r"make the schedule at (\d+) Hz", msg).group(1))
        assert 10 <= rate < 80, msg
        if rate < smap.feedback_hz:                               # the map's feedback would exceed the rate
            assert f"feedback_hz = {rate} or less" in msg
        smap = servo_map(j, feedback_hz=min(rate, smap.feedback_hz))
        summary = play(sine_schedule(j, rate=rate, duration=1.0), smap, port=mb.path, log_path=tmp_path / "b.csv")
    assert not (tmp_path / "a.csv").exists()
    assert summary.completed and not summary.slow_motion, summary.text()
    assert summary.preflight_tick_ms >= 12.0


@pytest.mark.timeout(60)
def test_a_bus_that_slows_down_mid_run_is_a_failed_playback(fast_sdk, tmp_path):
    """Pre-flight saw a fast bus; from frame 5 on every reply is 15 ms late at 100 Hz: the run completes
    (no fault, torque disabled at the end) but it played in slow motion, and says so."""
    j = J12[:4]
    smap = servo_map(j)

    def slow_down(k, bus):
        if k == 5:
            mb.latency_s = 0.015

    with MockBus.from_servo_map(smap) as mb:
        summary = play(sine_schedule(j, rate=100, duration=0.6), smap, port=mb.path, log_path=tmp_path / "l.csv",
                       on_tick=slow_down)
        assert not any(mb.torque_enabled(i) for i in mb.ids)
    assert summary.completed and summary.slow_motion and summary.achieved_rate_hz < 80
    assert "FAILED" in summary.text() and "slow motion" in summary.text()
    assert json.loads((tmp_path / "l.summary.json").read_text())["slow_motion"] is True


@pytest.mark.timeout(60)
def test_one_stall_before_the_last_frame_is_not_slow_motion(fast_sdk, tmp_path):
    """40 frames at 100 Hz with a 35 ms stall just before the last: the first-to-last rate drops under
    95%, but the pace fitted over every frame does not, so the run is late, not slow motion."""
    j = J12[:4]
    smap = servo_map(j)
    sched = sine_schedule(j, rate=100, duration=0.39)

    def stall(k, bus):
        if k == sched.n_frames - 3:
            time.sleep(0.035)

    with MockBus.from_servo_map(smap) as mb:
        summary = play(sched, smap, port=mb.path, log_path=tmp_path / "l.csv", on_tick=stall)
    assert summary.behind_schedule and not summary.slow_motion, summary.text()
    assert summary.pace > 0.95 and summary.achieved_rate_hz < 97


def test_bus_timing_charges_reads_only_to_the_ticks_that_read():
    """4 servos at 500 Hz with feedback at 50 Hz: 6 ticks in 10 read nothing, so 1 ms of latency per
    read fits; a host law reading every servo every tick does not."""
    from hw_export.preflight import BusTiming

    t = BusTiming(read_s=1.2e-3, wait_s=1e-3, check_s=1.2e-3, write_s=5e-4, n_servos=4, baudrate=1_000_000,
                  feedback_hz=50.0)
    assert t.mean_tick_s(500) < 1.1e-3 and t.fits(500)
    law = BusTiming(read_s=1.2e-3, wait_s=1e-3, check_s=1.2e-3, write_s=5e-4, n_servos=4, baudrate=1_000_000,
                    feedback_hz=50.0, every_tick_all=True)
    assert not law.fits(500) and 0 < law.max_rate_hz(500) < 500
    assert t.max_rate_hz(100, share=0.75) <= t.max_rate_hz(100)
