"""Real IPOPT solves on small problems: reach, cycle, residual checks, interrupts, bad tasks."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitforge import exitcodes
from gaitforge.cli import main
from planner.dynamics import get_dynamics
from planner.errors import ImpossibleTaskError, PlannerInputError
from planner.plan import plan
from planner.residuals import compute_residuals
from planner.settings import PlanSettings
from planner.trajectory import Trajectory
from urdf_io import load_character
from urdf_io.skeleton import Skeleton

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def runner():
    return load_character("finger_runner")


@pytest.fixture(scope="module")
def reach(runner, tmp_path_factory):
    out = tmp_path_factory.mktemp("reach")
    r = plan(runner, PlanSettings(nodes=30, distance=1.0), out, quiet=True)
    return r


def test_reach_converges_and_is_honest(reach):
    assert reach.converged, reach.report["status"]
    tr = reach.trajectory
    assert tr.base_pos[-1, 0] >= 1.0 - 1e-6
    assert np.allclose(tr.qd[0], 0.0)
    rep = reach.report
    assert rep["residuals"]["max_dynamics_defect"] <= 1e-6
    assert rep["residuals"]["max_complementarity"] <= 1e-4
    assert rep["residuals"]["min_contact_height"] >= -1e-6
    # variable steps within [0.8, 1] of hm
    dt = np.diff(tr.t)
    assert dt.min() >= 0.8 * 0.02 * 1 - 1e-9 and dt.max() <= 0.02 + 1e-9


def test_files_follow_the_contract(reach):
    out = reach.out_dir
    with np.load(out / "trajectory.npz", allow_pickle=False) as z:
        for key in ("t", "q_names", "q", "base_pos", "base_quat_wxyz", "qd", "tau", "tau_names",
                    "contact_names", "contact_pos", "contact_force"):
            assert key in z.files
        n1 = len(z["t"])
        assert z["tau"].shape[0] == n1 - 1 and z["contact_force"].shape == (n1 - 1, 2, 3)
        assert np.allclose(np.linalg.norm(z["base_quat_wxyz"], axis=1), 1.0)
    rep = json.loads((out / "report.json").read_text())
    assert rep["converged"] is True and rep["character"] == "finger_runner"
    assert (out / "solver.log").stat().st_size > 0


def test_no_force_in_flight_and_no_slip_while_sticking(reach):
    tr = reach.trajectory
    mg = tr.mass * 9.81
    z_end = tr.contact_pos[1:, :, 2]
    Fz = tr.contact_force[:, :, 2]
    airborne = z_end > 1e-3
    assert airborne.any() and (Fz > 0.05 * mg).any()
    assert np.all(Fz[airborne] * z_end[airborne] <= 1e-4 * mg + 1e-12)
    assert np.all(Fz[airborne] <= 0.1 * mg)
    assert reach.report["residuals"]["max_slip_inside_cone"] <= 1e-3


def test_friction_needs_contact_bounds_what_a_hovering_foot_leans_on(runner, reach, tmp_path):
    """--friction-needs-contact: height x (normal + friction force) <= eps, so no friction off the ground
    beyond the relaxation's allowance; the report's max_hover_friction measures it on any plan."""
    r = plan(runner, PlanSettings(nodes=30, distance=1.0, friction_needs_contact=True), tmp_path, quiet=True)
    assert r.converged, r.report["status"]
    res, eps = r.report["residuals"], r.report["eps"]
    assert res["max_hover_friction"] <= eps + 1e-6 and res["max_complementarity"] <= eps + 1e-6
    tr = r.trajectory
    z = tr.contact_pos[1:, :, 2]
    ft = np.abs(tr.contact_force[:, :, 0]) / (tr.mass * 9.81)
    assert np.isclose(res["max_hover_friction"], float(np.max(np.maximum(z, 0) * ft)), rtol=1e-9, atol=1e-15)
    # the default rule bounds only the normal force's product: the same figure is reported, not gated
    assert "max_hover_friction" in reach.report["residuals"]
    assert "max_hover_friction" not in reach.report["within_tolerance"]


def test_report_has_the_froude_number_and_plan_warns_when_fast(reach, tmp_path, capsys):
    from planner.plan import REPLAYED_FROUDE, froude_number

    tr, rep = reach.trajectory, reach.report
    L = rep["scales"]["length"]
    v = (tr.base_pos[-1, 0] - tr.base_pos[0, 0]) / tr.t[-1]
    assert np.isclose(rep["froude"], v * v / (9.81 * L)) and rep["froude"] == froude_number(tr, L)
    # 1.2 m in 12 steps of at most 20 ms: over 5 m/s for a 0.5 m runner, Froude > 5
    code = main(["plan", "finger_runner", "--distance", "1.2", "--nodes", "12", "--max-iter", "1", "--tries", "1",
                 "--out", str(tmp_path / "fast"), "--quiet"])
    assert code in (exitcodes.OK, exitcodes.NOT_CONVERGED)
    out = capsys.readouterr().out
    assert "fast for its size: Froude" in out and f"above about {REPLAYED_FROUDE:g}" in out
    assert rep["froude"] < REPLAYED_FROUDE          # the 1 m reach in 30 steps is slow enough, and it replays


def test_residual_checker_catches_corruption(reach, runner):
    tr = reach.trajectory
    dyn = get_dynamics(runner, "sagittal")
    L = reach.report["scales"]["length"]
    integ = reach.report["settings"]["integrator"]
    good = compute_residuals(tr, dyn, integrator=integ, mu=5.0, length=L)
    assert good.ok()
    q = tr.q.copy()
    q[10, 3] += 0.05
    bad = compute_residuals(replace(tr, q=q), dyn, integrator=integ, mu=5.0, length=L)
    assert not bad.ok()
    assert bad.max_integration_defect > 1e-3
    tau = tr.tau * 0.5
    bad2 = compute_residuals(replace(tr, tau=tau), dyn, integrator=integ, mu=5.0, length=L)
    # a collocation's stage accelerations are solved from the dynamics, so wrong torques show as a step
    # that does not reach the next node; an Euler step shows them in its dynamics rows
    assert max(bad2.max_dynamics_defect, bad2.max_integration_defect) > 1e-3
    F = tr.contact_force.copy()
    F[:, :, 2] += 0.5 * tr.mass * 9.81
    bad3 = compute_residuals(replace(tr, contact_force=F), dyn, integrator=integ, mu=5.0, length=L)
    assert bad3.max_complementarity > 1e-4


def test_cycle_loops_seamlessly(runner, tmp_path):
    r = plan(runner, PlanSettings(task="cycle", speed=0.8, nodes=24), tmp_path, quiet=True)
    assert r.converged, r.report["status"]
    tr = r.trajectory
    T = tr.t[-1]
    assert np.isclose(tr.q[-1, 0] - tr.q[0, 0], 0.8 * T, atol=1e-6)
    assert np.allclose(tr.q[-1, 1:], tr.q[0, 1:], atol=1e-6)
    assert np.allclose(tr.qd[-1], tr.qd[0], atol=1e-6)
    assert tr.task == "cycle"


def test_warm_start_from_other_node_count(runner, reach, tmp_path):
    r = plan(runner, PlanSettings(nodes=45, distance=1.0), tmp_path, warm_start=reach.trajectory, quiet=True)
    assert r.converged
    assert len(r.trajectory.t) == 46
    names = [st["stage"] for st in r.report["stages"]]
    assert names[0] == "fine" and "coarse" not in names  # no coarse stage when warm-started


@pytest.mark.parametrize("land_first", [False, True])
def test_settled_seed_satisfies_complementarity_that_interpolation_breaks(runner, reach, land_first):
    """A converged 30-node plan interpolated to 90 nodes violates z fn <= eps; settled, it does not
    (with contact_at_start, z at each step's first node too)."""
    import casadi as ca

    from planner.guess import fill_extra, resample, settle_contacts
    from planner.nlp import build_nlp
    from planner.plan import values_from_trajectory

    s = PlanSettings(nodes=90, hm=0.02 / 3, distance=1.0, contact_at_start=land_first)
    dyn = get_dynamics(runner, s.mode)
    fine = build_nlp(runner, dyn, s)
    raw = fill_extra(resample(values_from_trajectory(reach.trajectory, fine), s.nodes), fine)
    settled = settle_contacts(raw, fine)
    g = ca.Function("g", [fine.w], [fine.g])
    rows = fine.groups["complementarity"]

    def worst(vals):
        gv = np.array(g(np.clip(fine.vars.pack(vals), fine.lbw, fine.ubw))).ravel()
        return float(np.max(gv[rows] - fine.ubg[rows]))

    assert worst(raw) > 1e-3
    assert worst(settled) <= 1e-12
    # nodes untouched; a contact high in the air carries no force
    assert np.array_equal(settled["q"], raw["q"])
    z = np.stack([np.array(dyn.contact_pos(settled["q"][k + 1]))[2] for k in range(s.nodes)])
    assert np.all(settled["fn"][z > 0.02 * fine.scales.length] == 0.0)


def test_max_time_saves_interrupted_iterate(runner, tmp_path):
    rc = main(["plan", "finger_runner", "--nodes", "30", "--distance", "1", "--max-time", "0.3",
               "--coarse", "1", "--out", str(tmp_path), "--quiet"])
    assert rc == exitcodes.INTERRUPTED
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["interrupted"] is True and rep["converged"] is False
    assert Trajectory.load(tmp_path / "trajectory.npz").n_intervals == 30


def test_an_interrupted_replan_leaves_the_plan_in_place(reach, tmp_path):
    for f in reach.out_dir.iterdir():
        if f.is_file():
            (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "solver_energy.log").write_text("an earlier run's stage log")
    before = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    rc = main(["plan", "finger_runner", "--nodes", "30", "--distance", "1", "--max-time", "0.3",
               "--coarse", "1", "--out", str(tmp_path), "--quiet"])
    assert rc == exitcodes.INTERRUPTED
    assert {f.name: f.read_bytes() for f in tmp_path.iterdir() if f.is_file()} == before   # the plan, whole
    rep = json.loads((tmp_path / "interrupted" / "report.json").read_text())
    assert rep["interrupted"] is True
    Trajectory.load(tmp_path / "interrupted" / "trajectory.npz")
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".planning")]
    assert (tmp_path / "interrupted").stat().st_mode & 0o044        # readable by others, as the user's files
    # a run that ends replaces the plan and the files it did not write (a law, a stage's log)
    r = plan(load_character("finger_runner"), PlanSettings(nodes=12, distance=0.2, max_iter=3, energy_stage=False),
             tmp_path, quiet=True)
    assert not r.interrupted and r.out_dir == tmp_path
    assert not (tmp_path / "solver_energy.log").exists()
    assert (tmp_path / "gains.npz").exists() == (r.gains is not None)
    assert Trajectory.load(tmp_path / "trajectory.npz").n_intervals == 12


