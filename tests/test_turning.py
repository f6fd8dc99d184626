"""Goals in the plane (3d): a final heading, a goal point, and a turning cycle that loops."""
from __future__ import annotations

import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from planner.constraints import periodic_rows
from planner.errors import PlannerInputError
from planner.settings import PlanSettings
from tests.plan_support import quad


def _rotated_end(q0, qd0, names, speed, w, T):
    """The state a turning loop ends in: q0 rotated about z by w T and moved along the arc."""
    ix, iy, iw = (names.index(n) for n in ("base_x", "base_y", "base_yaw"))
    a, r = w * T, speed / w
    q, qd = q0.copy(), qd0.copy()
    c0, s0 = math.cos(q0[iw]), math.sin(q0[iw])
    dx, dy = r * math.sin(a), r * (1 - math.cos(a))
    q[ix] += c0 * dx - s0 * dy
    q[iy] += s0 * dx + c0 * dy
    q[iw] += a
    qd[ix] = math.cos(a) * qd0[ix] - math.sin(a) * qd0[iy]
    qd[iy] = math.sin(a) * qd0[ix] + math.cos(a) * qd0[iy]
    return q, qd


def test_turning_periodic_rows_vanish_on_the_rotated_state_only():
    names = ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw", "j1")
    rng = np.random.default_rng(1)
    q0, qd0 = rng.normal(size=7), rng.normal(size=7)
    q0[5] = 0.3
    T, speed, w = 0.8, 0.5, math.radians(40)
    qN, qdN = _rotated_end(q0, qd0, list(names), speed, w, T)
    Q, QD = ca.DM(np.stack([q0, qN])), ca.DM(np.stack([qd0, qdN]))
    rows = ca.vertcat(*[ca.vec(e) for _, e, _, _ in periodic_rows(Q, QD, T, names, speed, w)])
    assert np.abs(np.array(rows)).max() < 1e-12
    # the straight loop's rows do not accept it, and with no turn the rows are the old ones
    straight = ca.vertcat(*[ca.vec(e) for _, e, _, _ in periodic_rows(Q, QD, T, names, speed)])
    assert np.abs(np.array(straight)).max() > 1e-2
    Q2 = ca.DM(np.stack([q0, q0 + np.eye(7)[0] * speed * T]))
    QD2 = ca.DM(np.stack([qd0, qd0]))
    assert np.abs(np.array(ca.vertcat(*[ca.vec(e) for _, e, _, _ in periodic_rows(Q2, QD2, T, names, speed, 0.0)]))).max() < 1e-12


def test_heading_and_goal_fix_the_final_pose():
    from planner.dynamics import get_dynamics
    from planner.guess import default_guess
    from planner.nlp import build_nlp

    m = quad()
    dyn = get_dynamics(m, "3d")
    lay = dyn.layout
    s = PlanSettings(mode="3d", nodes=8, goal=(0.3, -0.2), heading=math.radians(45), coarse_factor=1).validate()
    nlp = build_nlp(m, dyn, s)
    lb, ub = nlp.vars.view(nlp.lbw, "q"), nlp.vars.view(nlp.ubw, "q")
    for n, v in (("base_x", 0.3), ("base_y", -0.2), ("base_yaw", math.radians(45))):
        i = lay.q_names.index(n)
        assert lb[-1, i] == ub[-1, i] == pytest.approx(v)
    g = default_guess(nlp)
    assert g["q"][-1, lay.q_names.index("base_yaw")] == pytest.approx(math.radians(45))
    assert g["q"][-1, lay.q_names.index("base_y")] == pytest.approx(-0.2)


