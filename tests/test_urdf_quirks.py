"""What real robot URDFs contain: accepted with one warning line each when the body that moves is
physical, refused, naming the element, when the dynamics would be impossible.

Each file is written here in the style of the robot it stands for (Unitree Go1/B1 and IIT HyQ's
dummy root, ODRI Bolt's massless feet, PAL Talos' sensor point masses, ANYmal C's camera)."""
from __future__ import annotations

import numpy as np
import pytest

from gaitforge.cli import main as cli_main
from urdf_io import errors as E
from urdf_io import load_urdf
from tests.test_urdf_errors import joint, link, raises, robot, write

DIAG = 'ixx="{0}" ixy="0" ixz="0" iyy="{1}" iyz="0" izz="{2}"'


def inertia(a, b, c, ab=0, ac=0, bc=0):
    return f'ixx="{a}" ixy="{ab}" ixz="{ac}" iyy="{b}" iyz="{bc}" izz="{c}"'


def leg(side, y, parent="trunk", foot=None, x=0.15):
    """Hip (pitch) and knee of one leg hanging from ``parent``; ``foot`` (a link string) fixed at its end."""
    parts = [link(f"{side}_thigh", mass="0.8", xyz="0 0 -0.1", inertia=DIAG.format(3e-3, 3e-3, 5e-4)),
             joint(f"{side}_hip", parent, f"{side}_thigh", xyz=f"{x} {y} 0"),
             link(f"{side}_calf", mass="0.2", xyz="0 0 -0.1", inertia=DIAG.format(1e-3, 1e-3, 1e-4)),
             joint(f"{side}_knee", f"{side}_thigh", f"{side}_calf", xyz="0 0 -0.2",
                   limit='<limit lower="-2.7" upper="-0.9" effort="20" velocity="20"/>')]
    if foot is not None:
        parts += [foot, joint(f"{side}_foot_fixed", f"{side}_calf", f"{side}_foot", type="fixed", xyz="0 0 -0.2")]
    return parts


TRUNK = link("trunk", mass="5.0", inertia=DIAG.format(0.02, 0.05, 0.06))


def test_dummy_root_with_singular_token_inertia(tmp_path):
    # Go1, B1, HyQ: <link name="base"> of 1e-6 kg with every inertia entry 1e-6, fixed to the trunk
    dummy = link("base", mass="1e-6", inertia=inertia(1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6))
    p = write(tmp_path, robot(dummy, TRUNK, joint("floating_base", "base", "trunk", type="fixed", xyz="0 0 0"),
                              *leg("FL", 0.1), *leg("FR", -0.1), name="go1ish"))
    m = load_urdf(p)
    assert m.base.links == ("base", "trunk")
    assert m.total_mass == pytest.approx(5.0 + 2 * 1.0 + 1e-6)
    notes = [w for w in m.warnings if "link 'base'" in w]
    assert len(notes) == 1 and "triangle" in notes[0] and "merge it into body 'base'" in notes[0]


def test_zero_mass_feet_with_inertia(tmp_path):
    # ODRI Bolt: foot links <mass value="0"/> with a small non-zero inertia, fixed to the lower leg
    foot = lambda s: link(f"{s}_foot", mass="0", inertia=DIAG.format(1e-6, 1e-6, 1e-6))
    p = write(tmp_path, robot(TRUNK, *leg("FL", 0.1, foot=foot("FL")), *leg("FR", -0.1, foot=foot("FR")),
                              name="boltish"))
    m = load_urdf(p)
    assert m.total_mass == pytest.approx(7.0)
    notes = [w for w in m.warnings if "zero mass but a non-zero inertia" in w]
    assert len(notes) == 1 and "FL_foot" in notes[0] and "FR_foot" in notes[0] and "dropped" in notes[0]
    assert sorted(c.link for c in m.contacts) == ["FL_foot", "FR_foot"]


