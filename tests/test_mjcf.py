"""MuJoCo MJCF in: models written here in the style of the classic MuJoCo hopper, walker and ant
(planar or free root, hinge and slide joints, capsules giving mass by density, motors with gear and
ctrlrange), loaded into the Morphology and checked against MuJoCo's own compile of the same file."""
from __future__ import annotations

import math
import re
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitforge.cli import main as cli_main
from urdf_io import errors as E
from urdf_io import load_character
from tests.test_urdf_errors import raises

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.mujoco

# hopper: planar root (slide x, slide z with a ref, hinge y anchored above the body origin), a
# telescopic slide in the leg, a rotated foot body, explicit <inertial> on the thigh, damping
HOPPER = """
<mujoco model="hopper">
  <compiler angle="degree"/>
  <default><joint damping="0.5"/><geom density="800" friction="0.9"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="torso" pos="0 0 0.9">
      <joint name="rootx" type="slide" axis="1 0 0" damping="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" ref="0.9" damping="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" pos="0 0 0.05" damping="0"/>
      <geom type="capsule" fromto="0 0 0.15 0 0 -0.15" size="0.05"/>
      <body name="thigh" pos="0 0 -0.15">
        <joint name="thigh_joint" type="hinge" axis="0 -1 0" range="-120 10"/>
        <inertial pos="0.01 0 -0.12" mass="1.2" diaginertia="0.012 0.011 0.002" quat="0.99 0 0.14 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.04"/>
        <body name="shin" pos="0 0 -0.25">
          <joint name="shin_slide" type="slide" axis="0 0 1" range="-0.05 0.05" damping="2"/>
          <joint name="leg_joint" type="hinge" axis="0 -1 0" range="-120 0" pos="0 0 0.02"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.03"/>
          <body name="foot" pos="0 0 -0.25" euler="0 10 0">
            <joint name="foot_joint" type="hinge" axis="0 -1 0" range="-45 45"/>
            <geom type="capsule" fromto="-0.06 0 -0.03 0.12 0 -0.03" size="0.03"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="thigh_joint" gear="40" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="leg_joint" gear="40" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="foot_joint" gear="20" forcerange="-0.5 0.5" ctrlrange="-1 1"/>
    <motor joint="shin_slide" gear="1" ctrlrange="-300 300"/>
  </actuator>
</mujoco>
"""

# walker: planar root in the other order (z, x, y), two legs, box feet, ranges in radians, a knee
# drawn bent (ref)
WALKER = """
<mujoco model="walker">
  <compiler angle="radian"/>
  <default><geom density="1000"/><joint armature="0"/></default>
  <worldbody>
    <body name="torso" pos="0 0 0.8">
      <joint name="rootz" type="slide" axis="0 0 1"/>
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <joint name="rooty" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0.2 0 0 -0.05" size="0.05"/>
      <geom type="sphere" pos="0 0 0.25" size="0.06"/>
      <body name="r_thigh" pos="0 -0.05 -0.05">
        <joint name="r_hip" type="hinge" axis="0 1 0" range="-2 0.7"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04"/>
        <body name="r_leg" pos="0 0 -0.3">
          <joint name="r_knee" type="hinge" axis="0 1 0" range="0 2.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.035"/>
          <body name="r_foot" pos="0 0 -0.3">
            <joint name="r_ankle" type="hinge" axis="0 1 0" range="-0.7 0.7"/>
            <geom type="box" pos="0.04 0 -0.02" size="0.07 0.03 0.015"/>
          </body>
        </body>
      </body>
      <body name="l_thigh" pos="0 0.05 -0.05">
        <joint name="l_hip" type="hinge" axis="0 1 0" range="-2 0.7"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04"/>
        <body name="l_leg" pos="0 0 -0.3">
          <joint name="l_knee" type="hinge" axis="0 1 0" range="0 2.5" ref="0.3"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.035"/>
          <body name="l_foot" pos="0 0 -0.3">
            <joint name="l_ankle" type="hinge" axis="0 1 0" range="-0.7 0.7"/>
            <geom type="box" pos="0.04 0 -0.02" size="0.07 0.03 0.015"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="r_hip" gear="60" ctrlrange="-1 1"/><motor joint="r_knee" gear="60" ctrlrange="-1 1"/>
    <motor joint="r_ankle" gear="20" ctrlrange="-1 1"/><motor joint="l_hip" gear="60" ctrlrange="-1 1"/>
    <motor joint="l_knee" gear="60" ctrlrange="-1 1"/><motor joint="l_ankle" gear="20" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""

# ant: a free root, four legs; each hip body holds two hinges (yaw about z, then pitch about an
# oblique horizontal axis) at different anchors, so the reader must chain them; legs slope down
ANT_LEG = """
      <body name="{n}_hip" pos="{x} {y} 0" euler="0 0 {yaw}">
        <joint name="{n}_yaw" type="hinge" axis="0 0 1" range="-30 30"/>
        <joint name="{n}_pitch" type="hinge" axis="0 1 0" pos="0.02 0 0" range="-40 60"/>
        <geom type="capsule" fromto="0 0 0 0.15 0 -0.05" size="0.03"/>
        <body name="{n}_shin" pos="0.15 0 -0.05">
          <joint name="{n}_knee" type="hinge" axis="0 1 0" range="20 100" actuatorfrcrange="-12 12"/>
          <geom type="capsule" fromto="0 0 0 0.1 0 -0.2" size="0.025"/>
        </body>
      </body>"""
ANT = """
<mujoco model="ant">
  <compiler angle="degree"/>
  <default><geom density="500"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="torso" pos="0 0 0.4">
      <freejoint name="root"/>
      <geom type="sphere" size="0.12"/>
      <body name="camera_mount" pos="0.1 0 0.1"><geom type="box" size="0.02 0.03 0.02" density="2000"/></body>
      LEGS
    </body>
  </worldbody>
  <actuator>
    MOTORS
  </actuator>