@pytest.mark.parametrize("argv, words", [
    (["--heading", "30"], "--heading 30.0: needs --plane 3d"),
    (["--plane", "3d", "--to", "1;2"], "--to '1;2': expected X,Y"),
    (["--plane", "3d", "--to", "1,2", "--distance", "3"], "give one goal"),
    (["--plane", "3d", "--turn-rate", "20"], "--turn-rate 20.0: is for a --cycle"),
    (["--plane", "3d", "--cycle", "--heading", "90"], "is for a reach task"),
    (["--plane", "3d", "--to", "0,0"], "--to 0,0: the goal is the start point"),
    (["--plane", "3d", "--cycle", "--turn-rate", "1e6"], "within +-360 degrees per second"),
])
def test_bad_turning_options_are_one_line(argv, words, plan_cli_error):
    line, err = plan_cli_error(*argv)
    assert words in line, err


def test_a_heading_is_the_shorter_turn_and_a_goal_may_lie_behind():
    """--heading 270 is a final yaw of -90 degrees (not three quarters of a turn), 720 is 0; --to takes a
    point behind the start (a value starting with '-', which argparse would take for an option)."""
    from gaitforge.cli import _glued, build_parser
    from gaitforge.cmd_plan import settings_from_args
    from urdf_io import load_character

    ap = build_parser()
    m = load_character("finger_runner")

    def settings(*argv):
        return settings_from_args(m, ap.parse_args(_glued(["plan", "x", "--plane", "3d", *argv])))

    assert settings("--heading", "270").heading == pytest.approx(math.radians(-90))
    assert settings("--heading", "720").heading == pytest.approx(0.0)
    assert settings("--heading", "180").heading == pytest.approx(math.pi)
    assert settings("--heading", "-45").heading == pytest.approx(math.radians(-45))
    assert settings("--to", "-0.5,0.25").goal == (-0.5, 0.25)
    assert _glued(["plan", "x", "--to", "-0.5,0", "--heading", "-30"]) == ["plan", "x", "--to=-0.5,0", "--heading", "-30"]


def test_a_goal_replay_is_measured_along_the_planned_travel():
    """verify's distance for a plan that moves sideways: progress along the planned direction in the
    plane, so a replay that walks straight ahead instead does not pass; x alone otherwise."""
    from types import SimpleNamespace

    from sim_playback.replay import _distances

    side = SimpleNamespace(mode="3d", base_pos=np.array([[0.0, 0.0, 0.3], [0.05, 0.4, 0.3]]))
    d = _distances(side, np.array([[0.0, 0.0, 0.3], [0.7, 0.0, 0.3]]))       # walked ahead, not sideways
    assert d["planned_distance"] == pytest.approx(math.hypot(0.05, 0.4))
    assert d["distance"] / d["planned_distance"] < 0.3
    d = _distances(side, np.array([[0.0, 0.0, 0.3], [0.05, 0.39, 0.3]]))
    assert d["distance"] / d["planned_distance"] == pytest.approx(0.976, abs=0.01)
    ahead = SimpleNamespace(mode="3d", base_pos=np.array([[0.0, 0.0, 0.3], [1.0, 0.01, 0.3]]))
    assert _distances(ahead, np.array([[0.0, 0.0, 0.3], [0.9, 0.2, 0.3]])) == {"planned_distance": 1.0,
                                                                              "distance": pytest.approx(0.9)}


def test_settings_refuse_turns_outside_3d():
    with pytest.raises(PlannerInputError, match="needs --plane 3d"):
        PlanSettings(task="cycle", turn_rate=0.3).validate()