@pytest.mark.parametrize("delay", [0.4, 0.6, 1.5])
def test_sigterm_before_the_solve_is_an_interrupt(tmp_path, delay):
    """SIGTERM while the command imports, parses its arguments, loads the model or builds (before any
    solve): exit 4, no traceback (not the -2 of a process that Python ends by SIGINT after an interrupted
    import). Not before 0.4 s: at 0.2 s the interpreter has not reached gaitforge's handler (-15)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "gaitforge", "plan", "canine", "--out", str(tmp_path / "o")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT)
    time.sleep(delay)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == exitcodes.INTERRUPTED, err.decode()[-2000:]
    assert b"Traceback" not in err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_stops_cleanly(tmp_path, sig):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "gaitforge", "plan", "canine", "--nodes", "60", "--coarse", "1",
                          "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT)
    # wait until IPOPT iterates, then interrupt
    log = tmp_path / "solver.log"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and not (log.exists() and log.stat().st_size > 2000):
        time.sleep(0.2)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == exitcodes.INTERRUPTED, err.decode()[-2000:]
    assert b"Traceback" not in err
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["interrupted"] is True
    Trajectory.load(tmp_path / "trajectory.npz")


def test_unreachable_ground_is_refused(tmp_path):
    sk = Skeleton("antenna").base("body", mass=1.0, size=(0.2, 0.1, 0.1))
    sk.segment("mast", "body", "mast_joint", at=(0, 0, 0.05), length=0.3, mass=0.1, direction=(0, 0, 1),
               lower=-0.2, upper=0.2, effort=1.0, contact="tip")
    m = sk.build()
    m = replace(m, initial_base_height=0.5)
    with pytest.raises(ImpossibleTaskError, match="reach the ground"):
        plan(m, PlanSettings(nodes=12), tmp_path, quiet=True)


def test_impossible_distance_exits_bad_input(tmp_path, capsys):
    rc = main(["plan", "finger_runner", "--distance", "5000", "--nodes", "20", "--out", str(tmp_path)])
    assert rc == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert "distance" in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [["plan", "no_such_character"], ["plan", "finger_runner", "--nodes", "2"],
                                  ["plan", "finger_runner", "--mu", "-1"]])
def test_bad_input_exit_code(argv, capsys):
    assert main(argv) == exitcodes.BAD_INPUT
    assert "error" in capsys.readouterr().err


def test_not_converged_is_reported(runner, tmp_path):
    r = plan(runner, PlanSettings(nodes=30, distance=1.0, max_iter=5, coarse_factor=1), tmp_path, quiet=True)
    assert not r.converged
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["converged"] is False and rep["status"] == "Maximum_Iterations_Exceeded"
    assert (tmp_path / "trajectory.npz").is_file()


def test_servo_limits_cap_the_plan(runner, tmp_path):
    from gaitforge.cmd_plan import SPEED_DERATE, TORQUE_DERATE, apply_servo_limits
    from hw_export.servomap import load_servo_map

    smap = load_servo_map(ROOT / "characters" / "finger_runner" / "servos.toml")
    m = apply_servo_limits(runner, smap)
    stall = smap.servos[0].model.stall_torque_nm
    for j in m.joints:
        assert j.effort <= TORQUE_DERATE * stall + 1e-12
        assert j.velocity <= SPEED_DERATE * smap.servos[0].model.max_velocity_rad_s + 1e-12
    r = plan(m, PlanSettings(task="cycle", speed=0.3, nodes=24), tmp_path, quiet=True)
    assert r.converged
    assert np.abs(r.trajectory.tau).max() <= TORQUE_DERATE * stall + 1e-6


def test_servo_range_bounds_the_joint_and_a_slider_is_refused(runner):
    """A servo's 0..4095 pulses (through offset and direction) bound its joint; a rotary servo on a
    prismatic joint is refused."""
    from gaitforge.cmd_plan import apply_servo_limits
    from hw_export.servomap import parse_servo_map
    from planner.errors import PlannerInputError

    joint = runner.joint_names[0]
    smap = parse_servo_map({"servos": {joint: {"id": 1, "model": "XM430-W350", "offset_deg": 200.0}}})
    j = {jj.name: jj for jj in apply_servo_limits(runner, smap).joints}[joint]
    # offset 200 deg: pulses 0..4095 reach -200..+160 deg of joint angle
    assert j.lower >= np.radians(-200.0) - 1e-9 and j.upper <= np.radians(160.0) + 1e-3
    far = parse_servo_map({"servos": {joint: {"id": 1, "model": "XM430-W350", "offset_deg": 10.0}}})
    assert runner.q0_joints()[0] < np.radians(-10.0)   # the hip starts below what offset 10 deg reaches
    with pytest.raises(PlannerInputError, match="start angle"):
        apply_servo_limits(runner, far)
    arm = load_character(ROOT / "tests" / "data" / "arm3d.toml")
    slider = next(jj.name for jj in arm.joints if jj.type == "prismatic")
    with pytest.raises(PlannerInputError, match="prismatic"):
        apply_servo_limits(arm, parse_servo_map({"servos": {slider: {"id": 1, "model": "XM430-W350"}}}))


def test_servo_map_for_missing_joints_is_refused(tmp_path, capsys):
    bad = tmp_path / "servos.toml"
    bad.write_text('port = "/dev/null"\n[servos.tail]\nid = 1\nmodel = "XM430-W350"\n')
    rc = main(["plan", "finger_runner", "--nodes", "12", "--servos", str(bad), "--out", str(tmp_path)])
    assert rc == exitcodes.BAD_INPUT
    assert "tail" in capsys.readouterr().err


def test_energy_stage_lowers_effort_at_the_same_eps(runner, tmp_path):
    r = plan(runner, PlanSettings(nodes=20, distance=0.4, energy_stage=True), tmp_path / "a", quiet=True)
    assert r.converged, r.status
    st = r.report["stages"][-1]
    assert st["stage"] == "energy" and st["status"] == "Solve_Succeeded"
    assert r.report["effort_energy"] < 0.5 * st["stage1_energy"]          # measured: 8.0 against 30.5
    assert r.report["eps"] <= st["stage1_eps"] + 1e-8  # IPOPT relaxes bounds by 1e-8


def test_energy_stage_result_that_breaks_a_residual_is_not_kept(runner, tmp_path):
    """The energy stage bounds eps, not every residual as the check measures it: on this 16-node plan
    (its eps at 0.92 of the tolerance after the tighten stage) it took the stick-slip from 2e-5 to
    1.7e-4, over tolerance, so the plan keeps its stage-1 result and says so."""
    r = plan(runner, PlanSettings(nodes=16, distance=0.4, energy_stage=True), tmp_path, quiet=True)
    st = r.report["stages"][-1]
    assert st["stage"] == "energy" and st["status"] == "Solve_Succeeded"
    assert r.converged and all(r.report["within_tolerance"].values())
    assert "stage-1 result kept" in r.status
    assert r.report["effort_energy"] == pytest.approx(st["stage1_energy"], rel=1e-9)


@pytest.mark.parametrize("integrator", ["forward", "midpoint", "trapezoidal", "backward", "radau2", "gauss2",
                                        "hermite_simpson"])
def test_other_integrators_converge_and_check(runner, tmp_path, integrator):
    # 24 nodes: at 20 the midpoint rule with --land-first stops at eps 2e-4 (feet must land before they load)
    r = plan(runner, PlanSettings(nodes=24, distance=0.5, integrator=integrator), tmp_path, quiet=True)
    assert r.converged, r.status
    # the residuals are recomputed with the plan's own integrator: another one would not fit
    dyn = get_dynamics(runner, "sagittal")
    L = r.report["scales"]["length"]
    other = compute_residuals(r.trajectory, dyn, integrator="backward" if integrator != "backward" else "forward",
                              mu=5.0, length=L)
    assert not other.ok()


def test_3d_plan(runner, tmp_path):
    # backward Euler: with the default radau3 this 16-node 3d plan misses the stick-slip tolerance
    # (2.6e-4 against 1e-4), the 3d contact conditioning that issue 14 is about
    r = plan(runner, PlanSettings(mode="3d", nodes=16, distance=0.4, integrator="backward"), tmp_path, quiet=True)
    assert r.converged, r.status
    # a reach in the plane: solved sagittal first, the 3d solve starting from it
    assert [st["stage"] for st in r.report["stages"]][:2] == ["sagittal coarse", "sagittal fine"]
    assert r.report["stages"][-1]["stage"] == "fine"
    assert r.report["iterations"] == sum(st["iterations"] for st in r.report["stages"])
    tr = r.trajectory
    assert tr.q_names[:6] == ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw")
    assert tr.base_pos[-1, 0] >= 0.4 - 1e-6
    # ten friction directions: tangential forces may point sideways too, within the cone
    Ft = np.linalg.norm(tr.contact_force[:, :, :2], axis=2)
    assert np.all(Ft <= 5.0 * tr.contact_force[:, :, 2] + 1e-6)


def test_a_sagittal_plan_lifts_into_3d_and_seeds_only_plane_tasks(runner, _runner_plan):
    """A sagittal plan is a 3d one that stays in its plane: lifted as a 3d warm start, its x, z, pitch and
    joints are kept and y, roll and yaw are 0. The sagittal seed applies to 3d reaches and cycles in the
    plane only (not with a heading, a goal or a turn, nor when switched off), and a 3d plan cannot seed a
    sagittal one."""
    from planner.errors import WarmStartError
    from planner.nlp import build_nlp
    from planner.plan import sagittal_seed_applies, values_from_trajectory

    sag = Trajectory.load(_runner_plan / "trajectory.npz")
    s3 = PlanSettings(mode="3d", nodes=sag.n_intervals, hm=0.01, distance=0.4)
    nlp = build_nlp(runner, get_dynamics(runner, "3d"), s3)
    q = values_from_trajectory(sag, nlp)["q"]
    names3 = list(nlp.dyn.layout.q_names)
    for n in ("base_y", "base_roll", "base_yaw"):
        assert np.all(q[:, names3.index(n)] == 0.0)
    for n in ("base_x", "base_z", "base_pitch") + tuple(runner.sagittal_joint_names()):
        assert np.array_equal(q[:, names3.index(n)], sag.q[:, list(sag.q_names).index(n)]), n
    assert sagittal_seed_applies(s3)
    for kw in (dict(heading=0.3), dict(goal=(0.4, 0.1)), dict(task="cycle", turn_rate=0.5), dict(sagittal_seed=False)):
        assert not sagittal_seed_applies(PlanSettings(mode="3d", **kw))
    assert sagittal_seed_applies(PlanSettings(mode="3d", task="cycle")) and not sagittal_seed_applies(PlanSettings())
    tr3 = replace(sag, mode="3d")
    with pytest.raises(WarmStartError, match="cannot|not the other way"):
        values_from_trajectory(tr3, build_nlp(runner, get_dynamics(runner, "sagittal"), PlanSettings(nodes=8)))


def test_bare_urdf_with_guessed_contacts_plans(tmp_path):
    from urdf_io import urdf_string

    m0 = load_character("finger_runner")
    path = tmp_path / "runner_only.urdf"
    path.write_text(urdf_string(m0))
    m = load_character(path)
    assert {c.body for c in m.contacts} == {"left_lower", "right_lower"}
    m = replace(m, initial_joints=m0.initial_joints)
    r = plan(m, PlanSettings(nodes=16, distance=0.3), tmp_path / "out", quiet=True)
    assert r.converged, r.status


def test_gait_guess_alternates_legs():
    from planner.guess import default_guess, gait_guess
    from planner.nlp import build_nlp

    for name, pairs in (("finger_runner", [("left_hip", "right_hip", -1)]),
                        ("canine", [("front_left_hip", "hind_right_hip", 1), ("front_left_hip", "front_right_hip", -1)])):
        m = load_character(name)
        dyn = get_dynamics(m, "sagittal")
        nlp = build_nlp(m, dyn, PlanSettings(nodes=60))
        g = gait_guess(nlp, m)
        q0 = default_guess(nlp)["q"]
        lay = dyn.layout
        for a, b, sign in pairs:
            ia, ib = lay.q_names.index(a), lay.q_names.index(b)
            da, db = g["q"][:, ia] - q0[:, ia], g["q"][:, ib] - q0[:, ib]
            corr = np.corrcoef(da[10:], db[10:])[0, 1]
            assert sign * corr > 0.9, (name, a, b, corr)
        assert np.allclose(g["qd"][0], 0.0)  # a reach starts at rest


def _leg_urdf(path: Path, right_axis: str, tripod: bool = False) -> Path:
    """A 2- or 6-legged box with hip + knee per leg; the right legs' axes are ``right_axis``."""
    inert = '<inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/>'
    xs = (0.2, 0.0, -0.2) if tripod else (0.0,)
    parts = [f'<robot name="legs"><link name="base"><inertial><mass value="4"/>{inert}</inertial></link>']
    for side, y, axis in (("l", 0.1, "0 1 0"), ("r", -0.1, right_axis)):
        for i, x in enumerate(xs):
            n = f"{side}{i}"
            parts.append(f'<link name="{n}_thigh"><inertial><origin xyz="0 0 -0.1"/><mass value="0.3"/>{inert}</inertial></link>'
                         f'<link name="{n}_shin"><inertial><origin xyz="0 0 -0.1"/><mass value="0.2"/>{inert}</inertial></link>'
                         f'<joint name="{n}_hip" type="revolute"><parent link="base"/><child link="{n}_thigh"/>'
                         f'<origin xyz="{x} {y} 0"/><axis xyz="{axis}"/><limit lower="-1.5" upper="1.5" effort="30" velocity="20"/></joint>'
                         f'<joint name="{n}_knee" type="revolute"><parent link="{n}_thigh"/><child link="{n}_shin"/>'
                         f'<origin xyz="0 0 -0.2"/><axis xyz="{axis}"/><limit lower="-1.5" upper="1.5" effort="30" velocity="20"/></joint>')
    path.write_text("".join(parts) + "</robot>")
    return path