</mujoco>
"""
LEGS = [("fl", 0.1, 0.1, 45), ("fr", 0.1, -0.1, -45), ("hl", -0.1, 0.1, 135), ("hr", -0.1, -0.1, -135)]
ANT = ANT.replace("LEGS", "".join(ANT_LEG.format(n=n, x=x, y=y, yaw=yaw) for n, x, y, yaw in LEGS)).replace(
    "MOTORS", "".join(f'<motor joint="{n}_{j}" gear="15" ctrlrange="-1 1"/>' for n, *_ in LEGS
                      for j in ("yaw", "pitch")))
FREE_AS_CHAIN = "".join(f'<joint name="base_{a}" type="{t}" axis="{ax}"/>' for a, t, ax in (
    ("x", "slide", "1 0 0"), ("y", "slide", "0 1 0"), ("z", "slide", "0 0 1"),
    ("yaw", "hinge", "0 0 1"), ("pitch", "hinge", "0 1 0"), ("roll", "hinge", "1 0 0")))


def write(folder: Path, text: str, name: str) -> Path:
    p = folder / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def compile_mj(text: str):
    model = mujoco.MjModel.from_xml_string(textwrap.dedent(text))
    model.dof_damping[:] = 0
    return model


def moving_joint_names(model, root_joints):
    return [model.joint(j).name for j in range(model.njnt) if model.joint(j).name not in root_joints]


# --- loading --------------------------------------------------------------------------------

def test_planar_hopper_loads_with_compiled_masses_ranges_and_efforts(tmp_path):
    m = load_character(write(tmp_path, HOPPER, "hopper.xml"))
    model = compile_mj(HOPPER)
    assert m.total_mass == pytest.approx(float(model.body_mass.sum()), rel=1e-12)
    assert m.joint_names == ("thigh_joint", "shin_slide", "leg_joint", "foot_joint")
    assert m.base.name == "torso"
    j = {x.name: x for x in m.joints}
    assert (j["thigh_joint"].lower, j["thigh_joint"].upper) == pytest.approx((math.radians(-120), math.radians(10)))
    assert j["shin_slide"].type == "prismatic" and (j["shin_slide"].lower, j["shin_slide"].upper) == (-0.05, 0.05)
    assert j["thigh_joint"].effort == pytest.approx(40.0)             # gear x ctrlrange
    assert j["foot_joint"].effort == pytest.approx(10.0)              # gear x forcerange beats gear x ctrlrange
    assert j["shin_slide"].effort == pytest.approx(300.0)
    assert j["thigh_joint"].damping == 0.5 and j["shin_slide"].damping == 2.0
    # two joints in one body: a massless frame between them
    assert "shin/shin_slide" in m.body_names and m.bodies[m.body_index("shin/shin_slide")].mass == 0.0
    assert [c.name for c in m.contacts] == ["foot"]
    assert any("planar root" in w for w in m.warnings)


def test_walker_ref_shifts_the_range_to_the_model_pose(tmp_path):
    m = load_character(write(tmp_path, WALKER, "walker.xml"))
    model = compile_mj(WALKER)
    assert m.total_mass == pytest.approx(float(model.body_mass.sum()), rel=1e-12)
    assert m.joint_names == tuple(moving_joint_names(model, {"rootx", "rootz", "rooty"}))
    j = {x.name: x for x in m.joints}
    assert (j["l_knee"].lower, j["l_knee"].upper) == pytest.approx((-0.3, 2.2))
    assert (j["r_knee"].lower, j["r_knee"].upper) == pytest.approx((0.0, 2.5))
    assert any("ref" in w and "l_knee by -0.3" in w for w in m.warnings)   # the range moved by -0.3


def test_free_ant_loads_and_merges_its_weld(tmp_path):
    m = load_character(write(tmp_path, ANT, "ant.xml"))
    model = compile_mj(ANT)
    assert m.total_mass == pytest.approx(float(model.body_mass.sum()), rel=1e-12)
    assert set(m.joint_names) == set(moving_joint_names(model, {"root"}))
    assert "camera_mount" in m.base.links                            # a body without joints is merged
    assert sorted(c.name for c in m.contacts) == ["fl_shin", "fr_shin", "hl_shin", "hr_shin"]
    knee = {x.name: x for x in m.joints}["fl_knee"]
    assert knee.effort == pytest.approx(12.0)                           # actuatorfrcrange
    assert knee.lower == pytest.approx(math.radians(20))
    assert any("free joint 'root'" in w for w in m.warnings)


# --- dynamics against MuJoCo -----------------------------------------------------------------

def _compare(morph, mode, model, rng, trials=4):
    from planner.dynamics import build_dynamics

    d = build_dynamics(morph, mode)
    lay = d.layout
    data = mujoco.MjData(model)
    names = {"base_x": "rootx", "base_z": "rootz", "base_pitch": "rooty"} if mode == "sagittal" else {}
    jid = [model.joint(names.get(n, n)).id for n in lay.q_names]
    dof = np.array([model.jnt_dofadr[j] for j in jid])
    adr = np.array([model.jnt_qposadr[j] for j in jid])
    for _ in range(trials):
        q = rng.uniform(-0.6, 0.6, lay.nq)
        qd = rng.uniform(-2, 2, lay.nq)
        data.qpos[:] = model.qpos0
        data.qvel[:] = 0
        data.qpos[adr] = model.qpos0[adr] + q        # our angles count from the model pose
        data.qvel[dof] = qd
        mujoco.mj_forward(model, data)
        full = np.zeros((model.nv, model.nv))
        try:
            mujoco.mj_fullM(model, data, full)      # MuJoCo >= 3.3: (m, d, dst)
        except TypeError:  # pragma: no cover - older MuJoCo
            mujoco.mj_fullM(model, full, data.qM)
        M_mj = full[np.ix_(dof, dof)]
        M = np.array(d.mass_matrix(q))
        assert np.abs(M - M_mj).max() <= 1e-8 * np.abs(M_mj).max(), (morph.name, mode, "M")
        h = np.array(d.bias(q, qd)).ravel()
        h_mj = data.qfrc_bias[dof]
        assert np.abs(h - h_mj).max() <= 1e-8 * max(np.abs(h_mj).max(), 1.0), (morph.name, mode, "bias")


@pytest.mark.parametrize("text", [HOPPER, WALKER], ids=["hopper", "walker"])
def test_planar_root_dynamics_match_mujoco(tmp_path, text):
    m = load_character(write(tmp_path, text, "model.xml"))
    _compare(m, "sagittal", compile_mj(text), np.random.default_rng(0))


def test_free_root_dynamics_match_mujoco(tmp_path):
    m = load_character(write(tmp_path, ANT, "ant.xml"))
    chain = compile_mj(ANT.replace('<freejoint name="root"/>', FREE_AS_CHAIN))
    _compare(m, "3d", chain, np.random.default_rng(1))


# --- character files, the command line, refusals ---------------------------------------------

def test_character_file_points_at_mjcf(tmp_path):
    write(tmp_path, HOPPER, "hopper.xml")
    toml = write(tmp_path, """
        mjcf = "hopper.xml"
        [[contacts]]
        link = "foot"
        point = [0.12, 0.0, -0.06]
        [[contacts]]
        link = "foot"
        name = "heel"
        point = [-0.06, 0.0, -0.06]
        [joints.leg_joint]
        kind = "knee"
        bend = "negative"
        [initial]
        joints = { leg_joint = -0.3 }
        """, "hop.toml")
    m = load_character(toml)
    assert [c.name for c in m.contacts] == ["foot", "heel"] and m.joints[2].kind == "knee"
    assert dict(m.initial_joints) == {"leg_joint": -0.3}
    # urdf = "x.xml" is read as MJCF too
    toml.write_text(toml.read_text().replace("mjcf =", "urdf ="))
    assert load_character(toml).joint_names == m.joint_names


def test_info_on_an_mjcf(tmp_path, capsys):
    p = write(tmp_path, WALKER, "walker.xml")
    assert cli_main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "walker: " in out and "r_knee" in out and "contacts guessed at r_foot_heel, r_foot_toe, l_foot_heel" in out


BALL = """<mujoco><worldbody><body name="b" pos="0 0 1"><freejoint/><geom type="sphere" size="0.1"/>
  <body name="arm"><joint name="shoulder" type="ball"/><geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02"/>
  </body></body></worldbody></mujoco>"""
FREE_BELOW = BALL.replace('type="ball"', 'type="free"')
ODD_ROOT = HOPPER.replace('<joint name="rootx" type="slide" axis="1 0 0" damping="0"/>', "")
BAD_XML = "<mujoco><worldbody><body name='b'></worldbody></mujoco>"
NOT_COMPILABLE = "<mujoco><worldbody><body name='b'><joint type='hinge'/><geom type='sphere' size='-1'/></body></worldbody></mujoco>"
TWO_ROBOTS = """<mujoco><worldbody>
  <body name="a"><freejoint/><geom type="sphere" size="0.1"/></body>
  <body name="b" pos="1 0 0"><freejoint/><geom type="sphere" size="0.1"/></body></worldbody></mujoco>"""


@pytest.mark.parametrize("text,exc,needles", [
    (BALL, E.UnsupportedJointError, ["joint 'shoulder'", "ball"]),
    (FREE_BELOW, E.MJCFCompileError, ["free joint", "arm"]),           # MuJoCo refuses it itself
    (ODD_ROOT, E.UnsupportedJointError, ["body 'torso'", "'rootz'", "planar root"]),
    (BAD_XML, E.URDFSyntaxError, ["line"]),
    (NOT_COMPILABLE, E.MJCFCompileError, ["MuJoCo could not compile it"]),
    (TWO_ROBOTS, E.RootError, ["several moving bodies", "a, b"]),
], ids=["ball", "free-below-root", "odd-root", "malformed", "uncompilable", "two-robots"])
def test_refused_mjcf(tmp_path, text, exc, needles):
    p = write(tmp_path, text, "bad.xml")
    raises(exc, load_character, p, contains=[p, *needles])
    assert cli_main(["info", str(p)]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("text", [HOPPER, "PASSIVE_WALKER"], ids=["hopper", "walker-spring-ankles"])
def test_planar_root_models_plan_one_metre(tmp_path, text):
    """The walker's ankles are passive springs: the plan never drives them, its law leaves them out, and
    the replay's model has their springs."""
    from planner.gains import Gains
    from planner.plan import plan
    from planner.settings import PlanSettings
    from sim_playback.replay import ReplaySettings, build_model

    m = load_character(write(tmp_path, PASSIVE_WALKER if text == "PASSIVE_WALKER" else text, "model.xml"))
    r = plan(m, PlanSettings(nodes=40, distance=1.0), tmp_path / "out", quiet=True)
    assert r.converged, r.report["status"]
    tr = r.trajectory
    assert tr.base_pos[-1, 0] >= 1.0 - 1e-6
    passive = [j.name for j in m.joints if j.passive]
    assert len(passive) == (2 if text == "PASSIVE_WALKER" else 0)
    g = Gains.load(tmp_path / "out" / "gains.npz")
    assert set(g.u_names) == set(tr.tau_names) - set(passive)
    for n in passive:
        i = list(tr.tau_names).index(n)
        assert tr.joint_effort_max[i] == 0 and np.all(tr.tau[:, i] == 0)
        assert np.ptp(tr.q[:, tr.n_base + i]) > 0.05            # it moves, by the body's dynamics
        mm = build_model(m, tr, ReplaySettings(), 0.5)
        assert mm.model.jnt_stiffness[mm.model.joint(n).id] == 20.0
    if passive:
        # the contact-aware QP leaves the passive torques out of its dynamics rather than fixing them at
        # 0 (which made DAQP fail most of its solves, falling back to the planned torques)
        from sim_playback.replay import length_scale, replay

        rw = replay(tr, m, ReplaySettings(control="wbc"), length=length_scale(tr, r.report))
        failed = re.search(r"(\d+) QPs failed", rw.control_detail)
        assert failed is None or int(failed.group(1)) < 0.05 * len(rw.t) * 5, rw.control_detail