def test_point_mass_sensor_frames(tmp_path):
    # Talos: IMU and force-torque frames with a positive mass and an all-zero inertia
    imu = link("imu_link", mass="0.05", inertia=DIAG.format(0, 0, 0))
    ft = link("FL_ft", mass="0.1", inertia=DIAG.format(0, 0, 0))
    p = write(tmp_path, robot(TRUNK, imu, joint("imu_joint", "trunk", "imu_link", type="fixed", xyz="0 0 0.05"),
                              *leg("FL", 0.1), ft, joint("FL_ft_joint", "FL_calf", "FL_ft", type="fixed"),
                              *leg("FR", -0.1), name="talosish"))
    m = load_urdf(p)
    assert m.total_mass == pytest.approx(7.15)
    pts = [w for w in m.warnings if "point mass" in w]
    assert len(pts) == 2 and any("imu_link" in w and "'trunk'" in w for w in pts)


def test_fixed_camera_breaking_the_triangle_inequality(tmp_path):
    # ANYmal C: a camera whose own tensor breaks a + b >= c by a factor of two, fixed to the base
    cam = link("camera", mass="0.2", xyz="0.01 0 0", inertia=DIAG.format(1e-4, 1e-4, 4e-4))
    p = write(tmp_path, robot(TRUNK, cam, joint("camera_mount", "trunk", "camera", type="fixed", xyz="0.3 0 0.1",
                                                axis=None, limit=None),
                              *leg("FL", 0.1), *leg("FR", -0.1), name="anymalish"))
    m = load_urdf(p)
    notes = [w for w in m.warnings if "link 'camera'" in w]
    assert len(notes) == 1 and "triangle" in notes[0] and "merge it into body 'trunk'" in notes[0]


def test_negative_moment_by_round_off_is_rounded_to_zero(tmp_path):
    # a thin rod exported with its axial moment as -1e-20 kg m^2
    rod = link("rod", mass="0.5", xyz="0 0 -0.2", inertia=DIAG.format(6e-3, 6e-3, -1e-20))
    p = write(tmp_path, robot(TRUNK, rod, joint("swing", "trunk", "rod")))
    m = load_urdf(p)
    assert np.asarray(m.bodies[1].inertia)[2, 2] == 0.0
    assert any("body 'rod'" in w and "round-off" in w and "rounded to 0" in w for w in m.warnings)


def test_point_mass_on_a_lever_moves_regularly(tmp_path):
    # a pendulum bob: zero inertia, but its joint moves it along a circle
    bob = link("bob", mass="0.3", xyz="0 0 -0.25", inertia=DIAG.format(0, 0, 0))
    m = load_urdf(write(tmp_path, robot(TRUNK, bob, joint("swing", "trunk", "bob"))))
    assert any("body 'bob'" in w and "point mass" in w and "regular" in w for w in m.warnings)


# --- still refused --------------------------------------------------------------------------

def test_point_mass_on_its_own_joint_axis_is_refused(tmp_path):
    # the joint would turn it with no kinetic energy: the mass matrix is singular
    bob = link("bob", mass="0.3", xyz="0 0 0", inertia=DIAG.format(0, 0, 0))
    p = write(tmp_path, robot(TRUNK, bob, joint("spin", "trunk", "bob")))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'bob'", "<inertia>", "'spin'", "singular"))


def test_dummy_inertia_on_a_body_that_moves_alone_is_refused(tmp_path):
    dummy = link("tip", mass="1e-6", xyz="0 0 -0.1", inertia=inertia(1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6))
    p = write(tmp_path, robot(TRUNK, dummy, joint("tip_joint", "trunk", "tip")))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'tip'", "<inertia>", "triangle"))


def test_merged_body_still_unphysical_is_refused(tmp_path):
    bad = link("plate", mass="1.0", inertia=DIAG.format(1e-3, 1e-3, 0.2))
    p = write(tmp_path, robot(TRUNK, bad, joint("weld", "trunk", "plate", type="fixed", xyz="0 0 0")))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'trunk'", "merged with plate", "triangle"))


def test_negative_beyond_round_off_is_refused(tmp_path):
    rod = link("rod", mass="0.5", xyz="0 0 -0.2", inertia=DIAG.format(6e-3, 6e-3, -1e-6))
    p = write(tmp_path, robot(TRUNK, rod, joint("swing", "trunk", "rod")))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'rod'", "positive definite"))


def test_zero_mass_moving_leaf_keeps_its_mass_error(tmp_path):
    foot = link("foot", mass="0", inertia=DIAG.format(1e-4, 1e-4, 1e-4))
    p = write(tmp_path, robot(TRUNK, foot, joint("ankle", "trunk", "foot")))
    raises(E.MassError, load_urdf, p, contains=(p, "link 'foot'", "<mass>", "'ankle'"))


