"""Mirror-symmetric cycles: which joint and contact is which one's twin, the rows that mirror a cycle's
halves, and a real solve whose second half is its first with left and right swapped."""
from __future__ import annotations

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from planner.constraints import symmetric_rows
from planner.dynamics import get_dynamics
from planner.errors import PlannerInputError
from planner.settings import PlanSettings
from planner.symmetry import coordinate_mirror
from tests.plan_support import quad
from urdf_io import errors as E
from urdf_io import load_character
from urdf_io.skeleton import Skeleton
from urdf_io.symmetry import mirror_of


def _twins(m):
    mi = mirror_of(m)
    names = m.joint_names
    return {names[i]: (names[t] if t >= 0 else None, s) for i, (t, s) in enumerate(zip(mi.joint, mi.sign))}, mi


def test_the_bundled_characters_are_their_own_mirror_images():
    tw, mi = _twins(load_character("humanoid"))
    assert tw["left_hip"] == ("right_hip", 1.0) and tw["right_knee"] == ("left_knee", 1.0)
    assert tw["waist"] == ("waist", 1.0)               # a pitch joint on the midline keeps its angle
    m = load_character("canine")
    mi = mirror_of(m)
    names = [c.name for c in m.contacts]
    assert {names[c]: names[t] for c, t in enumerate(mi.contact)}["front_left_foot"] == "front_right_foot"


def test_abduction_twins_turn_the_other_way_and_pitch_twins_the_same():
    tw, _ = _twins(quad())
    assert tw["lf_abd"] == ("rf_abd", -1.0)            # both about +x: the mirrored motion has the opposite angle
    assert tw["lf_hip"] == ("rf_hip", 1.0) and tw["rh_knee"] == ("lh_knee", 1.0)


def _lopsided():
    """The test quadruped with its left front leg 5 cm further forward than its right."""
    sk = Skeleton("lopsided").base("torso", mass=4.0, size=(0.4, 0.2, 0.08))
    for name, x, y in (("lf", 0.25, 0.1), ("rf", 0.2, -0.1), ("lh", -0.2, 0.1), ("rh", -0.2, -0.1)):
        sk.segment(f"{name}_upper", "torso", f"{name}_hip", at=(x, y, 0.0), length=0.2, mass=0.3, effort=10.0)
        sk.segment(f"{name}_lower", f"{name}_upper", f"{name}_knee", length=0.2, mass=0.2, effort=10.0,
                   contact=f"{name}_foot")
    return sk.build()


def test_a_body_that_is_not_its_own_mirror_image_is_refused_by_joint():
    with pytest.raises(E.AsymmetryError) as e:
        mirror_of(_lopsided())
    msg = str(e.value)
    assert "'lf_hip'" in msg and "'rf_hip'" in msg and "mirror" in msg
    assert "lf_knee" not in msg                        # the limb's first joint is named, not its descendants


def test_a_joint_without_a_twin_that_carries_no_contact_moves_freely():
    """A pack hung off one side (as OP3's head tilt sits 19 mm off the midline): no twin, no rows."""
    m = quad(payload_offset=0.05, payload=0.2)
    tw, _ = _twins(m)
    assert tw["pack_joint"] == (None, 0.0) and tw["lf_abd"] == ("rf_abd", -1.0)
    cm = coordinate_mirror(m, get_dynamics(m, "3d").layout)
    i = list(get_dynamics(m, "3d").layout.q_names).index("pack_joint")
    assert cm.sign[i] == 0.0


def test_symmetric_rows_vanish_on_a_mirrored_cycle_only():
    """A 3d state sequence whose second half is its first mirrored (y, roll, yaw and the abductions change
    sign, left and right swap) and moved on by half the stride satisfies the rows; a plain repeat does not."""
    m = quad()
    lay = get_dynamics(m, "3d").layout
    cm = coordinate_mirror(m, lay)
    names = list(lay.q_names)
    rng = np.random.default_rng(3)
    N, h, speed = 6, 3, 0.4
    H = np.ones(N)
    H[h:] = H[:h] = rng.uniform(0.8, 1.0, h)
    T = float(H.sum()) * 0.02
    Q, QD = np.zeros((N + 1, lay.nq)), np.zeros((N + 1, lay.nq))
    Q[:h + 1], QD[:h + 1] = rng.normal(size=(h + 1, lay.nq)), rng.normal(size=(h + 1, lay.nq))
    shift = np.zeros(lay.nq)
    shift[names.index("base_x")] = speed * T / 2
    for k in range(h + 1):                            # node h is mirrored from node 0 before node 2h from it
        Q[k + h], QD[k + h] = cm.apply(Q[k]) + shift, cm.apply(QD[k])
    assert Q[h, names.index("base_y")] == -Q[0, names.index("base_y")]
    assert Q[h, names.index("rf_abd")] == -Q[0, names.index("lf_abd")]
    FN = np.zeros((N, 4))
    FN[:h] = rng.uniform(0, 1, (h, 4))
    FN[h:] = FN[:h][:, cm.contact]

    def worst(Qa, QDa):
        rows = symmetric_rows(ca.DM(Qa), ca.DM(QDa), ca.DM(H), ca.DM(FN), T, names, cm, speed)
        return float(np.abs(np.array(ca.vertcat(*[ca.vec(e) for _, e, _, _ in rows]))).max())

    assert worst(Q, QD) < 1e-12
    Q2 = Q.copy()
    for k in range(h + 1):                            # the halves repeat unmirrored
        Q2[k + h] = Q2[k] + shift
    assert worst(Q2, QD) > 1e-2