def test_ranges_that_look_like_radians_under_the_degree_default_are_flagged(tmp_path):
    body = """
  <worldbody>
    <body name="torso" pos="0 0 0.5"><freejoint/><geom type="box" size="0.05 0.08 0.05" mass="2"/>
      <body name="thigh" pos="0 0 -0.05"><joint name="hip" type="hinge" axis="0 1 0" range="-1.2 1.2"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02" mass="0.3"/></body></body>
  </worldbody>
</mujoco>"""
    default = load_character(write(tmp_path, "<mujoco model='d'>" + body, "d.xml"))
    assert any("<compiler angle" in w for w in default.warnings)
    radians = load_character(write(tmp_path, "<mujoco model='r'><compiler angle='radian'/>" + body, "r.xml"))
    assert not any("<compiler angle" in w for w in radians.warnings)
    assert abs(radians.joints[0].upper - 1.2) < 1e-9


def test_a_box_foot_stands_on_its_heel_and_toe(tmp_path):
    """A flat box foot gets two contacts, the mid-points of its sole's back and front edges, the same on
    both feet (one corner picked by a tie stood a biped on one foot's inner toe and the other's outer)."""
    m = load_character(write(tmp_path, WALKER, "walker.xml"))
    c = {x.name: x for x in m.contacts}
    assert sorted(c) == ["l_foot_heel", "l_foot_toe", "r_foot_heel", "r_foot_toe"]
    for side in ("l", "r"):   # box at (0.04, 0, -0.02), half sizes 0.07, 0.03, 0.015, in the foot's frame
        assert c[f"{side}_foot_heel"].body == f"{side}_foot"
        assert np.allclose(c[f"{side}_foot_heel"].point, [-0.03, 0, -0.035], atol=1e-9)
        assert np.allclose(c[f"{side}_foot_toe"].point, [0.11, 0, -0.035], atol=1e-9)


