"""gaitforge schedule/play/mockbus end to end through gaitforge.cli.main (and as processes)."""
from __future__ import annotations

import _thread
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from gaitforge.cli import main
from hw_export.mockbus import MockBus
from hw_export.servomap import load_servo_map
from hw_export.units import rad_to_ticks
from hw_support import fast_sdk, joint_names, sine_schedule, synthetic_trajectory, torque_enables, write_servos_toml  # noqa: F401

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
J = joint_names(6)


@pytest.fixture
def files(tmp_path):
    sched = sine_schedule(J, rate=100, duration=1.0)
    csv = sched.write_csv(tmp_path / "schedule.csv")
    toml = write_servos_toml(tmp_path / "servos.toml", J)
    return sched, str(csv), toml, tmp_path


class after_writes:
    """Run ``action`` in a thread once servo 1 has received ``n`` Goal Position writes (never after
    the ``with`` block: a late action must not hit a later test's bus, whose pty path may be the same)."""

    def __init__(self, mb, n, action):
        self.mb, self.n, self.action = mb, n, action
        self.done = threading.Event()
        self.fired = False
        self.th = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.done.is_set():
            if len(self.mb.goal_writes(1)) >= self.n:
                self.fired = True
                self.action()
                return
            time.sleep(0.001)

    def __enter__(self):
        self.th.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.th.join(5)


@pytest.mark.timeout(30)
def test_play_through_the_cli(fast_sdk, files, capsys):
    sched, csv, toml, tmp = files
    smap = load_servo_map(toml)
    with MockBus.from_servo_map(smap) as mb:
        code = main(["play", csv, "--servos", toml, "--port", mb.path, "--log", str(tmp / "log.csv")])
        out, err = capsys.readouterr()
        assert code == 0, err
        for s in smap.servos:
            want = [rad_to_ticks(q, s.offset_deg, s.direction) for q in sched.pos[:, sched.joint_index(s.joint)]]
            assert [w.ticks for w in mb.goal_writes(s.id)][-sched.n_frames:] == want
    assert "played 101/101 frames" in out and (tmp / "log.csv").exists()


def test_dry_run_opens_no_port(fast_sdk, files, capsys):
    sched, csv, toml, tmp = files
    with MockBus.from_servo_map(load_servo_map(toml)) as mb:
        assert main(["play", csv, "--servos", toml, "--port", mb.path, "--dry-run"]) == 0
        time.sleep(0.05)
        assert mb.counts == {}
    assert main(["play", csv, "--servos", toml, "--port", "/dev/nonexistent", "--dry-run"]) == 0
    assert "no port opened" in capsys.readouterr().out


def test_bad_input_and_refusals(fast_sdk, files, capsys):
    sched, csv, toml, tmp = files
    bad = tmp / "bad.toml"
    bad.write_text('mode = "fast"\n[servos.j01]\nid = 1\nmodel = "XM430-W350"\n')
    assert main(["play", csv, "--servos", str(bad), "--dry-run"]) == 2
    assert "'mode' must be one of" in capsys.readouterr().err
    extra = write_servos_toml(tmp / "five.toml", J[:5])
    assert main(["play", csv, "--servos", extra, "--dry-run"]) == 7
    assert "joint 'j06'" in capsys.readouterr().err
    assert main(["play", csv, "--servos", toml, "--port", "/dev/nonexistent"]) == 7
    assert "cannot open port /dev/nonexistent" in capsys.readouterr().err
    assert main(["play", str(tmp / "none.csv"), "--servos", toml]) == 2


def _close_players_port(mb):
    """Close the player's file descriptor on the pty (as if the adapter went away under it)."""
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}") == mb.path and int(fd) != mb._slave:
                os.close(int(fd))
        except OSError:
            pass