@pytest.mark.slow
def test_a_turning_cycle_loops(tmp_path, _private_dynamics_cache):
    """A small quadruped's 3d trotting cycle turning at 30 deg/s: it converges and its last node is its
    first rotated by 30 deg/s x the period and moved along the arc, to 1e-6 (about a minute)."""
    from planner.plan import plan

    w = math.radians(30)
    s = PlanSettings(mode="3d", task="cycle", speed=0.3, nodes=16, turn_rate=w)
    r = plan(quad(), s, tmp_path, quiet=True)
    assert r.converged, (r.status, r.report["within_tolerance"])
    tr = r.trajectory
    T = float(tr.t[-1])
    names = list(tr.q_names)
    qN, qdN = _rotated_end(tr.q[0], tr.qd[0], names, s.speed, w, T)
    assert np.abs(tr.q[-1] - qN).max() < 1e-6 and np.abs(tr.qd[-1] - qdN).max() < 1e-6
    assert math.degrees(tr.q[-1, names.index("base_yaw")]) == pytest.approx(30 * T, abs=1e-6)
    assert 30 * T > 5.0          # it really turns (T about 0.3 s)
    # 3d friction complementarity is one row per contact, mu F_z gamma + v_t . F_t <= eps, which bounds
    # the stick-slip residual by eps itself (K + 1 rows of eps each allowed up to 11 eps)
    assert r.report["residuals"]["max_stick_slip"] <= 1.01 * r.report["eps"] + 1e-7
    # the feet stay on or above the ground and push inside the friction cone
    assert tr.contact_pos[:, :, 2].min() > -1e-6
    F = tr.contact_force
    assert np.all(np.linalg.norm(F[:, :, :2], axis=2) <= s.mu * F[:, :, 2] + 1e-6 * tr.mass * 9.81)
    # the plot of a 3d plan reads the heading from the base's quaternion and adds the view from above
    from sim_playback.plots import base_yaw, plot_trajectory

    yaw = base_yaw(tr)
    assert np.allclose(yaw - yaw[0], tr.q[:, names.index("base_yaw")] - tr.q[0, names.index("base_yaw")], atol=1e-9)
    png = plot_trajectory(tr, tmp_path / "turn.png")
    from PIL import Image

    with Image.open(png) as im:
        assert im.size[1] > im.size[0]       # taller than the sagittal four panels: the view from above below them


def test_3d_slip_rows_sum_to_the_dissipation_gap():
    """The 3d friction complementarity row equals cone x gamma + sum_d beta_d x slide_d (so each term, all
    >= 0, is within eps) and the sagittal rows are the K + 1 per-direction products as before (the
    no-slide row, F_z x gamma, is counted apart: it is there by default)."""
    from planner.constraints import friction_rows
    from planner.dynamics import get_dynamics
    from planner.nlp import friction_directions, initial_pose, interval_symbols, plan_scales
    from planner.transcription import get_transcription
    from tests.plan_support import hopper

    rng = np.random.default_rng(3)
    for mode, n_comp in (("3d", 1), ("sagittal", 3)):
        m = hopper(mode)
        dyn = get_dynamics(m, mode)
        s = PlanSettings(mode=mode, nodes=8, no_slide=False)
        dirs = friction_directions(mode, s.friction_directions)
        sc = plan_scales(m, dyn, initial_pose(m, dyn))
        loc, x = interval_symbols(m, dyn, s, sc, dirs, get_transcription("backward"))
        rows = friction_rows(x)
        comp = [e for g, e, _, _ in rows if g == "complementarity"]
        assert sum(int(ca.vec(e).shape[0]) for e in comp) == n_comp
        if mode == "3d":
            cone = [e for g, e, _, _ in rows if g == "cone"][0]
            slide = [e for g, e, _, _ in rows if g == "slide"][0]
            want = cone * x.gamma + ca.sum1(x.beta * slide).T - x.eps
            f = ca.Function("d", [loc], [comp[0] - want])
            for _ in range(3):
                assert abs(float(f(rng.normal(size=loc.shape[0])))) < 1e-9


def test_a_heading_plan_prints_where_it_ends(tmp_path):
    """Through the command line (a cut-short solve is enough: the end pose is printed either way)."""
    r = subprocess.run([sys.executable, "-m", "gaitforge", "plan", "finger_runner", "--plane", "3d", "--distance",
                        "0.2", "--nodes", "8", "--coarse", "1", "--heading", "20", "--max-iter", "3",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=300)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode in (0, 3), r.stderr
    assert "ends at x" in r.stdout and "yaw" in r.stdout, r.stdout