def test_a_root_turned_about_the_vertical_is_planned_facing_its_own_x(tmp_path):
    """Menagerie's ANYmal C stands turned 180 degrees in its file's world: planned in world axes it walked
    backwards. The base frame keeps the file's heading, so the legs in front of the base along its own x
    stay in front, and the note says so."""
    from planner.dynamics import get_dynamics
    from planner.nlp import initial_pose

    turned = ANT.replace('<body name="torso" pos="0 0 0.4">', '<body name="torso" pos="0 0 0.4" quat="0 0 0 1">')
    feet = {}
    for name, text in (("ant", ANT), ("turned", turned)):
        m = load_character(write(tmp_path, text, f"{name}.xml"))
        dyn = get_dynamics(m, "3d")
        pos = np.array(dyn.contact_pos(initial_pose(m, dyn)))
        pos = pos.reshape(3, -1).T if pos.shape[0] == 3 else pos.reshape(-1, 3)
        feet[name] = dict(zip(dyn.contact_names, pos))
        assert any("turned +180 degrees" in w for w in m.warnings) == (name == "turned")
    assert set(feet["ant"]) == set(feet["turned"])
    for n, p in feet["ant"].items():
        assert np.allclose(feet["turned"][n][:2], p[:2], atol=1e-9), n
    assert feet["ant"]["fl_shin"][0] > 0 and feet["ant"]["hl_shin"][0] < 0