def test_info_prints_one_warning_line_each(tmp_path, capsys):
    dummy = link("base", mass="1e-6", inertia=inertia(1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6))
    cam = link("camera", mass="0.2", inertia=DIAG.format(1e-4, 1e-4, 4e-4))
    foot = lambda s: link(f"{s}_foot", mass="0", inertia=DIAG.format(1e-6, 1e-6, 1e-6))
    imu = link("imu", mass="0.05", inertia=DIAG.format(0, 0, 0))
    p = write(tmp_path, robot(dummy, TRUNK, joint("floating_base", "base", "trunk", type="fixed"),
                              cam, joint("camera_mount", "trunk", "camera", type="fixed", xyz="0.3 0 0.1"),
                              imu, joint("imu_joint", "trunk", "imu", type="fixed"),
                              *leg("FL", 0.1, foot=foot("FL")), *leg("FR", -0.1, foot=foot("FR"))))
    assert cli_main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    warn = [l for l in out.splitlines() if l.strip().startswith("warning:")]
    for needle in ("link 'base'", "link 'camera'", "zero mass but a non-zero inertia", "link 'imu'"):
        assert sum(needle in l for l in warn) == 1, (needle, warn)


@pytest.mark.parametrize("name", ["canine", "humanoid", "quad3d"])
def test_the_regularity_check_uses_the_true_mass_matrix(name):
    # urdf_io's own composite-rigid-body mass matrix at the zero pose equals the planner's
    from pathlib import Path

    from planner.dynamics import build_dynamics
    from urdf_io import load_character
    from urdf_io.inertia import mass_matrix

    data = Path(__file__).parent / "data"
    m = load_character(data / "quad3d.toml" if name == "quad3d" else name)
    world = {m.base.name: np.eye(4)}
    for j in m.joints:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = np.asarray(j.origin_rot), j.origin_pos
        world[j.child] = world[j.parent] @ T
    M, _, _ = mass_matrix(m.bodies, m.joints, world)
    d = build_dynamics(m, "3d")
    order = {"base_roll": 0, "base_pitch": 1, "base_yaw": 2, "base_x": 3, "base_y": 4, "base_z": 5}
    idx = [order.get(n, 6 + m.joint_names.index(n) if n in m.joint_names else -1) for n in d.layout.q_names]
    Mp = np.array(d.mass_matrix(np.zeros(d.layout.nq)))
    assert np.abs(M[np.ix_(idx, idx)] - Mp).max() <= 1e-10 * np.abs(Mp).max()


def quirky_quadruped() -> str:
    """Every accepted quirk in one bare URDF of a quadruped: a dummy root, a camera, an IMU point mass,
    zero-mass feet with inertia."""
    dummy = link("base", mass="1e-6", inertia=inertia(1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6))
    cam = link("camera", mass="0.2", inertia=DIAG.format(1e-4, 1e-4, 4e-4))
    imu = link("imu", mass="0.05", inertia=DIAG.format(0, 0, 0))
    foot = lambda s: link(f"{s}_foot", mass="0", inertia=DIAG.format(1e-6, 1e-6, 1e-6))
    legs = [p for s, x, y in (("FL", 0.2, 0.1), ("FR", 0.2, -0.1), ("HL", -0.2, 0.1), ("HR", -0.2, -0.1))
            for p in leg(s, y, foot=foot(s), x=x)]
    return robot(dummy, TRUNK, joint("floating_base", "base", "trunk", type="fixed"),
                 cam, joint("camera_mount", "trunk", "camera", type="fixed", xyz="0.3 0 0.1"),
                 imu, joint("imu_joint", "trunk", "imu", type="fixed"), *legs, name="quirky")


@pytest.mark.slow
def test_a_quirky_bare_urdf_plans_a_short_distance(tmp_path):
    from planner.plan import plan
    from planner.settings import PlanSettings

    m = load_urdf(write(tmp_path, quirky_quadruped()))
    assert sorted(c.name for c in m.contacts) == ["FL_foot", "FR_foot", "HL_foot", "HR_foot"]
    r = plan(m, PlanSettings(nodes=30, distance=0.5), tmp_path / "out", quiet=True)
    assert r.converged, r.report["status"]