@pytest.mark.parametrize("tripod", [False, True])
def test_gait_guess_mirrored_axes_and_tripod(tmp_path, tripod):
    """Right legs with axis 0 -1 0 swing physically opposite to the left ones (as with +y axes), and a
    hexapod's seed is a tripod: front and hind legs of one side with the middle leg of the other."""
    from planner.guess import default_guess, gait_guess
    from planner.nlp import build_nlp

    swings = {}
    for axis in ("0 1 0", "0 -1 0"):
        m = load_character(_leg_urdf(tmp_path / f"legs{axis.replace(' ', '')}.urdf", axis, tripod))
        dyn = get_dynamics(m, "sagittal")
        nlp = build_nlp(m, dyn, PlanSettings(nodes=60))
        g, q0, lay = gait_guess(nlp, m), default_guess(nlp)["q"], dyn.layout
        world = {}   # rotation about world +y of each hip, relative to the start
        for n in lay.joint_names:
            if n.endswith("_hip"):
                sign = -1.0 if (n.startswith("r") and axis == "0 -1 0") else 1.0
                i = lay.q_names.index(n)
                world[n] = sign * (g["q"][10:, i] - q0[10:, i])
        swings[axis] = world
    for world in swings.values():
        corr = lambda a, b: np.corrcoef(world[a], world[b])[0, 1]
        assert corr("l0_hip", "r0_hip") < -0.9
        if tripod:
            assert corr("l0_hip", "l2_hip") > 0.9 and corr("l0_hip", "r1_hip") > 0.9 and corr("l0_hip", "l1_hip") < -0.9
    assert np.allclose(swings["0 1 0"]["r0_hip"], swings["0 -1 0"]["r0_hip"])