@pytest.mark.parametrize("attr, old, new", [
    ("range", 'range="0 2.5" ref="0.3"', 'range="nan 2.5" ref="0.3"'),
    ("pos", '<body name="r_leg" pos="0 0 -0.3">', '<body name="r_leg" pos="0 nan -0.3">'),
    ("gear", '<motor joint="r_hip" gear="60"', '<motor joint="r_hip" gear="NaN"'),
])
def test_a_nan_anywhere_is_refused_by_element_and_line(tmp_path, attr, old, new):
    """MuJoCo's compiler takes a NaN with a warning naming nothing (a NaN range became no limit, a NaN
    gear a NaN effort, a NaN position a traceback in the contact guess): refused, named."""
    assert old in WALKER
    p = write(tmp_path, WALKER.replace(old, new), "walker.xml")
    msg = raises(E.NotANumberError, load_character, p, contains=[p, f"{attr}=", "NaN", "line "])
    assert "nancy" not in msg


def test_an_inverted_range_is_refused_not_unlimited(tmp_path):
    """With autolimits (MuJoCo's default) an inverted range silently leaves a joint unlimited."""
    p = write(tmp_path, WALKER.replace('range="-0.7 0.7"/>', 'range="0.7 -0.7"/>', 1), "walker.xml")
    raises(E.LimitError, load_character, p, contains=["joint 'r_ankle'", "lower end is above its upper end"])


