"""URDF -> Morphology: fixed-joint merging against hand-computed values, real-world URDF features,
knee/elbow defaults, character-file overrides, guessed contacts, the summary and the writer."""
from __future__ import annotations

import dataclasses
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from urdf_io import errors as E
from urdf_io import load_character, load_toml, load_urdf, urdf_string, write_character
from urdf_io.build import KNEE_RANGE
from urdf_io.writer import _rpy

DATA = Path(__file__).resolve().parent / "data"
HALF_PI = "1.5707963267948966"


def link(name, mass="1.0", inertia=(0.01, 0.01, 0.01), xyz="0 0 0", rpy="0 0 0", extra=""):
    if mass is None:
        return f'<link name="{name}">{extra}</link>'
    ixx, iyy, izz = inertia
    return (f'<link name="{name}"><inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>{extra}</link>')


def joint(name, parent, child, type="revolute", xyz="0 0 0", rpy="0 0 0", axis="0 1 0",
          limit='<limit lower="-1" upper="1" effort="10" velocity="5"/>', extra=""):
    lim = limit if type not in ("fixed", "floating", "planar") else ""
    return (f'<joint name="{name}" type="{type}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{lim or ""}{extra}</joint>')


def robot(*parts, name="r", attrs=""):
    return f'<?xml version="1.0"?>\n<robot name="{name}"{attrs}>\n' + "\n".join(parts) + "\n</robot>\n"


def write(tmp_path: Path, text: str, name="r.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def character(tmp_path: Path, urdf: str, toml: str, name="c") -> Path:
    write(tmp_path, urdf, f"{name}.urdf")
    return write(tmp_path, f'urdf = "{name}.urdf"\n' + textwrap.dedent(toml), f"{name}.toml")


def Rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def close(a, b, tol=1e-12):
    return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=tol, rtol=0)


# --- fixed-joint merging, against numbers worked out by hand ------------------------------------

