"""planner.schedule: resampling, CSV round trip, loops."""
from __future__ import annotations

import numpy as np
import pytest

from hw_support import synthetic_trajectory
from planner.schedule import (Schedule, ScheduleError, ScheduleFileError, from_trajectory, hermite,
                              zero_order_hold)


def test_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    m, names = 50, ("a", "b_knee", "c.x")
    t = np.arange(m) / 137.0
    arr = [rng.normal(size=(m, 3)) * 10.0 ** rng.integers(-12, 12, size=(m, 3)) for _ in range(3)]
    arr[0][3, 1] = 1e-300
    arr[1][4, 2] = -0.0
    s = Schedule(t=t, joint_names=names, pos=arr[0], vel=arr[1], tau=arr[2])
    p = s.write_csv(tmp_path / "s.csv")
    r = Schedule.read_csv(p)
    assert r.joint_names == names
    for f in ("t", "pos", "vel", "tau"):
        assert np.array_equal(getattr(r, f), getattr(s, f)), f
    assert p.read_text().splitlines()[0] == "t,a.pos,a.vel,a.tau,b_knee.pos,b_knee.vel,b_knee.tau,c.x.pos,c.x.vel,c.x.tau"
    assert np.array_equal(Schedule.from_array(s.as_array(), names).pos, s.pos)


def test_from_trajectory_round_trip_and_rate(tmp_path):
    traj = synthetic_trajectory(period=0.8)
    s = from_trajectory(traj, rate_hz=250)
    assert s.rate_hz == pytest.approx(250) and s.t[0] == 0.0
    assert s.n_frames == 201 and s.duration == pytest.approx(0.8)
    r = Schedule.read_csv(s.write_csv(tmp_path / "x.csv"))
    assert np.array_equal(r.as_array(), s.as_array())


def test_hermite_matches_nodes_and_is_self_consistent():
    traj = synthetic_trajectory(nodes=15)
    tn, q, qd = traj.t, traj.joint_q(), traj.joint_qd()
    p, v = hermite(tn, q, qd, tn)
    assert np.allclose(p, q, atol=1e-12) and np.allclose(v, qd, atol=1e-9)
    s = from_trajectory(traj, rate_hz=1000)
    # velocity is the derivative of position: compare with central differences
    fd = (s.pos[2:] - s.pos[:-2]) / (2 * s.dt)
    assert np.max(np.abs(fd - s.vel[1:-1])) < 2e-3
    # a cubic is reproduced exactly from its values and slopes
    tt = np.array([0.0, 0.13, 0.5, 0.61, 1.0])
    f = lambda x: 2 * x ** 3 - x ** 2 + 0.5 * x - 1
    df = lambda x: 6 * x ** 2 - 2 * x + 0.5
    x = np.linspace(0, 1, 77)
    p, v = hermite(tt, f(tt)[:, None], df(tt)[:, None], x)
    assert np.allclose(p[:, 0], f(x)) and np.allclose(v[:, 0], df(x))


def test_no_overshoot_past_joint_limits():
    # nodes touch the limits with non-zero slope; the raw Hermite interpolant overshoots them
    traj = synthetic_trajectory(amp=1.0, lower=-0.9, upper=0.9, nodes=9)
    q = np.clip(traj.joint_q(), -0.9, 0.9)
    traj = type(traj)(**{**traj.__dict__, "q": np.hstack([traj.q[:, :3], q])})
    raw, _ = hermite(traj.t, traj.joint_q(), traj.joint_qd(), np.linspace(0, 1, 2001))
    assert raw.max() > 0.9 + 1e-3                      # the test means something
    s = from_trajectory(traj, rate_hz=2000)
    assert s.pos.max() <= 0.9 and s.pos.min() >= -0.9
    over, _ = hermite(traj.t, traj.joint_q(), traj.joint_qd(), s.t)
    clamped = np.abs(over) > 0.9
    assert clamped.any() and np.all(np.abs(s.pos[clamped]) == 0.9) and np.all(s.vel[clamped] == 0.0)
    assert np.array_equal(s.pos[~clamped], over[~clamped])


def test_velocity_overshoot_between_nodes_falls_back_to_linear():
    # backward-Euler data: each node's rate is the secant of the step before it (as the planner's
    # default integrator makes them); an accelerating joint makes the cubic overshoot between nodes
    traj = synthetic_trajectory(nodes=12, amp=0.5)
    q = traj.joint_q()
    h = np.diff(traj.t)
    qd = np.vstack([np.zeros((1, q.shape[1])), np.diff(q, axis=0) / h[:, None]])
    vmax = 1.02 * np.abs(qd).max(axis=0)
    traj = type(traj)(**{**traj.__dict__, "qd": np.hstack([traj.qd[:, :3], qd]), "joint_vel_max": vmax})
    raw = hermite(traj.t, q, qd, np.linspace(0, 1, 2001))[1]
    assert np.any(np.abs(raw) > vmax)                                   # the test means something
    s = from_trajectory(traj, rate_hz=1000)
    assert np.all(np.abs(s.vel) <= vmax * (1 + 1e-9))
    fd = np.diff(s.pos, axis=0) / s.dt                                  # still consistent:
    mid = 0.5 * (s.vel[1:] + s.vel[:-1])                                # vel is d(pos)/dt
    steps = np.searchsorted(traj.t, s.t[:-1], side="right") == np.searchsorted(traj.t, s.t[1:], side="right")
    assert np.max(np.abs(fd - mid)[steps]) < 5e-3
    assert np.allclose(s.pos[0], q[0], atol=1e-12) and np.allclose(s.pos[-1], q[-1], atol=1e-12)