def test_home_keyframe_is_the_start_pose_and_armature_is_kept(tmp_path):
    """A keyframe named 'home' (Menagerie's standing pose) is the start pose, counted from the model pose
    as the ranges are; joint armature (a light link's rotor inertia) is part of the model."""
    text = WALKER.replace('<joint armature="0"/>', '<joint armature="0.01"/>').replace(
        "</actuator>", '</actuator>\n  <keyframe><key name="other" qpos="0 0 0 0 0 0 0.3 0 0"/>'
        '<key name="home" qpos="0 0 0 -0.4 0.8 -0.2 -0.4 1.1 -0.2"/></keyframe>')
    m = load_character(write(tmp_path, text, "walker.xml"))
    q0 = dict(zip(m.joint_names, m.q0_joints()))
    assert q0["r_hip"] == pytest.approx(-0.4) and q0["r_knee"] == pytest.approx(0.8)
    assert q0["l_knee"] == pytest.approx(1.1 - 0.3)           # from the model pose: ref 0.3
    assert any("keyframe 'home'" in w for w in m.warnings)
    assert all(j.armature == pytest.approx(0.01) for j in m.joints)
    assert not any("armature ignored (not part" in w for w in m.warnings)      # the root joints' is, as before
    bad = text.replace('qpos="0 0 0 -0.4 0.8', 'qpos="0 0 0 -0.4 2.9')   # the knee outside its range
    m = load_character(write(tmp_path, bad, "walker.xml"))
    assert not any("keyframe" in w for w in m.warnings) and dict(zip(m.joint_names, m.q0_joints()))["r_knee"] != 2.9


def test_a_urdf_saved_as_xml_is_read_as_a_urdf(tmp_path):
    from tests.test_urdf_errors import joint, link, robot

    p = tmp_path / "bot.xml"
    p.write_text(robot(link("base", mass="1.0"), link("leg", mass="0.5"),
                       joint("hip", "base", "leg", xyz="0 0 -0.1")), encoding="utf-8")
    m = load_character(p)
    assert m.joint_names == ("hip",) and any("is a URDF" in w for w in m.warnings)


def test_lfs_pointer_meshes_and_a_nan_in_an_include_are_named(tmp_path):
    """A repository cloned without `git lfs` leaves pointer files where the meshes are, and MuJoCo says
    'at least 4 vertices required': the message says which files are pointers. A NaN in an included file
    is refused by its file, element and line."""
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "foot.obj").write_text("version https://git-lfs.github.com/spec/v1\noid sha256:0\nsize 9\n")
    body = WALKER.replace('<compiler angle="radian"/>', '<compiler angle="radian" meshdir="assets"/>\n'
                          '  <asset><mesh name="foot" file="foot.obj"/></asset>').replace(
        '<geom type="box" pos="0.04 0 -0.02" size="0.07 0.03 0.015"/>',
        '<geom type="box" pos="0.04 0 -0.02" size="0.07 0.03 0.015"/><geom type="mesh" mesh="foot" contype="0" '
        'conaffinity="0"/>', 1)
    p = write(tmp_path, body, "robot.xml")
    scene = write(tmp_path, '<mujoco model="scene"><include file="robot.xml"/></mujoco>', "scene.xml")
    for f in (p, scene):
        raises(E.MJCFCompileError, load_character, f, contains=["Git LFS pointers", "foot.obj", "git lfs pull"])
    write(tmp_path, WALKER.replace('<body name="r_leg" pos="0 0 -0.3">', '<body name="r_leg" pos="0 nan -0.3">'),
          "robot.xml")
    raises(E.NotANumberError, load_character, scene, contains=["robot.xml", "<body name='r_leg'>", "pos="])


# the walker with spring ankles no actuator drives (a passive joint: torque 0, a spring about springref)
PASSIVE_WALKER = WALKER.replace('<motor joint="r_ankle" gear="20" ctrlrange="-1 1"/>', '').replace(
    '<motor joint="l_ankle" gear="20" ctrlrange="-1 1"/>', '').replace(
    'range="-0.7 0.7"/>', 'range="-0.7 0.7" stiffness="20" springref="0.1"/>')