def test_bare_urdf_start_pose_respects_joint_limits(tmp_path):
    """0 outside a joint's limits (a calf limited to [-2.8, -0.9]): the start pose moves inside them."""
    inert = '<inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/>'
    link = lambda n, m: f'<link name="{n}"><inertial><origin xyz="0 0 -0.1"/><mass value="{m}"/>{inert}</inertial></link>'
    joint = lambda n, p, c, z, lo, hi: (f'<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
                                        f'<origin xyz="0 0 {z}"/><axis xyz="0 1 0"/>'
                                        f'<limit lower="{lo}" upper="{hi}" effort="40" velocity="20"/></joint>')
    (tmp_path / "calf.urdf").write_text(
        '<robot name="calfbot">' + link("base", 2) + link("thigh", 0.3) + link("calf", 0.2) + '<link name="foot"/>'
        + joint("hip", "base", "thigh", -0.05, -1, 1) + joint("knee", "thigh", "calf", -0.2, -2.8, -0.9)
        + '<joint name="ankle" type="fixed"><parent link="calf"/><child link="foot"/><origin xyz="0 0 -0.2"/></joint>'
        + '</robot>')
    m = load_character(tmp_path / "calf.urdf")
    q0 = dict(zip(m.joint_names, m.q0_joints()))
    assert -2.8 < q0["knee"] < -0.9 and q0["hip"] == 0.0
    assert "knee -1.090 (kept inside its limits)" in m.summary()
    r = plan(m, PlanSettings(nodes=20, distance=0.1), tmp_path / "p", quiet=True)
    assert r.report["residuals"]["max_limit_violation"] <= 1e-6