@pytest.mark.parametrize("kw, words", [
    (dict(task="reach", symmetric=True), "--symmetric: is for a --cycle"),
    (dict(task="cycle", symmetric=True, nodes=21), "--nodes 21: a --symmetric cycle needs an even number"),
    (dict(task="cycle", symmetric=True, mode="3d", turn_rate=0.3), "turning gait is not its own mirror image"),
])
def test_settings_that_cannot_mirror_are_refused(kw, words):
    with pytest.raises(PlannerInputError, match=words):
        PlanSettings(**kw).validate()


def test_a_lopsided_body_asked_for_a_symmetric_cycle_exits_2_naming_the_joint(tmp_path):
    from urdf_io.writer import write_character

    toml = write_character(_lopsided(), tmp_path / "lopsided")
    r = subprocess.run([sys.executable, "-m", "gaitforge", "plan", str(toml), "--cycle", "--symmetric",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "joint 'lf_hip'" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out" / "trajectory.npz").exists()


def test_a_symmetric_cycle_mirrors_its_halves(tmp_path, _private_dynamics_cache):
    """The Finger Runner's cycle with --symmetric (20 nodes, a real IPOPT solve of a few seconds): its
    second half is its first with the legs swapped, to the rows' tolerance, and both feet share the
    load alike."""
    out = tmp_path / "sym"
    r = subprocess.run([sys.executable, "-m", "gaitforge", "plan", "finger_runner", "--cycle", "--symmetric",
                        "--nodes", "20", "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["converged"]
    # the law's period multiplier in the plan's own linearisation: a small error shrinks each period
    assert 0 < rep["feedback"]["period_multiplier"] < 1
    from planner.trajectory import Trajectory

    tr = Trajectory.load(out / "trajectory.npz")
    m = load_character("finger_runner")
    cm = coordinate_mirror(m, get_dynamics(m, "sagittal").layout)
    N = tr.q.shape[0] - 1
    h = N // 2
    names = list(tr.q_names)
    shift = np.zeros(len(names))
    shift[names.index("base_x")] = (tr.q[-1, 0] - tr.q[0, 0]) / 2
    assert np.abs(tr.q[h:] - (cm.apply(tr.q[:h + 1]) + shift)).max() < 1e-6
    assert np.abs(tr.qd[h:] - cm.apply(tr.qd[:h + 1])).max() < 1e-6
    assert np.allclose(np.diff(tr.t)[h:], np.diff(tr.t)[:h], atol=1e-9)
    F = tr.contact_force[:, :, 2]
    assert np.abs(F[h:] - F[:h][:, cm.contact]).max() < 1e-6 * tr.mass * 9.81 + 1e-9
    # a looping player's view: verify --loops 3 replays three periods on end, the reference moved on by
    # the stride each period
    js = tmp_path / "v.json"
    subprocess.run([sys.executable, "-m", "gaitforge", "verify", str(out), "--loops", "3", "--json", str(js)],
                   capture_output=True, text=True, timeout=600)
    v = json.loads(js.read_text())
    assert v["loops"] == 3
    stride = float(tr.base_pos[-1, 0] - tr.base_pos[0, 0])
    assert v["replay"]["planned_distance_m"] == pytest.approx(3 * stride, rel=1e-9)
    assert "in 3 periods" in next(c["detail"] for c in v["checks"] if c["name"] == "distance")
    loads = rep["loads"]["contacts"]
    assert loads["left_tip"]["duty_factor"] == pytest.approx(loads["right_tip"]["duty_factor"], abs=1e-6)
    assert loads["left_tip"]["duty_factor"] > 0.1
    assert loads["left_tip"]["peak_normal_bw"] == pytest.approx(loads["right_tip"]["peak_normal_bw"], rel=1e-6)


def test_gaitforge_plan_mirrors_a_straight_cycle_of_a_mirror_image_body_by_default(tmp_path):
    """The command line's default: on for a cycle of a body that is its own mirror image with an even
    number of steps; off for a reach, an odd --nodes, a lopsided body, --no-symmetric, a turn, and a
    character file's [planning] symmetric = false (which the writer keeps)."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from urdf_io import characters_dir
    from urdf_io.writer import write_character

    ap = build_parser()
    runner = load_character("finger_runner")

    def sym(m, *argv):
        return settings_from_args(m, ap.parse_args(["plan", "x", *argv])).symmetric

    assert sym(runner, "--cycle") is True
    assert sym(runner) is False
    assert sym(runner, "--cycle", "--nodes", "41") is False
    assert sym(runner, "--cycle", "--no-symmetric") is False
    assert sym(_lopsided(), "--cycle") is False
    assert sym(quad(), "--cycle", "--plane", "3d", "--turn-rate", "20") is False
    src = characters_dir() / "finger_runner" / "finger_runner.toml"
    text = src.read_text().replace('urdf = "', f'urdf = "{src.parent}/', 1)
    toml = tmp_path / "fr.toml"
    toml.write_text(text.replace("[planning]", "[planning]\nsymmetric = false", 1))
    m = load_character(toml)
    assert m.planning.symmetric is False and sym(m, "--cycle") is False and sym(m, "--cycle", "--symmetric") is True
    again = load_character(write_character(m, tmp_path / "copy"))
    assert again.planning.symmetric is False
    with pytest.raises(PlannerInputError, match="--symmetric: is for a --cycle"):
        sym(runner, "--symmetric")


def test_info_says_whether_the_body_is_its_own_mirror_image(tmp_path, capsys):
    from gaitforge.cli import main
    from urdf_io.writer import write_character

    assert main(["info", "humanoid"]) == 0
    assert "mirror image: yes, 4 joint pairs" in capsys.readouterr().out
    assert main(["info", str(write_character(_lopsided(), tmp_path / "lopsided"))]) == 0
    out = capsys.readouterr().out
    assert "mirror image: no (joint 'lf_hip'" in out and "cycles are free" in out


def test_a_looped_cycle_repeats_its_period_moved_on_by_the_stride():
    """Trajectory.looped and Gains.looped: node k of period r is node k moved on by r strides, seamless at
    each seam; torques and gains repeat."""
    from dataclasses import replace

    from planner.gains import Gains
    from planner.trajectory import Trajectory
    from tests.hw_support import synthetic_trajectory

    tr = synthetic_trajectory(task="cycle")
    q, bp = tr.q.copy(), tr.base_pos.copy()
    q[:, 0] = bp[:, 0] = 0.5 * tr.t                   # it advances 0.5 m per period
    tr = replace(tr, q=q, base_pos=bp)
    d = tr.q[-1] - tr.q[0]
    three = tr.looped(3)
    three.validate()
    N = tr.n_intervals
    assert three.n_intervals == 3 * N and three.t[-1] == pytest.approx(3 * tr.t[-1])
    assert np.allclose(three.q[N:2 * N + 1], tr.q + d) and np.allclose(three.q[-1], tr.q[-1] + 2 * d)
    assert np.array_equal(three.tau[2 * N:], tr.tau) and three.base_pos[2 * N, 0] == pytest.approx(1.0)
    assert tr.looped(1) is tr and isinstance(three, Trajectory)
    nx = len(tr.q_names)
    g = Gains(tr.t, tuple(tr.q_names) + tuple(f"{n}_dot" for n in tr.q_names), np.hstack([tr.q, tr.qd]),
              tuple(tr.tau_names), tr.tau, np.ones((N, len(tr.tau_names), 2 * nx)), np.ones(len(tr.tau_names)))
    g3 = g.looped(3)
    g3.validate()
    assert np.allclose(g3.x_ref[:, :nx], three.q) and np.array_equal(g3.K[N:2 * N], g.K)


def _midline_biped():
    """Two legs drawn at the same place on the midline (a planar walker's), each a hip and a knee."""
    sk = Skeleton("midline").base("torso", mass=3.0, size=(0.2, 0.1, 0.3))
    for side in ("left", "right"):
        sk.segment(f"{side}_thigh", "torso", f"{side}_hip", at=(0.0, 0.0, -0.15), length=0.3, mass=0.4, effort=20.0)
        sk.segment(f"{side}_shin", f"{side}_thigh", f"{side}_knee", length=0.3, mass=0.2, effort=20.0, kind="knee",
                   contact=f"{side}_foot")
    return sk.build()


def test_legs_drawn_on_the_midline_are_each_others_twins_and_a_lone_leg_has_none():
    tw, mi = _twins(_midline_biped())
    assert tw["left_hip"] == ("right_hip", 1.0) and tw["left_knee"] == ("right_knee", 1.0) and mi.pairs == 2
    from tests.plan_support import hopper

    m = hopper()
    assert mirror_of(m).pairs == 0                    # its own mirror image, with nothing to swap
    with pytest.raises(PlannerInputError, match="no left-right pair of joints to swap"):
        coordinate_mirror(m, get_dynamics(m, "sagittal").layout)
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args

    assert settings_from_args(m, build_parser().parse_args(["plan", "x", "--cycle"])).symmetric is False


def test_a_lopsided_start_pose_plans_a_free_cycle_not_an_error():
    """A sagittal plan of a quadruped whose left front abduction starts at 0.05 rad holds that leg's pitch
    joints (their axes leave the plane) while their twins move: no mirror by default, and --symmetric
    says why."""
    from dataclasses import replace

    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args

    m = quad()
    m = replace(m, initial_joints=tuple(dict(m.initial_joints, lf_abd=0.05).items()))
    ap = build_parser()
    assert settings_from_args(m, ap.parse_args(["plan", "x", "--cycle"])).symmetric is False
    assert settings_from_args(quad(), ap.parse_args(["plan", "x", "--cycle"])).symmetric is True
    with pytest.raises(PlannerInputError, match="twin .* is held still"):
        coordinate_mirror(m, get_dynamics(m, "sagittal").layout)


def test_a_mirrored_3d_cycle_leaves_its_sideways_start_free():
    """y[k + N/2] = -y[k] centres the sway; y[0] is not pinned as well (a walk's sway and yaw cross zero
    a quarter period apart), while yaw[0] stays the time origin."""
    from planner.nlp import build_nlp

    m = quad()
    dyn = get_dynamics(m, "3d")
    names = list(dyn.layout.q_names)
    for sym, free in ((True, True), (False, False)):
        nlp = build_nlp(m, dyn, PlanSettings(mode="3d", task="cycle", speed=0.3, nodes=8, symmetric=sym).validate())
        lb, ub = (nlp.vars.view(a, "q") for a in (nlp.lbw, nlp.ubw))
        iy, iw = names.index("base_y"), names.index("base_yaw")
        assert bool(lb[0, iy] < ub[0, iy]) is free and lb[0, iw] == ub[0, iw] == 0.0


def test_a_mirrored_cycle_that_stalls_is_planned_free_too(tmp_path, _private_dynamics_cache):
    """plan_free_if_mirror_fails, real solves of the Finger Runner's 20-node cycle: the mirrored one cut
    off after 3 iterations (a stand-in for one that stalls), the free one as the command line plans it;
    the free plan replaces the mirrored one on disk and its report says what was tried first. With
    both cut off, the mirrored plan is kept as it was written."""
    from planner.plan import plan, plan_free_if_mirror_fails
    from planner.settings import PlanSettings

    m = load_character("finger_runner")
    s = PlanSettings(task="cycle", speed=1.0, nodes=20, symmetric=True).validate()
    calls = []

    def stalls_when_mirrored(m_, s_, out, **kw):
        calls.append(s_.symmetric)
        return plan(m_, s_.with_(max_iter=3) if s_.symmetric else s_, out, **kw)

    out = tmp_path / "cyc"
    r = plan_free_if_mirror_fails(m, s, out, planner=stalls_when_mirrored, quiet=True)
    assert calls == [True, False]
    assert r.converged and not r.report["settings"]["symmetric"]
    rep = json.loads((out / "report.json").read_text())
    assert rep["converged"] and rep["mirror_tried"]["iterations"] <= 3 * 3 + 3   # coarse + fine (+ tighten)
    assert "Maximum_Iterations" in rep["mirror_tried"]["status"]
    assert (out / "gains.npz").is_file()

    calls.clear()
    out2 = tmp_path / "both"
    r2 = plan_free_if_mirror_fails(m, s.with_(max_iter=3), out2, quiet=True)
    assert not r2.converged and r2.report["settings"]["symmetric"]
    rep2 = json.loads((out2 / "report.json").read_text())
    assert rep2["settings"]["symmetric"] and "mirror_tried" not in rep2