def test_joints_no_actuator_drives_are_passive(tmp_path):
    m = load_character(write(tmp_path, WALKER.replace('<motor joint="r_ankle" gear="20" ctrlrange="-1 1"/>', ''),
                             "walker.xml"))
    assert any("no actuator of the file drives, planned as passive" in w and "r_ankle" in w and "l_ankle" not in w
               for w in m.warnings)
    j = {j.name: j for j in m.joints}
    assert j["r_ankle"].passive and j["r_ankle"].effort == 0 and not j["l_ankle"].passive
    assert "passive (no actuator)" in m.summary()
    assert not any("closed chain" in w for w in m.warnings)
    # an equality constraint (not modelled) may be what moves a passive joint: said
    tied = WALKER.replace('<motor joint="r_ankle" gear="20" ctrlrange="-1 1"/>', '').replace(
        "</actuator>", '</actuator>\n  <equality><joint joint1="r_ankle" joint2="l_ankle"/></equality>')
    mt = load_character(write(tmp_path, tied, "tied.xml"))
    assert any("planned as passive" in w and "closed chain" in w for w in mt.warnings)
    # a character file drives it again, or makes a URDF's joint passive; both at once is refused
    (tmp_path / "c.toml").write_text('mjcf = "walker.xml"\n[joints.r_ankle]\npassive = false\neffort = 5.0\n'
                                     '[joints.l_ankle]\npassive = true\nstiffness = 3.0\n')
    c = {j.name: j for j in load_character(tmp_path / "c.toml").joints}
    assert not c["r_ankle"].passive and c["r_ankle"].effort == 5.0
    assert c["l_ankle"].passive and c["l_ankle"].effort == 0 and c["l_ankle"].stiffness == 3.0
    (tmp_path / "c.toml").write_text('mjcf = "walker.xml"\n[joints.l_ankle]\npassive = true\neffort = 5.0\n')
    raises(E.CharacterFileError, load_character, tmp_path / "c.toml", contains=["joints.l_ankle", "passive"])
    (tmp_path / "c.toml").write_text('mjcf = "walker.xml"\n[joints.l_ankle]\npassive = "yes"\n')
    raises(E.CharacterFileError, load_character, tmp_path / "c.toml", contains=["joints.l_ankle.passive", "true or false"])
    # an effort in a character file drives a joint the model file left passive; a spring_ref alone is said
    (tmp_path / "c.toml").write_text('mjcf = "walker.xml"\n[joints.r_ankle]\neffort = 4.0\nspring_ref = 0.2\n')
    d = load_character(tmp_path / "c.toml")
    assert not {j.name: j for j in d.joints}["r_ankle"].passive
    assert any("r_ankle" in w and "spring_ref without a stiffness" in w for w in d.warnings)
    # a design sweep's servo sets an effort on every joint: the servo drives the passive one too
    from urdf_io.variants import set_joint_limits

    s = {j.name: j for j in set_joint_limits(m, effort=1.5).joints}["r_ankle"]
    assert not s.passive and s.effort == 1.5
    with pytest.raises(ValueError, match="passive joint has no actuator"):
        replace(j["r_ankle"], effort=2.0)


def test_joint_springs_act_as_mujocos(tmp_path):
    """A joint's stiffness pulls it towards its springref (counted from its ref, as the angles are): our
    equations of motion give MuJoCo's passive force, and the replay's model carries the same springs."""
    from planner.dynamics import build_dynamics

    text = PASSIVE_WALKER.replace('ref="0.3"/>', 'ref="0.3" stiffness="7" springref="0.5"/>')     # a driven spring knee
    m = load_character(write(tmp_path, text, "walker.xml"))
    j = {j.name: j for j in m.joints}
    assert j["l_knee"].stiffness == 7 and j["l_knee"].spring_ref == pytest.approx(0.2) and not j["l_knee"].passive
    assert j["r_ankle"].passive and j["r_ankle"].spring_ref == pytest.approx(0.1)
    model = compile_mj(text)
    d = build_dynamics(m, "sagittal")
    lay = d.layout
    data = mujoco.MjData(model)
    names = {"base_x": "rootx", "base_z": "rootz", "base_pitch": "rooty"}
    jid = [model.joint(names.get(n, n)).id for n in lay.q_names]
    dof, adr = np.array([model.jnt_dofadr[i] for i in jid]), np.array([model.jnt_qposadr[i] for i in jid])
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, qd = rng.uniform(-0.6, 0.6, lay.nq), rng.uniform(-2, 2, lay.nq)
        data.qpos[:] = model.qpos0
        data.qpos[adr] = model.qpos0[adr] + q
        data.qvel[dof] = qd
        mujoco.mj_forward(model, data)
        r = np.array(d.id_residual(q, qd, np.zeros(lay.nq), np.zeros(lay.nj), np.zeros((3, len(m.contacts))))).ravel()
        passive = r - np.array(d.bias(q, qd)).ravel()
        assert np.abs(passive + data.qfrc_passive[dof]).max() <= 1e-9 * np.abs(data.qfrc_passive).max()
        assert np.abs(data.qfrc_passive[dof]).max() > 1.0