def test_trajectory_with_a_2d_time_array_is_bad_input(reach, tmp_path):
    from planner.trajectory import TrajectoryFileError

    with np.load(reach.out_dir / "trajectory.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["t"] = arrays["t"].reshape(-1, 1)
    np.savez(tmp_path / "t2d.npz", **arrays)
    with pytest.raises(TrajectoryFileError, match="'t'"):
        Trajectory.load(tmp_path / "t2d.npz")


def test_corrupt_files_are_bad_input_not_tracebacks(reach, tmp_path, capsys):
    from planner.trajectory import TrajectoryFileError, load_report

    src = reach.out_dir / "trajectory.npz"
    with np.load(src, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    bad = dict(data, mass=np.array(["heavy"]))
    np.savez(tmp_path / "t1.npz", **bad)
    with pytest.raises(TrajectoryFileError, match="mass"):
        Trajectory.load(tmp_path / "t1.npz")
    bad = dict(data, mode=np.array("planar"))
    np.savez(tmp_path / "t2.npz", **bad)
    with pytest.raises(TrajectoryFileError, match="mode"):
        Trajectory.load(tmp_path / "t2.npz")
    (tmp_path / "report.json").write_text("{not json")
    with pytest.raises(TrajectoryFileError, match="report"):
        load_report(tmp_path / "t2.npz")
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(["plan", "finger_runner", "--nodes", "12", "--out", str(blocker)]) == exitcodes.BAD_INPUT
    assert main(["plan", "finger_runner", "--tol", "-1"]) == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert "Traceback" not in err and "tol" in err


def test_sagittal_mode_keeps_sliders_in_the_plane():
    sk = Skeleton("hopper").base("body", mass=2.0, size=(0.2, 0.1, 0.1))
    sk.segment("leg", "body", "hip", at=(0, 0, -0.05), length=0.3, mass=0.2, effort=5.0)
    m = sk.build()
    leg = m.joints[0]
    from urdf_io.morphology import Body, Joint

    foot = Body("foot", 0.1, (0.0, 0.0, 0.0), ((1e-4, 0, 0), (0, 1e-4, 0), (0, 0, 1e-4)), ("foot",))
    slide = Joint("spring", "prismatic", "leg", "foot", (0.0, 0.0, -0.3), ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
                  (0.0, 0.0, 1.0), -0.1, 0.1, 10.0, 50.0, 0.0)
    side = Joint("side", "prismatic", "body", "foot2", (0.0, 0.0, 0.0), ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
                 (0.0, 1.0, 0.0), -0.1, 0.1, 10.0, 50.0, 0.0)
    foot2 = replace(foot, name="foot2", links=("foot2",))
    m = replace(m, bodies=m.bodies + (foot, foot2), joints=(leg, slide, side))
    assert m.sagittal_joint_names() == ("hip", "spring")


@pytest.mark.parametrize("kw", [dict(), dict(task="cycle", integrator="midpoint", smooth_weight=0.1, no_slide=True),
                                dict(mode="3d", integrator="forward"),
                                dict(no_slide=False, contact_at_start=False, max_loading_rate=None)])   # the first round's
def test_assembled_derivatives_equal_casadi_ad(runner, kw):
    """IPOPT gets Jacobian and Hessian assembled from one interval's; they must equal AD on the whole NLP."""
    import casadi as ca

    from planner.nlp import build_nlp

    s = PlanSettings(nodes=8, **kw)
    nlp = build_nlp(runner, get_dynamics(runner, s.mode), s)
    f = nlp.f + 0.3 * nlp.energy_expr
    d = nlp.derivatives(f)
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, nlp.vars.n)
    x[nlp.vars.slice("h")] = 0.9
    lam_g, lam_f = rng.normal(size=nlp.g.shape[0]), 0.7
    lg, lf = ca.SX.sym("lg", nlp.g.shape[0]), ca.SX.sym("lf")
    J_ad = ca.Function("j", [nlp.w], [ca.jacobian(nlp.g, nlp.w)])(x)
    H_ad = ca.Function("h", [nlp.w, lf, lg], [ca.triu(ca.hessian(lf * f + ca.dot(lg, nlp.g), nlp.w)[0])])(x, lam_f, lam_g)
    g, J = d["jac_g"](x, [])
    H = d["hess_lag"](x, [], lam_f, lam_g)
    _, grad = d["grad_f"](x, [])
    assert np.allclose(np.array(ca.densify(J)), np.array(ca.densify(J_ad)), rtol=0, atol=1e-10)
    scale = float(np.abs(np.array(ca.densify(H_ad))).max())
    assert np.allclose(np.array(ca.densify(H)), np.array(ca.densify(H_ad)), rtol=0, atol=1e-12 * scale)
    assert np.allclose(np.array(grad).ravel(), np.array(ca.Function("gf", [nlp.w], [ca.gradient(f, nlp.w)])(x)).ravel())
    assert ca.densify(H).shape == (nlp.vars.n, nlp.vars.n) and np.allclose(np.tril(np.array(ca.densify(H)), -1), 0)


def test_no_slide_keeps_loaded_feet_still_and_land_first_loads_only_landed_feet(runner, tmp_path):
    """--no-slide adds F_z x slip <= eps: a loaded foot sticks (with --slide it may slide on the cone);
    --land-first (contact_at_start) adds z F_z <= eps at each step's start node as well as its end, so
    no force reaches a foot that is still falling onto the ground."""
    r = plan(runner, PlanSettings(task="cycle", speed=0.8, nodes=24, no_slide=True, contact_at_start=True),
             tmp_path, quiet=True)
    assert r.converged, r.report["status"]
    t = r.trajectory
    slip = np.linalg.norm(np.diff(t.contact_pos, axis=0)[:, :, :2], axis=2) / np.diff(t.t)[:, None]
    fz = t.contact_force[:, :, 2] / (t.mass * 9.81)                    # (N, nc), body weights
    assert fz.max() > 0.5                                              # the gait does load its feet
    assert (fz * slip).max() <= 5 * r.report["eps"] + 1e-9
    z = t.contact_pos[:, :, 2]                                         # (N + 1, nc), m
    assert (z[:-1] * fz).max() <= 2 * r.report["eps"] + 1e-12          # on the ground at the step's start
    assert (z[1:] * fz).max() <= 2 * r.report["eps"] + 1e-12           # ... and at its end
    assert r.report["residuals"]["sliding_events"] == 0


def test_standing_start_and_landed_end_load_the_first_and_last_steps(runner, tmp_path):
    """A reach starts at rest in the initial pose; with standing_start its first step's contacts carry at
    least the body weight (without, this plan starts in a free fall, feet nearly unloaded, which MuJoCo,
    its feet on the ground, does not reproduce); with landed_end the last step's do too and the base is
    not falling at the last node."""
    kw = dict(nodes=20, distance=0.4)
    free = plan(runner, PlanSettings(standing_start=False, landed_end=False, **kw), tmp_path / "free", quiet=True)
    both = plan(runner, PlanSettings(standing_start=True, landed_end=True, **kw), tmp_path / "both", quiet=True)
    assert free.converged and both.converged, (free.report["status"], both.report["status"])
    fz = [r.trajectory.contact_force[:, :, 2].sum(axis=1) / (r.trajectory.mass * 9.81) for r in (free, both)]
    assert fz[1][0] >= 1.0 - 1e-6 and fz[0][0] < 0.9, (fz[0][0], fz[1][0])
    assert fz[1][-1] >= 1.0 - 1e-6, fz[1][-1]
    t = both.trajectory
    assert t.qd[-1, list(t.q_names).index("base_z")] >= -1e-6
    assert t.base_pos[-1, 0] >= 0.4 - 1e-6


def test_load_share_makes_a_cycle_use_every_contact(runner, tmp_path):
    """--load-share S: averaged over a cycle, each contact's normal force is at least S of an equal split
    of the body weight (here 0.9 of half a body weight per foot), as the row sum_k h_k (fn - S / nc) >= 0
    says; the row alone, evaluated by hand, is zero at an even split and negative below the share."""
    import casadi as ca

    from planner.constraints import load_share_rows

    FN, H = ca.SX.sym("fn", 3, 2), ca.SX.sym("h", 3)
    (name, expr, lo, hi), = load_share_rows(FN, H, 0.5)
    f = ca.Function("r", [FN, H], [expr])
    h = np.array([1.0, 0.9, 0.8])
    assert (name, lo, hi) == ("load_share", 0.0, np.inf)
    assert np.allclose(np.array(f(np.full((3, 2), 0.25), h)).ravel(), 0.0)            # exactly the share
    assert np.array(f(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.3]]), h)).ravel()[1] < 0   # one foot under it
    r = plan(runner, PlanSettings(task="cycle", nodes=30, load_share=0.9), tmp_path, quiet=True)
    assert r.converged, r.report["status"]
    t = r.trajectory
    dt = np.diff(t.t)
    mean = (t.contact_force[:, :, 2] * dt[:, None]).sum(axis=0) / dt.sum() / (t.mass * 9.81)
    assert np.all(mean >= 0.9 * 0.5 - 1e-4), mean          # without the row this cycle limps: 0.27 / 0.73 bw
    assert r.report["settings"]["load_share"] == 0.9
    with pytest.raises(PlannerInputError, match="--load-share 1.5: must be a number from 0 to 1"):
        PlanSettings(task="cycle", load_share=1.5).validate()
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args

    ap = build_parser()
    assert settings_from_args(runner, ap.parse_args(["plan", "finger_runner", "--cycle"])).load_share == PlanSettings.load_share
    assert settings_from_args(runner, ap.parse_args(["plan", "finger_runner", "--cycle", "--load-share", "0"])).load_share == 0