def test_merge_rotated_inertial_and_rotated_fixed_joint(tmp_path):
    # base: 2 kg at (0.1, 0, 0), principal moments (0.02, 0.03, 0.04) in a frame yawed by 90 deg,
    #   so in base axes: diag(0.03, 0.02, 0.04).
    # sensor: fixed joint at (0, 0.2, 0) rolled by 90 deg (y -> z, z -> -y); 1 kg at (0, 0, 0.1) in its
    #   frame = (0, 0.1, 0) in base; diag(0.01, 0.02, 0.025) -> diag(0.01, 0.025, 0.02) in base axes.
    # total 3 kg; COM = (2 (0.1, 0, 0) + (0, 0.1, 0)) / 3 = (1/15, 1/30, 0).
    # offsets from the COM: base (1/30, -1/30, 0), sensor (-1/15, 1/15, 0). Parallel axis m(|d|^2 E - d d^T):
    #   base:   Ixx 2/900, Iyy 2/900, Izz 4/900, Ixy +2/900
    #   sensor: Ixx 4/900, Iyy 4/900, Izz 8/900, Ixy +4/900
    urdf = robot(
        link("base", mass="2.0", xyz="0.1 0 0", rpy=f"0 0 {HALF_PI}", inertia=(0.02, 0.03, 0.04)),
        link("sensor", mass="1.0", xyz="0 0 0.1", inertia=(0.01, 0.02, 0.025)),
        link("arm", mass="1.0"),
        joint("sensor_mount", "base", "sensor", type="fixed", xyz="0 0.2 0", rpy=f"{HALF_PI} 0 0"),
        joint("arm_joint", "sensor", "arm", xyz="0 0 0.3"),
    )
    t = character(tmp_path, urdf, '[[contacts]]\nlink = "sensor"\npoint = [0.0, 0.0, 0.05]\nname = "probe"\n')
    m = load_toml(t)
    assert m.body_names == ("base", "arm")
    b = m.bodies[0]
    assert b.links == ("base", "sensor")
    assert b.mass == pytest.approx(3.0, abs=1e-15)
    assert close(b.com, [1 / 15, 1 / 30, 0.0])
    expected = [[0.04 + 6 / 900, 6 / 900, 0.0],
                [6 / 900, 0.045 + 6 / 900, 0.0],
                [0.0, 0.0, 0.06 + 12 / 900]]
    assert close(b.inertia, expected)
    assert m.total_mass == pytest.approx(4.0, abs=1e-15)
    # the moving joint hangs off the merged link: (0, 0, 0.3) rolled by 90 deg = (0, -0.3, 0), + (0, 0.2, 0)
    j = m.joints[0]
    assert j.parent == "base" and j.child == "arm"
    assert close(j.origin_pos, [0.0, -0.1, 0.0])
    assert close(j.origin_rot, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    assert close(j.axis, [0, 1, 0])
    # a contact on the merged link: (0, 0, 0.05) rolled = (0, -0.05, 0), + (0, 0.2, 0)
    (c,) = m.contacts
    assert (c.name, c.body, c.link) == ("probe", "base", "sensor")
    assert close(c.point, [0.0, 0.15, 0.0])


def test_merge_chain_of_two_fixed_joints_and_a_contact_on_a_fixed_foot(tmp_path):
    # base 1 kg at 0, diag(.01,.01,.01); l1 via fixed (1,0,0) yaw 90: 1 kg at (1,0,0) in l1 = (1,1,0),
    # diag(.01,.02,.03) -> diag(.02,.01,.03); l2 via fixed (1,0,0) in l1 = (1,1,0): 2 kg, diag(.01,.01,.01).
    # total 4 kg, COM (0.75, 0.75, 0); offsets base (-.75,-.75,0), l1 and l2 (.25,.25,0):
    #   Ixx = 1(.5625) + 3(.0625) = .75 = Iyy; Izz = 1(1.125) + 3(.125) = 1.5; Ixy = -(.5625 + 3 .0625) = -.75
    urdf = robot(
        link("base", mass="1.0"),
        link("l1", mass="1.0", xyz="1 0 0", inertia=(0.01, 0.02, 0.03)),
        link("l2", mass="2.0"),
        link("leg", mass="1.0", xyz="0 0 -0.2"),
        link("foot", mass=None),
        joint("j1", "base", "l1", type="fixed", xyz="1 0 0", rpy=f"0 0 {HALF_PI}"),
        joint("j2", "l1", "l2", type="fixed", xyz="1 0 0"),
        joint("hip", "l2", "leg", xyz="0 0 -0.5"),
        joint("ankle", "leg", "foot", type="fixed", xyz="0 0 -0.4", rpy=f"0 {HALF_PI} 0"),
    )
    t = character(tmp_path, urdf, '[[contacts]]\nlink = "foot"\npoint = [0.01, 0.0, 0.0]\n')
    m = load_toml(t)
    assert m.body_names == ("base", "leg")
    b, leg = m.bodies
    assert b.links == ("base", "l1", "l2") and leg.links == ("leg", "foot")
    assert b.mass == pytest.approx(4.0, abs=1e-15)
    assert close(b.com, [0.75, 0.75, 0.0])
    assert close(b.inertia, [[0.04 + 0.75, -0.75, 0.0], [-0.75, 0.03 + 0.75, 0.0], [0.0, 0.0, 0.05 + 1.5]])
    # a massless foot adds nothing to the leg
    assert leg.mass == 1.0 and close(leg.com, [0, 0, -0.2]) and close(leg.inertia, np.diag([0.01] * 3))
    (j,) = m.joints
    assert close(j.origin_pos, [1.0, 1.0, -0.5]) and close(j.origin_rot, Rz(math.pi / 2))
    # foot pitched 90 deg: its x is the leg's -z; (0.01, 0, 0) -> (0, 0, -0.01), + (0, 0, -0.4)
    (c,) = m.contacts
    assert c.body == "leg" and c.link == "foot" and c.name == "foot"
    assert close(c.point, [0.0, 0.0, -0.41])


def test_origin_rpy_is_fixed_axis_xyz(tmp_path):
    urdf = robot(link("base"), link("leg"), joint("hip", "base", "leg", xyz="0.1 0.2 0.3", rpy="0.1 0.2 0.3"))
    m = load_urdf(write(tmp_path, urdf))
    assert close(m.joints[0].origin_rot, Rz(0.3) @ Ry(0.2) @ Rx(0.1))
    assert close(m.joints[0].origin_pos, [0.1, 0.2, 0.3])


def test_axis_is_normalised(tmp_path):
    m = load_urdf(write(tmp_path, robot(link("base"), link("leg"), joint("hip", "base", "leg", axis="1 2 3"))))
    assert close(m.joints[0].axis, np.array([1, 2, 3]) / math.sqrt(14))


# --- real-world URDF features ------------------------------------------------------------------

def test_real_world_features_load(tmp_path):
    visual = ('<visual><origin xyz="0 0 0"/><geometry><mesh filename="package://robot_description/meshes/'
              'thigh.dae" scale="0.001 0.001 0.001"/></geometry><material name="grey"/></visual>'
              '<collision><geometry><mesh filename="meshes/missing_on_disk.stl"/></geometry></collision>'
              '<visual><geometry><capsule radius="0.02" length="0.2"/></geometry></visual>'
              '<collision><geometry/></collision>'
              '<sensor name="cam" type="camera"><camera><image width="640"/></camera></sensor>')
    urdf = robot(
        '<xacro:property name="leg_len" value="0.3"/>',
        '<material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>',
        "<!-- a comment --><?some-pi data?>",
        link("world", mass=None),
        joint("world_joint", "world", "base", type="floating"),
        link("base", mass="5.0", extra='<gazebo_marker/><xacro:if value="1"><foo/></xacro:if>'),
        link("imu", mass=None),
        joint("imu_joint", "base", "imu", type="fixed", xyz="0 0 0.1"),
        link("thigh", mass="1.0", xyz="0 0 -0.15", extra=visual),
        joint("hip", "base", "thigh", type="continuous", limit='<limit effort="30" velocity="8"/>'),
        link("shank", mass="0.5", xyz="0 0 -0.15"),
        joint("knee", "thigh", "shank", xyz="0 0 -0.3", limit='<limit lower="0" upper="2" effort="20" velocity="8"/>',
              extra='<dynamics damping="0.2" friction="0.1"/><safety_controller soft_lower_limit="x"/>'
                    '<calibration rising="y"/>'),
        link("slider", mass="0.25"),
        joint("slide", "base", "slider", type="prismatic", axis="0 0 1",
              limit='<limit lower="-0.05" upper="0.05" effort="100" velocity="0.5"/>'),
        link("follower", mass="0.25"),
        joint("follow", "base", "follower", type="prismatic", axis="0 0 -1", extra='<mimic joint="slide"/>'),
        '<transmission name="t"><type>transmission_interface/SimpleTransmission</type>'
        '<joint name="knee"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>'
        '<actuator name="m"><mechanicalReduction>50</mechanicalReduction></actuator></transmission>',
        '<gazebo reference="shank"><mu1>0.9</mu1></gazebo><gazebo><plugin name="p" filename="x.so"/></gazebo>',
        '<ros2_control name="hw" type="system"><hardware><plugin>mock</plugin></hardware></ros2_control>',
        attrs=' xmlns:xacro="http://www.ros.org/wiki/xacro"',
    )
    m = load_urdf(write(tmp_path, urdf))
    # massless links stay massless (no phantom 1 kg): 5 + 1 + 0.5 + 0.25 + 0.25
    assert m.total_mass == pytest.approx(7.0, abs=1e-12)
    assert "world" not in m.body_names and m.base.name == "base" and m.base.links == ("base", "imu")
    assert m.base.mass == 5.0
    assert any("world_joint" in w and "dropped" in w for w in m.warnings)
    assert any("follow" in w and "mimic" in w for w in m.warnings)
    j = {x.name: x for x in m.joints}
    assert set(j) == {"hip", "knee", "slide", "follow"}
    assert j["hip"].type == "continuous" and j["hip"].lower == -math.inf and j["hip"].upper == math.inf
    assert j["hip"].effort == 30.0 and j["hip"].velocity == 8.0
    assert j["knee"].type == "revolute" and (j["knee"].lower, j["knee"].upper) == (0.0, 2.0)
    assert j["knee"].damping == 0.2
    assert j["slide"].type == "prismatic" and (j["slide"].lower, j["slide"].upper) == (-0.05, 0.05)
    assert close(j["slide"].axis, [0, 0, 1]) and j["slide"].effort == 100.0
    assert j["follow"].type == "prismatic" and close(j["follow"].axis, [0, 0, -1])


def test_default_namespace_and_no_robot_name(tmp_path):
    urdf = robot(link("base"), link("leg"), joint("hip", "base", "leg"), name="x",
                 attrs=' xmlns="http://example.org/urdf"').replace(' name="x"', "")
    m = load_urdf(write(tmp_path, urdf, "nameless.urdf"))
    assert m.body_names == ("base", "leg") and m.name == "nameless"


def test_massless_fixed_root_frame_is_skipped_for_the_first_massive_link(tmp_path):
    # a massless root with one fixed joint (a "world" or ROS base_footprint frame): the base is its child,
    # and the frame stays addressable (rigidly on the base) for contacts
    urdf = robot(link("world", mass=None), link("base", mass="3.0"), link("arm", mass="1.0", xyz="0 0 -0.1"),
                 joint("anchor", "world", "base", type="fixed", xyz="0 0 0.5"), joint("shoulder", "base", "arm"))
    m = load_urdf(write(tmp_path, urdf))
    assert m.body_names == ("base", "arm") and set(m.base.links) == {"world", "base"}
    assert m.base.mass == 3.0 and close(m.base.com, [0, 0, 0]) and m.total_mass == 4.0
    assert any("massless root 'world'" in w for w in m.warnings)


def test_planar_joint_from_massless_root_is_dropped(tmp_path):
    urdf = robot(link("world", mass=None), link("base"), link("leg"),
                 joint("plane", "world", "base", type="planar"), joint("hip", "base", "leg"))
    m = load_urdf(write(tmp_path, urdf))
    assert m.base.name == "base" and any("plane" in w for w in m.warnings)


def test_massless_intermediate_link_between_two_revolute_joints(tmp_path):
    urdf = robot(link("base"), link("roll_link", mass=None), link("thigh", mass="0.8", xyz="0 0 -0.1"),
                 joint("hip_roll", "base", "roll_link", axis="1 0 0"), joint("hip_pitch", "roll_link", "thigh"))
    m = load_urdf(write(tmp_path, urdf))
    assert m.body_names == ("base", "roll_link", "thigh")
    assert m.bodies[1].mass == 0.0 and close(m.bodies[1].inertia, np.zeros((3, 3)))
    assert m.total_mass == pytest.approx(1.8)


def test_revolute_without_limits_is_unlimited_with_a_warning(tmp_path):
    m = load_urdf(write(tmp_path, robot(link("base"), link("leg"), joint("hip", "base", "leg", limit=""))))
    j = m.joints[0]
    assert (j.lower, j.upper) == (-math.inf, math.inf) and j.type == "continuous"
    assert any("hip" in w and "unlimited" in w for w in m.warnings)


def test_continuous_joint_ignores_lower_upper(tmp_path):
    urdf = robot(link("base"), link("leg"), joint("hip", "base", "leg", type="continuous",
                                                  limit='<limit lower="1" upper="-1" effort="3" velocity="2"/>'))
    j = load_urdf(write(tmp_path, urdf)).joints[0]
    assert (j.lower, j.upper, j.effort, j.velocity) == (-math.inf, math.inf, 3.0, 2.0)


def test_visuals_and_meshes_are_never_loaded(tmp_path):
    # meshes named by package:// and by missing paths: never opened, and no mesh library is imported
    import subprocess
    import sys

    code = ("import sys; from urdf_io import load_character; m = load_character(sys.argv[1]); "
            "assert m.n_joints == 14; bad = {'trimesh', 'yourdfpy'} & set(sys.modules); assert not bad, bad")
    r = subprocess.run([sys.executable, "-c", code, str(DATA / "quad3d.toml")], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr
    assert "package://" in (DATA / "quad3d.urdf").read_text()


# --- knee/elbow defaults and character-file overrides -------------------------------------------

def _knee_robot(knee_type="continuous", limit="", base_mass="2.0"):
    return robot(link("base", mass=base_mass), link("thigh", mass="1.0", xyz="0 0 -0.15"),
                 link("shank", mass="1.0", xyz="0 0 -0.15"),
                 joint("hip", "base", "thigh"),
                 joint("knee", "thigh", "shank", type=knee_type, xyz="0 0 -0.3", limit=limit))


SHANK = '[[contacts]]\nlink = "shank"\npoint = [0.0, 0.0, -0.3]\n'


@pytest.mark.parametrize("kind,bend,expect", [
    ("knee", None, (0.0, KNEE_RANGE)),
    ("elbow", None, (-KNEE_RANGE, 0.0)),
    ("knee", "positive", (0.0, KNEE_RANGE)),
    ("knee", "negative", (-KNEE_RANGE, 0.0)),
    ("elbow", "negative", (0.0, KNEE_RANGE)),
])
def test_knee_and_elbow_ranges_for_continuous_joints(tmp_path, kind, bend, expect):
    toml = SHANK + f"[joints.knee]\nkind = '{kind}'\n" + (f"bend = '{bend}'\n" if bend else "")
    m = load_toml(character(tmp_path, _knee_robot(), toml))
    j = m.joints[1]
    assert KNEE_RANGE == 2.6
    assert (j.lower, j.upper) == expect and j.kind == kind
    assert j.type == "revolute"  # a finite range makes it revolute, so every URDF reader honours it


def test_knee_mark_keeps_urdf_limits(tmp_path):
    lim = '<limit lower="-0.1" upper="2.0" effort="7" velocity="9"/>'
    m = load_toml(character(tmp_path, _knee_robot("revolute", lim), SHANK + "[joints.knee]\nkind = 'knee'\n"))
    j = m.joints[1]
    assert (j.lower, j.upper, j.effort, j.velocity) == (-0.1, 2.0, 7.0, 9.0)
    assert not any("knee" in w and "effort" in w for w in m.warnings)


@pytest.mark.parametrize("limit", ["", '<limit effort="0" velocity="5"/>', '<limit velocity="5"/>'])
def test_default_effort_where_urdf_gives_none(tmp_path, limit):
    m = load_toml(character(tmp_path, _knee_robot(limit=limit), SHANK + "[joints.knee]\nkind = 'knee'\n"))
    j = m.joints[1]
    # knee default: 1.0 x total mass (4 kg) x g x lever (knee to the contact: 0.3 m)
    assert j.effort == pytest.approx(1.0 * 4.0 * 9.81 * 0.3)
    assert any("'knee'" in w and "effort" in w for w in m.warnings)


def test_plain_joint_default_effort_is_smaller(tmp_path):
    m = load_toml(character(tmp_path, _knee_robot(limit=""), SHANK))
    assert m.joints[1].effort == pytest.approx(0.6 * 4.0 * 9.81 * 0.3)


def test_character_overrides_apply(tmp_path):
    lim = '<limit lower="-0.1" upper="2.0" effort="7" velocity="9"/>'
    toml = SHANK + "[joints.knee]\nkind = 'knee'\nlower = 0.05\nupper = 2.2\neffort = 11.5\nvelocity = 4.0\ndamping = 0.3\n"
    j = load_toml(character(tmp_path, _knee_robot("revolute", lim), toml)).joints[1]
    assert (j.lower, j.upper, j.effort, j.velocity, j.damping) == (0.05, 2.2, 11.5, 4.0, 0.3)


def test_override_one_bound_of_a_knee_keeps_the_other_default(tmp_path):
    toml = SHANK + "[joints.knee]\nkind = 'knee'\nlower = 0.1\n"
    j = load_toml(character(tmp_path, _knee_robot(), toml)).joints[1]
    assert (j.lower, j.upper) == (0.1, KNEE_RANGE)


def test_initial_pose_and_planning_defaults(tmp_path):
    toml = SHANK + ("[joints.knee]\nkind = 'knee'\n[initial]\njoints = { knee = 0.5, hip = -0.2 }\n"
                    "base_height = 0.55\nbase_pitch = 0.1\n[planning]\nplane = '3d'\nmu = 0.7\nnodes = 40\n")
    m = load_toml(character(tmp_path, _knee_robot(), toml))
    assert close(m.q0_joints(), [-0.2, 0.5])
    assert m.initial_base_height == 0.55 and m.initial_base_pitch == 0.1
    assert (m.planning.plane, m.planning.mu, m.planning.nodes, m.planning.height_band) == ("3d", 0.7, 40, None)


# --- guessed contacts --------------------------------------------------------------------------

def test_bare_urdf_guesses_contacts_at_the_lowest_leaf_ends(tmp_path):
    urdf = robot(
        link("base", mass="3.0"),
        link("footprint", mass=None), joint("footprint_joint", "base", "footprint", type="fixed", xyz="0 0 -0.5"),
        link("thigh", mass="1.0", xyz="0 0 -0.1"), link("shank", mass="1.0", xyz="0 0 -0.1"),
        link("foot", mass=None),
        joint("hip", "base", "thigh", xyz="0 0.1 0"), joint("knee", "thigh", "shank", xyz="0 0 -0.2"),
        joint("ankle", "shank", "foot", type="fixed", xyz="0 0 -0.2"),
        link("tail", mass="0.2", xyz="-0.1 0 -0.05"), joint("tail_joint", "base", "tail", xyz="-0.2 0 0"),
        link("antenna", mass="0.1", xyz="0 0 0.1"), joint("antenna_joint", "base", "antenna", xyz="0 0 0.1"),
    )
    p = write(tmp_path, urdf, "bot.urdf")
    m = load_character(p)
    names = {c.name: c for c in m.contacts}
    # the foot (the lowest leaf end, -0.4 m); not the tail tip (-0.1 m: far above the foot, near the
    # centre of mass), the antenna (above) nor the footprint frame (rigidly part of the base)
    assert set(names) == {"foot"}
    assert names["foot"].body == "shank" and close(names["foot"].point, [0, 0, -0.2])
    assert any("guessed" in w for w in m.warnings)
    assert load_urdf(p).contacts == m.contacts


def test_bare_urdf_prefers_a_sibling_character_file(tmp_path):
    t = character(tmp_path, _knee_robot(), SHANK + "name = 'shank_tip'\n")
    m = load_character(t.with_suffix(".urdf"))
    assert [c.name for c in m.contacts] == ["shank_tip"] and not any("guessed" in w for w in m.warnings)


def test_bare_urdf_without_leaves_below_has_no_contacts_and_says_so(tmp_path):
    m = load_urdf(write(tmp_path, robot(link("base"), link("up", xyz="0 0 0.1"), joint("j", "base", "up"))))
    assert m.contacts == () and any("no contacts" in w for w in m.warnings)


def test_bare_urdf_with_world_root_guesses_below_the_base(tmp_path):
    urdf = robot(link("world", mass=None), link("base"), link("leg", xyz="0 0 -0.1"),
                 joint("free", "world", "base", type="floating", xyz="0 0 1.0"), joint("hip", "base", "leg"))
    m = load_urdf(write(tmp_path, urdf))
    assert [(c.body, c.point) for c in m.contacts] == [("leg", (0.0, 0.0, -0.2))]


# --- the summary -------------------------------------------------------------------------------

def test_summary_counts_dof_honestly():
    s = load_character("finger_runner").summary()
    assert "DOF: 6 + 4 = 10 (3d); sagittal: 3 + 4 = 7" in s
    q = load_character(DATA / "quad3d.toml")
    # hip pitch x4 and knees x4 are pitch joints; hip roll (x), neck yaw (z), tail (oblique) are not
    assert "DOF: 6 + 14 = 20 (3d); sagittal: 3 + 8 = 11" in q.summary()
    assert len(q.sagittal_joint_names()) == 8 and "tail_joint" not in q.sagittal_joint_names()
    a = load_character(DATA / "arm3d.toml")
    # shoulder pitch and elbow only; the prismatic slide along y is not a pitch joint
    assert a.sagittal_joint_names() == ("shoulder_pitch", "elbow")
    assert "DOF: 6 + 7 = 13 (3d); sagittal: 3 + 2 = 5" in a.summary()


def test_sagittal_count_follows_the_initial_pose(tmp_path):
    src = (DATA / "quad3d.toml").read_text()
    (tmp_path / "quad3d.urdf").write_text((DATA / "quad3d.urdf").read_text())
    t = write(tmp_path, src.replace("joints = { ", "joints = { LF_hip_roll = 0.3, "), "q.toml")
    m = load_toml(t)
    # rolling the LF hip tilts the LF hip-pitch and knee axes out of the sagittal plane
    assert "LF_hip_pitch" not in m.sagittal_joint_names() and len(m.sagittal_joint_names()) == 6


def test_summary_lists_everything():
    s = load_character(DATA / "arm3d.toml").summary()
    for word in ("arm3d", "7.100 kg", "pad_fl", "wrist_oblique", "prismatic", "[+0.000, +0.040] m",
                 "effort 20 N ", "merged: pad_fl", "warning: joint 'world_to_base'"):
        assert word in s, word


# --- the bundled test robots -------------------------------------------------------------------

def test_quad3d_loads_with_3d_axes_and_merged_feet():
    m = load_character(DATA / "quad3d.toml")
    assert (len(m.bodies), m.n_joints, len(m.contacts)) == (15, 14, 4)
    assert m.base.name == "base_link" and set(m.base.links) == {"base_footprint", "base_link", "imu_link"}
    assert m.total_mass == pytest.approx(6.0 + 0.05 + 4 * 1.1 + 0.6 + 0.2)
    axes = {tuple(np.round(j.axis, 12)) for j in m.joints}
    assert {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.6, 0.8)} <= axes
    j = {x.name: x for x in m.joints}
    assert (j["LF_knee"].lower, j["LF_knee"].upper, j["LF_knee"].kind) == (-2.6, 0.0, "elbow")
    assert (j["LH_knee"].lower, j["LH_knee"].upper, j["LH_knee"].kind) == (0.0, 2.4, "knee")
    assert j["RH_knee"].effort == 12.0 and j["LH_knee"].effort > 0 and j["LF_hip_roll"].effort == 20.0
    assert j["LF_hip_roll"].origin_pos == (0.2, 0.1, 0.0)  # in the base_link frame (the footprint is skipped)
    for c in m.contacts:
        assert c.body.endswith("_shank") and c.link.endswith("_foot") and close(c.point, [0, 0, -0.2])


def test_arm3d_loads_with_oblique_axis_and_rotated_origins():
    m = load_character(DATA / "arm3d.toml")
    assert (len(m.bodies), m.n_joints, len(m.contacts)) == (8, 7, 4)
    j = {x.name: x for x in m.joints}
    assert close(j["wrist_oblique"].axis, np.array([1, 2, 3]) / math.sqrt(14))
    assert close(j["wrist_oblique"].origin_rot, Rz(0.4) @ Ry(-0.3) @ Rx(0.2))
    assert close(j["wrist_roll"].origin_rot, Ry(math.pi / 2))
    assert j["shoulder_yaw"].type == "continuous" and j["shoulder_yaw"].damping == 0.1
    assert (j["elbow"].lower, j["elbow"].upper) == (-2.6, 0.0)
    assert j["slide"].type == "prismatic"
    assert m.initial_base_height == 0.05 and m.planning.plane == "3d"


@pytest.mark.parametrize("name", ["quad3d", "arm3d"])
def test_test_robots_round_trip_through_the_writer(tmp_path, name):
    m = load_character(DATA / f"{name}.toml")
    m2 = load_toml(write_character(m, tmp_path))
    assert m.differences(m2) == [] and m.isclose(m2)
    assert m2.dynamics_key() == load_toml(write_character(m2, tmp_path / "again")).dynamics_key()


# --- the writer --------------------------------------------------------------------------------

@pytest.mark.parametrize("rpy", [(0.1, 0.2, 0.3), (-2.5, 1.2, 3.0), (0.3, math.pi / 2, -0.7),
                                 (0.3, -math.pi / 2, 0.2), (math.pi, 0.0, math.pi), (0.0, 0.0, 0.0)])
def test_rpy_inverts_the_urdf_rotation(rpy):
    R = Rz(rpy[2]) @ Ry(rpy[1]) @ Rx(rpy[0])
    r, p, y = _rpy(R)
    assert close(Rz(y) @ Ry(p) @ Rx(r), R, 1e-12)


def test_writer_quotes_names_toml_cannot_hold_bare(tmp_path):
    urdf = robot(link("base"), link("leg.upper", xyz="0 0 -0.1"), joint("hip pitch", "base", "leg.upper"))
    t = character(tmp_path, urdf, '[[contacts]]\nlink = "leg.upper"\npoint = [0.0, 0.0, -0.2]\n'
                  '[joints."hip pitch"]\nkind = "knee"\n[initial]\njoints = { "hip pitch" = 0.25 }\n')
    m = load_toml(t)
    m2 = load_toml(write_character(m, tmp_path / "out"))
    assert m.differences(m2) == [] and m2.joints[0].kind == "knee" and close(m2.q0_joints(), [0.25])


def test_written_urdf_is_plain_urdf(tmp_path):
    m = load_character("canine")
    text = urdf_string(m)
    assert text.startswith("<?xml") and "<robot name=\"canine\">" in text
    assert text.count("<link ") == len(m.bodies) and text.count("<joint ") == m.n_joints
    assert "<mujoco>" in text  # MuJoCo's own extension; every other reader ignores it


def test_morphology_is_frozen_and_hashable():
    m = load_character("finger_runner")
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.name = "x"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.bodies[0].mass = 2.0  # type: ignore[misc]
    assert hash(m) == hash(load_character("finger_runner"))
    heavier = dataclasses.replace(m, bodies=(dataclasses.replace(m.bodies[0], mass=9.0),) + m.bodies[1:])
    assert heavier.dynamics_key() != m.dynamics_key()
    assert any("palm.mass" in d for d in m.differences(heavier))


def test_differences_cover_the_initial_pose_and_planning():
    m = load_character("humanoid")
    assert m.differences(dataclasses.replace(m, initial_base_height=0.9)) == ["initial_base_height: None != 0.9"]
    assert m.differences(dataclasses.replace(m, initial_base_pitch=0.2))
    assert m.differences(dataclasses.replace(m, planning=dataclasses.replace(m.planning, mu=0.5)))
    assert not m.isclose(dataclasses.replace(m, initial_joints=(("left_knee", 0.1),)))
    assert m.isclose(dataclasses.replace(m, source="elsewhere", warnings=("w",)))


def test_exporter_idioms_zero_mass_links_and_massless_root(tmp_path):
    # as xacro-generated quadruped URDFs have them: a visual-only root fixed to the trunk, collision-only
    # links with <mass value="0"/> and an all-zero inertia, <mass> before <origin>, feet without <origin>
    zero = ('<inertial><mass value="0"/><origin rpy="0 0 0" xyz="0 0 0"/>'
            '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>')
    foot = ('<inertial><mass value="0.06"/><inertia ixx="9.6e-06" ixy="0.0" ixz="0.0" iyy="9.6e-06" iyz="0.0" '
            'izz="9.6e-06"/></inertial>')
    parts = [link("base", mass=None, extra='<visual><geometry><box size=".001 .001 .001"/></geometry></visual>'),
             link("trunk", mass="6.0", xyz="0.0 0.0041 -0.0005", inertia=(0.0158533, 0.0377999, 0.0456542)),
             joint("floating_base", "base", "trunk", type="fixed")]
    for leg, y in (("FR", -0.047), ("FL", 0.047)):
        parts += [
            link(f"{leg}_hip", mass="0.696", xyz="-0.003311 0 0"), joint(f"{leg}_hip_joint", "trunk", f"{leg}_hip",
                                                                         xyz=f"0.18 {y} 0", axis="1 0 0"),
            f'<link name="{leg}_shoulder">{zero}</link>',
            joint(f"{leg}_hip_fixed", f"{leg}_hip", f"{leg}_shoulder", type="fixed", xyz=f"0 {2 * y} 0"),
            link(f"{leg}_thigh", mass="1.013", xyz="0 0 -0.03"), joint(f"{leg}_thigh_joint", f"{leg}_hip", f"{leg}_thigh"),
            link(f"{leg}_calf", mass="0.166", xyz="0 0 -0.1"),
            joint(f"{leg}_calf_joint", f"{leg}_thigh", f"{leg}_calf", xyz="0 0 -0.2",
                  limit='<limit effort="33.5" lower="-2.69" upper="-0.91" velocity="21"/>'),
            f'<link name="{leg}_foot">{foot}</link>',
            joint(f"{leg}_foot_fixed", f"{leg}_calf", f"{leg}_foot", type="fixed", xyz="0 0 -0.2"),
        ]
    m = load_urdf(write(tmp_path, robot(*parts, name="a1ish")))
    assert m.base.name == "trunk" and set(m.base.links) == {"base", "trunk"}
    assert m.total_mass == pytest.approx(6.0 + 2 * (0.696 + 1.013 + 0.166 + 0.06))
    assert any("FR_shoulder" in w and "FL_shoulder" in w and "massless" in w for w in m.warnings)
    assert sorted(c.name for c in m.contacts) == ["FL_foot", "FR_foot"]  # not the shoulders (at hip height)
    assert {c.body for c in m.contacts} == {"FL_calf", "FR_calf"}
    j = {x.name: x for x in m.joints}
    assert (j["FR_calf_joint"].lower, j["FR_calf_joint"].upper) == (-2.69, -0.91)


def test_a_long_chain_loads_without_recursion(tmp_path):
    n = 1500
    parts = [link("l0")] + [link(f"l{i}", mass="0.01") for i in range(1, n)]
    parts += [joint(f"j{i}", f"l{i - 1}", f"l{i}", type="fixed" if i % 2 else "revolute", xyz="0 0 -0.001")
              for i in range(1, n)]
    m = load_urdf(write(tmp_path, robot(*parts)))
    assert m.n_joints == (n - 1) // 2 and m.total_mass == pytest.approx(1.0 + 0.01 * (n - 1))
    assert [c.name for c in m.contacts] == [f"l{n - 1}"]
    assert close(m.contacts[0].point, [0, 0, -0.001])  # its origin: l1499 hangs off l1498 by a fixed joint