@pytest.mark.timeout(30)
@pytest.mark.parametrize("fault, code, words", [
    (lambda mb: mb.drop_replies(3), 6, ["servo 3 (j03)", "no status packet", "id 3 did NOT confirm it"]),
    (lambda mb: mb.corrupt_crc(2), 6, ["servo 2 (j02)", "CRC error", "id 2 did NOT confirm it"]),
    (lambda mb: mb.set_hardware_error(4, 0x20), 6, ["servo 4 (j04)", "overload"]),
    (_close_players_port, 6, ["port", "failed"]),
    (lambda mb: _thread.interrupt_main(), 4, ["interrupted"]),
], ids=["silent", "crc", "overload", "closed-port", "ctrl-c"])
def test_faults_through_the_cli(fast_sdk, files, capsys, fault, code, words):
    sched, csv, toml, tmp = files
    log = tmp / "fault.csv"
    with MockBus.from_servo_map(load_servo_map(toml)) as mb:
        with after_writes(mb, 60, lambda: fault(mb)) as watcher:      # ramp (< 25 frames) + ~35 frames
            rc = main(["play", csv, "--servos", toml, "--port", mb.path, "--log", str(log)])
        assert not any(mb.torque_enabled(i) for i in mb.ids)
    err = capsys.readouterr().err
    assert watcher.fired, err
    assert rc == code, err
    for w in words:
        assert w in err, err
    assert "torque disabled on ids 1, 2, 3, 4, 5, 6" in err and f"log kept: {log}" in err
    if "NOT confirm" not in " ".join(words):
        assert "NOT confirm" not in err, err
    assert log.exists() and len(log.read_text().splitlines()) > 10


@pytest.mark.timeout(30)
def test_play_with_in_process_mock(fast_sdk, files, capsys):
    sched, csv, toml, tmp = files
    assert main(["play", csv, "--servos", toml, "--mock", "--log", str(tmp / "m.csv")]) == 0
    assert "achieved" in capsys.readouterr().out


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_mockbus_and_play_as_processes_then_stop(files, sig):
    """The user's path: `gaitforge mockbus` in one process, `gaitforge play` in another, then Ctrl-C
    (or a SIGTERM) to the player: the same safe stop."""
    sched, csv, toml, tmp = files
    long = sine_schedule(J, rate=100, duration=5.0).write_csv(tmp / "long.csv")
    env = dict(os.environ, PYTHONPATH=ROOT)
    bus = subprocess.Popen([sys.executable, "-m", "gaitforge.cli", "mockbus", "--servos", toml],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, cwd=tmp)
    try:
        path = bus.stdout.readline().strip()
        play = subprocess.Popen([sys.executable, "-m", "gaitforge.cli", "play", str(long), "--servos", toml,
                                 "--port", path, "--log", str(tmp / "p.csv")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (not (tmp / "p.csv").exists()
                                               or len((tmp / "p.csv").read_text().splitlines()) < 30):
            time.sleep(0.05)
        play.send_signal(sig)
        out, err = play.communicate(timeout=20)
        assert play.returncode == 4, err
        assert "interrupted" in err and "torque disabled" in err
        assert torque_enables(path, range(1, 7)) == [(0, 0)] * 6
    finally:
        bus.send_signal(signal.SIGTERM)
        bus.communicate(timeout=10)
    assert bus.returncode == 0


def test_schedule_then_dry_run(tmp_path, capsys):
    traj = synthetic_trajectory(period=1.0)
    p = traj.save(tmp_path / "run" / "trajectory.npz")
    assert main(["schedule", str(p), "--rate", "100", "--out", str(tmp_path / "s.csv")]) == 0
    toml = os.path.join(ROOT, "characters", "finger_runner", "servos.toml")
    assert main(["play", str(tmp_path / "s.csv"), "--servos", toml, "--dry-run"]) == 0
    assert "4 servos, 101 frames" in capsys.readouterr().out


@pytest.mark.timeout(60)
def test_play_that_ran_in_slow_motion_exits_6(fast_sdk, files, capsys):
    """A bus that turns slow mid-run (every reply 15 ms late at 100 Hz): the run ends, but it is not a
    success."""
    sched, csv, toml, tmp = files
    smap = load_servo_map(toml)
    with MockBus.from_servo_map(smap) as mb:
        with after_writes(mb, 10, lambda: setattr(mb, "latency_s", 0.015)) as w:
            code = main(["play", csv, "--servos", toml, "--port", mb.path, "--log", str(tmp / "log.csv")])
        assert w.fired
    out, err = capsys.readouterr()
    assert code == 6, out + err
    assert "slow motion" in out and "exit 6" in err


@pytest.mark.timeout(60)
def test_mockbus_latency_option_is_checked(files, capsys):
    sched, csv, toml, tmp = files
    assert main(["mockbus", "--servos", toml, "--latency-ms", "-3"]) == 2
    assert "--latency-ms" in capsys.readouterr().err