def test_character_file_load_share_is_the_characters_default(tmp_path):
    """[planning] load_share sets the character's default, the command line overrides it, and a share
    above 1 is refused naming the element."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from urdf_io import MorphologyError, characters_dir

    src = characters_dir() / "finger_runner" / "finger_runner.toml"
    text = src.read_text().replace('urdf = "', f'urdf = "{src.parent}/', 1)
    toml = tmp_path / "fr.toml"
    toml.write_text(text.replace("[planning]", "[planning]\nload_share = 0.5", 1))
    ap = build_parser()
    m = load_character(toml)
    assert m.planning.load_share == 0.5
    assert settings_from_args(m, ap.parse_args(["plan", str(toml), "--cycle"])).load_share == 0.5
    assert settings_from_args(m, ap.parse_args(["plan", str(toml), "--cycle", "--load-share", "0"])).load_share == 0
    toml.write_text(text.replace("[planning]", "[planning]\nload_share = 1.5", 1))
    with pytest.raises(MorphologyError, match="planning.load_share"):
        load_character(toml)


def test_cli_contact_rules_default_on_and_switch_off(tmp_path):
    """The defaults are the settings' (loaded feet stick, force only on landed feet, loading rate 60 bw/s);
    --slide, --no-land-first and --max-loading-rate 0 give the first round's rules back; a character
    file's [planning] max_loading_rate sets the character's default and the command line overrides it."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from urdf_io import characters_dir, load_character

    m = load_character("finger_runner")
    ap = build_parser()
    d = settings_from_args(m, ap.parse_args(["plan", "finger_runner"]))
    assert (d.no_slide, d.contact_at_start) == (PlanSettings.no_slide, PlanSettings.contact_at_start) == (True, True)
    assert d.max_loading_rate == PlanSettings.max_loading_rate == m.planning.max_loading_rate == 60.0
    assert settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--no-slide", "--land-first"])) == d
    o = settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--slide", "--no-land-first",
                                             "--max-loading-rate", "0"]))
    assert (o.no_slide, o.contact_at_start, o.max_loading_rate) == (False, False, None)
    with pytest.raises(SystemExit):                       # one rule, one answer
        ap.parse_args(["plan", "finger_runner", "--slide", "--no-slide"])
    src = characters_dir() / "finger_runner" / "finger_runner.toml"
    toml = tmp_path / "finger_runner.toml"
    text = src.read_text().replace("[planning]", "[planning]\nmax_loading_rate = 0", 1)
    toml.write_text(text.replace('urdf = "', f'urdf = "{src.parent}/', 1))
    m0 = load_character(toml)
    assert m0.planning.max_loading_rate == 0
    assert settings_from_args(m0, ap.parse_args(["plan", str(toml)])).max_loading_rate is None
    assert settings_from_args(m0, ap.parse_args(["plan", str(toml), "--max-loading-rate", "40"])).max_loading_rate == 40
    # a plan for position-controlled servos keeps the first round's rules unless told (bench/NOTES.md)
    servos = str(characters_dir() / "finger_runner" / "servos.toml")
    sv = settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--servos", servos]))
    assert (sv.no_slide, sv.contact_at_start, sv.max_loading_rate) == (False, False, None)
    sv = settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--servos", servos, "--no-slide", "--land-first",
                                              "--max-loading-rate", "50"]))
    assert (sv.no_slide, sv.contact_at_start, sv.max_loading_rate) == (True, True, 50)
    # FATROP cannot hold the loading-rate rows: without a rate given, none
    fs = settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--solver", "fatrop"]))
    assert fs.max_loading_rate is None and (fs.no_slide, fs.contact_at_start) == (True, True)