def test_a_ranged_planar_root_says_its_range_is_not_kept(tmp_path):
    m = load_character(write(tmp_path, WALKER.replace('<joint name="rootz" type="slide" axis="0 0 1"/>',
                                                      '<joint name="rootz" type="slide" axis="0 0 1" range="-0.1 0.1"/>'),
                             "walker.xml"))
    assert any("range of root joint(s) rootz ignored" in w for w in m.warnings)


def test_a_planar_root_is_planned_in_the_plane_only(tmp_path, capsys):
    """A file whose root moves in x, z and pitch (hopper, walker) has no 3d motion: info counts its DOF as
    the plane's, and a 3d plan is refused in one line (exit 2) before any solve."""
    p = write(tmp_path, HOPPER, "hopper.xml")
    m = load_character(p)
    assert m.planar_root and not load_character(write(tmp_path, ANT, "ant.xml")).planar_root
    assert "sagittal only" in m.summary() and "(3d)" not in m.summary()
    # the writer's URDF has a free root: its character file says the root is planar, and reads back so
    from urdf_io import load_toml, write_character

    copy = load_toml(write_character(m, tmp_path / "copy"))
    assert copy.planar_root and m.differences(copy) == []
    (tmp_path / "copy" / "bad.toml").write_text('urdf = "hopper.urdf"\nplanar_root = 1\n')
    raises(E.CharacterFileError, load_toml, tmp_path / "copy" / "bad.toml", contains=["planar_root", "true or false"])
    (tmp_path / "h.toml").write_text('mjcf = "hopper.xml"\nplanar_root = false\n')
    raises(E.CharacterFileError, load_toml, tmp_path / "h.toml", contains=["planar_root", "cannot be false"])
    assert cli_main(["plan", str(p), "--plane", "3d", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "planar root" in err and "--plane sagittal" in err and "Traceback" not in err


def test_what_a_urdf_cannot_hold_survives_the_writer(tmp_path):
    """A design sweep and a plan folder write a model as URDF + character file: passive joints, springs
    and armature go into the character file, so the model read back is the same (equations included)."""
    from urdf_io import load_toml, write_character

    text = PASSIVE_WALKER.replace('<joint armature="0"/>', '<joint armature="0.02"/>')
    m = load_character(write(tmp_path, text, "walker.xml"))
    assert any(j.passive for j in m.joints) and all(j.armature == 0.02 for j in m.joints)
    m2 = load_toml(write_character(m, tmp_path / "copy"))
    assert m.differences(m2) == [] and m2.dynamics_key() == m.dynamics_key()
    assert [(j.passive, j.stiffness, j.spring_ref, j.armature) for j in m2.joints] == \
        [(j.passive, j.stiffness, j.spring_ref, j.armature) for j in m.joints]


def test_springs_too_quick_for_the_step_are_named(tmp_path, capsys):
    """A 20 N m/rad spring on a light foot swings at ~23 Hz: a 20 ms step cannot follow it (its steps miss
    continuous time whatever the h^4 rule says), so plan names the joints and the step they need; with
    that step, or without springs, nothing is said."""
    from gaitforge.cmd_plan import spring_note
    from planner.settings import PlanSettings

    m = load_character(write(tmp_path, PASSIVE_WALKER, "walker.xml"))
    note = spring_note(m, PlanSettings(hm=0.02))
    assert note and "r_ankle" in note and "l_ankle" in note and "Hz" in note and "--hm" in note
    need = float(note.split("at most ")[1].split(" ms")[0]) * 1e-3
    assert 0.003 < need < 0.01
    assert spring_note(m, PlanSettings(hm=0.9 * need)) is None
    assert spring_note(load_character(write(tmp_path, WALKER, "plain.xml")), PlanSettings(hm=0.02)) is None