def test_torque_is_zero_order_hold():
    traj = synthetic_trajectory(nodes=7)
    s = from_trajectory(traj, rate_hz=500)
    i = np.clip(np.searchsorted(traj.t, s.t, side="right") - 1, 0, len(traj.t) - 2)
    assert np.array_equal(s.tau, traj.tau[i])
    assert np.array_equal(s.tau[-1], traj.tau[-1])
    assert np.array_equal(zero_order_hold(traj.t, traj.tau, traj.t[:1]), traj.tau[:1])


@pytest.mark.parametrize("period", [1.0, 0.937])
def test_loops_are_seamless(period):
    rate, loops = 100.0, 3
    traj = synthetic_trajectory(period=period)
    one = from_trajectory(traj, rate_hz=rate)
    many = from_trajectory(traj, rate_hz=rate, loops=loops)
    assert many.n_frames == int(np.floor(period * loops * rate + 1e-9)) + 1
    assert np.allclose(np.diff(many.t), 1 / rate)       # uniform across seams
    # no duplicated frame: consecutive positions always differ (the joints move all the time)
    assert np.all(np.any(np.abs(np.diff(many.pos, axis=0)) > 1e-9, axis=1))
    # the motion is the periodic extension of the single cycle
    w = 2 * np.pi / period
    ph = np.arange(4) * 0.7
    exact = 0.5 * np.sin(w * many.t[:, None] + ph)
    assert np.max(np.abs(many.pos - exact)) < 2e-3
    # steps across a seam look like steps inside a loop
    steps = np.abs(np.diff(many.pos, axis=0)).max(axis=1)
    assert steps.max() < 1.5 * np.abs(np.diff(one.pos, axis=0)).max(axis=1).max()
    if period == 1.0:  # the grid hits the seam: frame 100 is the start pose again, once
        assert np.allclose(many.pos[100], one.pos[0]) and np.allclose(many.pos[-1], one.pos[-1])


def test_loops_refused_for_reach_and_bad_args():
    with pytest.raises(ScheduleError, match="cycle"):
        from_trajectory(synthetic_trajectory(task="reach"), loops=2)
    with pytest.raises(ScheduleError, match="rate"):
        from_trajectory(synthetic_trajectory(), rate_hz=0)
    with pytest.raises(ScheduleError, match="loops"):
        from_trajectory(synthetic_trajectory(), loops=0)


@pytest.mark.parametrize("text, match", [
    ("", "empty"),
    ("x,a.pos,a.vel,a.tau\n0,1,2,3\n0.1,1,2,3\n", "header"),
    ("t,a.pos,a.tau,a.vel\n0,1,2,3\n0.1,1,2,3\n", "columns 2-4"),
    ("t,a.pos,a.vel,a.tau\n0,1,2\n0.1,1,2,3\n", "row 2"),
    ("t,a.pos,a.vel,a.tau\n0,1,2,x\n0.1,1,2,3\n", "row 2"),
    ("t,a.pos,a.vel,a.tau\n0,1,2,3\n0.1,1,2,3\n0.3,1,2,3\n", "not uniform"),
    ("t,a.pos,a.vel,a.tau\n0,1,2,3\n", "at least 2"),
    ("t,a.pos,a.vel,a.tau\n0,1,2,nan\n0.1,1,2,3\n", "NaN"),
])
def test_bad_csv_is_refused_with_a_reason(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ScheduleFileError, match=match):
        Schedule.read_csv(p)


def test_cli_schedule(tmp_path, capsys):
    from gaitforge.cli import main
    traj = synthetic_trajectory(period=0.5)
    path = traj.save(tmp_path / "run" / "trajectory.npz")
    assert main(["schedule", str(path), "--rate", "200", "--loops", "2"]) == 0
    s = Schedule.read_csv(tmp_path / "run" / "schedule.csv")
    assert s.n_frames == 201 and s.rate_hz == pytest.approx(200)
    assert "201 frames" in capsys.readouterr().out
    assert main(["schedule", str(tmp_path / "nope.npz")]) == 2
    assert "no such trajectory" in capsys.readouterr().err
    reach = synthetic_trajectory(task="reach").save(tmp_path / "r" / "trajectory.npz")
    assert main(["schedule", str(reach), "--loops", "3", "--out", str(tmp_path / "o.csv")]) == 2
    assert "cycle" in capsys.readouterr().err


def test_cli_schedule_warns_about_an_unconverged_plan_and_writes_through_links(tmp_path, capsys):
    import json
    import os

    from gaitforge.cli import main
    path = synthetic_trajectory(period=0.5).save(tmp_path / "run" / "trajectory.npz")
    (tmp_path / "run" / "report.json").write_text(json.dumps({"converged": False, "status": "Infeasible_Problem_Detected"}))
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    os.symlink(real, tmp_path / "link.csv")
    assert main(["schedule", str(path), "--out", str(tmp_path / "link.csv")]) == 0
    err = capsys.readouterr().err
    assert "did not converge" in err and "Infeasible_Problem_Detected" in err
    assert (tmp_path / "link.csv").is_symlink() and Schedule.read_csv(real).n_frames > 2
    assert main(["schedule", str(path), "--rate", "1e9"]) == 2
    assert "frames" in capsys.readouterr().err