def test_cli_standing_start_and_landed_end_switches_and_fatrop_refuses_them():
    """--standing-start / --no-standing-start and --landed-end / --no-landed-end set the rules (one answer
    each), the defaults are the settings';
    FATROP's stage-wise form cannot take its row, and says so instead of failing in the solver."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from urdf_io import load_character

    m = load_character("finger_runner")
    ap = build_parser()
    assert settings_from_args(m, ap.parse_args(["plan", "finger_runner"])).standing_start == PlanSettings.standing_start
    assert settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--standing-start"])).standing_start
    assert not settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--no-standing-start"])).standing_start
    with pytest.raises(SystemExit):
        ap.parse_args(["plan", "finger_runner", "--standing-start", "--no-standing-start"])
    assert settings_from_args(m, ap.parse_args(["plan", "finger_runner"])).landed_end == PlanSettings.landed_end
    assert settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--landed-end"])).landed_end
    assert not settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--no-landed-end"])).landed_end
    for kw in (dict(standing_start=True), dict(landed_end=True)):
        with pytest.raises(PlannerInputError, match="standing start or the landed end"):
            PlanSettings(solver="fatrop", max_loading_rate=None, **kw).validate()
    fs = settings_from_args(m, ap.parse_args(["plan", "finger_runner", "--solver", "fatrop"]))
    assert not (fs.standing_start or fs.landed_end)      # dropped with FATROP unless asked for


def test_cli_bad_loading_rate_is_one_line_and_writes_nothing(plan_cli_error):
    line, err = plan_cli_error("--max-loading-rate", "-5")
    assert "--max-loading-rate" in line and "body weights per second" in line, err


def test_tighten_stage_is_skipped_only_when_eps_and_every_residual_are_in_tolerance(runner, tmp_path):
    """A fine stage that met IPOPT's tol with eps above half the tolerance skips the tighten stage when
    eps is within it and every residual of the result holds; not when eps is above it, nor when a
    residual fails (here one node's knee moved 0.01 rad: the integration defect)."""
    from planner.nlp import build_nlp
    from planner.plan import _tighten_needed, values_from_trajectory

    s = PlanSettings(nodes=20, distance=0.4)
    r = plan(runner, s, tmp_path, quiet=True)
    assert r.converged
    dyn = get_dynamics(runner, s.mode)
    nlp = build_nlp(runner, dyn, s)
    vals = values_from_trajectory(r.trajectory, nlp)

    def needed(eps, bump=0.0):
        v = {k: np.array(a, dtype=float, copy=True) for k, a in vals.items()}
        v["eps"][:] = eps
        v["q"][10, 3] += bump
        return _tighten_needed(s, nlp, dyn, runner, nlp.vars.pack(v), quiet=True)

    assert not needed(0.7e-4) and not needed(0.97e-4)
    assert needed(1.05e-4)
    assert needed(0.7e-4, bump=0.01)


def test_tighten_stage_brings_eps_within_tolerance(runner, tmp_path):
    """A fine stage that meets IPOPT's tol with eps above half the complementarity tolerance goes on
    (here provoked by a weak eps weight) until eps is within it, and says so in the report."""
    from planner.plan import TIGHTEN, TIGHTEN_LAST
    from planner.residuals import TOLERANCES

    r = plan(runner, PlanSettings(nodes=20, distance=0.5, eps_weight=1.0), tmp_path, quiet=True)
    st = {s["stage"]: s for s in r.report["stages"]}
    assert "tighten" in st and st["tighten"]["stage1_eps"] > TIGHTEN * TOLERANCES["max_complementarity"]
    assert r.converged and r.report["eps"] <= TIGHTEN_LAST * TOLERANCES["max_complementarity"] + 1e-12
    assert (tmp_path / "solver_tighten.log").stat().st_size > 0


def test_cap_stage_takes_over_when_the_tighten_stage_fails(runner, tmp_path, monkeypatch):
    """When the tighten stage stops at its limit (here a limit of one iteration), the fine stage's
    result is re-solved with eps bounded, down to half the tolerance, warm-started from its
    multipliers; the report lists each cap stage with the eps it started from and its bound."""
    import planner.plan as P
    from planner.residuals import TOLERANCES

    monkeypatch.setattr(P, "TIGHTEN_MAX_ITER", 1)
    cap = P.TIGHTEN * TOLERANCES["max_complementarity"]
    r = plan(runner, PlanSettings(nodes=20, distance=0.5, eps_weight=1.0), tmp_path, quiet=True)
    names = [s["stage"] for s in r.report["stages"]]
    assert names[:3] == ["coarse", "fine", "tighten"] and r.report["stages"][2]["status"] != "Solve_Succeeded"
    caps = [s for s in r.report["stages"] if s["stage"] == "cap"]
    assert caps and caps[0]["stage1_eps"] > cap and caps[-1]["cap"] == pytest.approx(cap)
    assert [c["cap"] for c in caps] == sorted((c["cap"] for c in caps), reverse=True)
    assert r.converged and r.report["eps"] <= cap + 1e-12, r.status
    assert "cap stage" in r.status
    assert any(p.stat().st_size > 0 for p in tmp_path.glob("solver_cap*.log"))


def test_a_tighten_stage_on_its_way_goes_on_from_its_last_iterate(runner, tmp_path, monkeypatch):
    """A tighten stage at its limit whose eps fell to half or less goes on once more from its last
    iterate, with its multipliers (HyQ's 8 m: 3.05e-4 to 1.07e-4 in 400 iterations, still falling); the
    second round starts where the first stopped, and the cap stages take over after it."""
    import planner.plan as P

    monkeypatch.setattr(P, "TIGHTEN_MAX_ITER", 10)
    r = plan(runner, PlanSettings(nodes=20, distance=0.5, eps_weight=1.0), tmp_path, quiet=True)
    tight = [s for s in r.report["stages"] if s["stage"] == "tighten"]
    assert len(tight) == 2 and all(t["iterations"] == 10 for t in tight)
    assert tight[1]["stage1_eps"] <= P.TIGHTEN_PROGRESS * tight[0]["stage1_eps"]
    assert (tmp_path / "solver_tighten1.log").stat().st_size > 0
    assert r.converged, r.status


def test_progress_lines_name_the_contact_rules():
    from planner.plan import contact_rules_text

    assert contact_rules_text(PlanSettings()) == ("loaded feet stick, feet land before they load, force changes at "
                                                  "most 60 bw/s, at most 3 bw per contact")
    old = PlanSettings(no_slide=False, contact_at_start=False, max_loading_rate=None, max_grf=None)
    assert contact_rules_text(old) == ("loaded feet may slide on the cone, force may come while a foot falls in, "
                                       "no loading-rate limit, no force cap")


def test_the_iteration_monitor_stops_on_target_or_on_an_accepted_iterate():
    """The stage stop: at the first iterate with eps on target and every row within the tolerance; or,
    with an accept test, at one with eps on target, rows within ACCEPT_VIOL x the tolerance and the
    test passing (tried every ACCEPT_EVERY iterations); never with eps above the target."""
    import threading
    from types import SimpleNamespace

    from planner.ipopt import ACCEPT_EVERY, ACCEPT_VIOL, _Monitor

    lbg, ubg, tol = np.zeros(2), np.zeros(2), 1e-7
    tried = []

    def run(eps, viol, accept=None, n=1):
        mon = _Monitor(3, 2, threading.Event(), None, 2, SimpleNamespace(eps=0.0), (1e-4, lbg, ubg, tol), accept)
        out = []
        for _ in range(n):
            out.append(int(mon.eval([np.array([0.0, 0.0, eps]), 0.0, np.array([viol, 0.0])])[0]))
        return mon.reached, out

    assert run(5e-5, 0.5 * tol) == (True, [1])                       # on target
    assert run(5e-5, 5 * tol) == (False, [0])                        # rows above the tolerance, no test
    assert run(5e-5, 5 * tol, lambda x: tried.append(1) or True) == (True, [1])   # the plan passes its check
    assert run(2e-4, 0.5 * tol, lambda x: True) == (False, [0])      # eps above target: never
    assert run(5e-5, 2 * ACCEPT_VIOL * tol, lambda x: True) == (False, [0])       # rows too far off to try
    calls = []
    reached, out = run(5e-5, 5 * tol, lambda x: calls.append(1) and False, n=2 * ACCEPT_EVERY)
    assert not reached and out == [0] * (2 * ACCEPT_EVERY) and len(calls) == 2      # throttled


def test_speed_limit_sets_the_horizon_of_a_reach(runner, tmp_path, capsys):
    """max_froude bounds a reach's mean speed by sqrt(F g L): the steps' lower bound rises so the horizon is
    at least distance / that speed (a real solve keeps it), reach_nodes names the nodes that span it, the
    command line grows the default horizon to fit, drops the character's default limit when --nodes are
    too few for it (and says so), and refuses an asked limit the nodes cannot hold."""
    import math

    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import fit_speed_limit, settings_from_args
    from planner.nlp import characteristic_length, initial_pose, min_duration
    from planner.plan import reach_nodes

    dyn = get_dynamics(runner, "sagittal")
    L = characteristic_length(runner, dyn, initial_pose(runner, dyn))
    s = PlanSettings(distance=8.0, max_froude=0.4)
    T = 8.0 / math.sqrt(0.4 * 9.81 * L)
    assert math.isclose(min_duration(s, L), T)
    n = reach_nodes(runner, s)
    assert n > 150 and n * s.hm >= T and (n - 1) * s.hm < T * 1.2
    assert reach_nodes(runner, PlanSettings(distance=8.0)) == 150         # no limit: the nodes given
    assert reach_nodes(runner, PlanSettings(distance=1.0, max_froude=0.4)) == 150   # it fits already
    with pytest.raises(PlannerInputError, match="--max-froude"):
        PlanSettings(max_froude=-1.0).validate()
    ap = build_parser()
    d = settings_from_args(runner, ap.parse_args(["plan", "finger_runner"]))
    assert d.max_froude == runner.planning.max_froude == 0.4
    assert settings_from_args(runner, ap.parse_args(["plan", "finger_runner", "--max-froude", "0"])).max_froude is None
    args = ap.parse_args(["plan", "finger_runner"])
    assert fit_speed_limit(runner, d, args).nodes == n
    from urdf_io import characters_dir
    src = characters_dir() / "finger_runner" / "finger_runner.toml"
    toml = tmp_path / "finger_runner.toml"                 # a character file's own default: 0 = no limit
    text = src.read_text().replace("[planning]", "[planning]\nmax_froude = 0", 1)
    toml.write_text(text.replace('urdf = "', f'urdf = "{src.parent}/', 1))
    m0 = load_character(toml)
    assert m0.planning.max_froude == 0
    a0 = ap.parse_args(["plan", str(toml)])
    assert fit_speed_limit(m0, settings_from_args(m0, a0), a0).nodes == 150
    args = ap.parse_args(["plan", "finger_runner", "--nodes", "150"])
    dropped = fit_speed_limit(runner, settings_from_args(runner, args), args)
    assert dropped.nodes == 150 and dropped.max_froude is None
    assert "planned without it" in capsys.readouterr().err
    with pytest.raises(ImpossibleTaskError, match=f"--nodes {n}"):
        plan(runner, PlanSettings(distance=8.0, nodes=150, max_froude=0.4), tmp_path / "refused", quiet=True)
    assert not (tmp_path / "refused").exists()
    # a real solve: 1 m in 40 steps of at most 20 ms at Froude <= 0.34 takes at least 0.78 s of the 0.8 allowed
    F = round((1.0 / 0.78) ** 2 / (9.81 * L), 6)
    code = main(["plan", "finger_runner", "--distance", "1", "--nodes", "40", "--max-froude", str(F), "--tries", "1",
                 "--out", str(tmp_path / "slow"), "--quiet"])
    assert code == exitcodes.OK
    rep = json.loads((tmp_path / "slow" / "report.json").read_text())
    assert rep["settings"]["max_froude"] == F
    assert rep["duration_s"] >= 0.78 - 1e-5 and rep["froude"] <= F * (1 + 1e-6)
