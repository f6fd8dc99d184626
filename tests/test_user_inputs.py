"""What a new user meets first, found in a trial on files the authors did not write: which character
file a model path loads, values a character file cannot hold, options named as the user types them,
file errors without errno numbers, point masses written with round-off, schedule names with commas."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gaitforge import exitcodes
from gaitforge.cli import main, os_error_text
from planner.errors import PlannerInputError
from planner.schedule import Schedule
from planner.settings import PlanSettings
from urdf_io import errors as E
from urdf_io import load_character
from urdf_io.inertia import judge

from test_urdf_errors import joint, link, robot, write

LEGS = (link("base"), link("leg", mass="0.5"), joint("hip", "base", "leg", xyz="0 0 -0.1"))
QUAD_LINKS = (link("base"), *(link(f"leg{i}", mass="0.3") for i in range(4)),
              *(joint(f"hip{i}", "base", f"leg{i}", xyz=f"{0.1 * (i % 2)} {0.1 * (i // 2)} -0.1") for i in range(4)))


def character(tmp_path, name, model, extra=""):
    p = tmp_path / name
    p.write_text(f'urdf = "{model}"\n[[contacts]]\nlink = "leg"\npoint = [0, 0, -0.1]\n{extra}', encoding="utf-8")
    return p


def test_a_sibling_character_file_is_used_only_when_it_names_this_model(tmp_path):
    write(tmp_path, robot(*LEGS, name="bot"), "bot.urdf")
    write(tmp_path, robot(*QUAD_LINKS, name="other"), "other.urdf")
    character(tmp_path, "bot.toml", "other.urdf").write_text(
        'urdf = "other.urdf"\n[[contacts]]\nlink = "leg0"\n', encoding="utf-8")
    m = load_character(tmp_path / "bot.urdf")          # bot.toml describes other.urdf: not this model's
    assert m.joint_names == ("hip",) and abs(m.total_mass - 1.5) < 1e-9
    assert any("bot.toml" in w and "another model" in w for w in m.warnings)
    character(tmp_path, "bot.toml", "bot.urdf")         # now it names bot.urdf: used, and said so
    m = load_character(tmp_path / "bot.urdf")
    assert [c.name for c in m.contacts] == ["leg"]
    assert any("using the character file bot.toml" in w for w in m.warnings)


def test_a_folder_of_several_characters_is_refused_with_their_names(tmp_path, capsys):
    write(tmp_path, robot(*LEGS), "r.urdf")
    character(tmp_path, "a.toml", "r.urdf")
    assert load_character(tmp_path).source.endswith("a.toml")       # the only one: taken
    character(tmp_path, "b.toml", "r.urdf")
    with pytest.raises(E.CharacterNotFoundError, match=r"2 candidates \(a.toml, b.toml\)"):
        load_character(tmp_path)
    assert main(["info", str(tmp_path)]) == exitcodes.BAD_INPUT
    assert "a.toml, b.toml" in capsys.readouterr().err


def test_a_folder_laid_out_like_a_bundled_character_loads(tmp_path):
    """A servo map and a ROS package.xml beside the character are not candidates."""
    write(tmp_path, robot(*LEGS), "r.urdf")
    character(tmp_path, "c.toml", "r.urdf")
    (tmp_path / "servos.toml").write_text("")
    (tmp_path / "package.xml").write_text("<package><name>r</name></package>")
    assert load_character(tmp_path).source.endswith("c.toml")
    (tmp_path / "c.toml").unlink()
    assert load_character(tmp_path).source.endswith("r.urdf")      # the one model file


@pytest.mark.parametrize("key", ["mu", "hm", "max_grf", "height_band"])
def test_a_zero_the_planner_cannot_take_is_refused_in_the_file(tmp_path, key, capsys):
    write(tmp_path, robot(*LEGS), "r.urdf")
    p = character(tmp_path, "c.toml", "r.urdf", f"[planning]\n{key} = 0\n")
    with pytest.raises(E.CharacterFileError, match=f"planning.{key}.*must be positive"):
        load_character(p)
    assert main(["plan", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert f"planning.{key}" in err and f"--{key.replace('_', '-')}" not in err.split("planning")[0]
    assert not (tmp_path / "out").exists()


def test_a_base_below_the_ground_is_named_in_the_file(tmp_path):
    write(tmp_path, robot(*LEGS), "r.urdf")
    p = character(tmp_path, "c.toml", "r.urdf", "[initial]\nbase_height = -1\n")
    with pytest.raises(E.CharacterFileError, match="initial.base_height.*must be positive"):
        load_character(p)


def test_a_value_from_the_file_that_fails_a_plan_check_names_the_file_key(tmp_path, capsys):
    write(tmp_path, robot(*LEGS), "r.urdf")
    p = character(tmp_path, "c.toml", "r.urdf", "[planning]\nnodes = 2\n")
    assert main(["plan", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert "[planning] nodes" in err and "c.toml" in err and "or override it with --nodes" in err


@pytest.mark.parametrize("field, value, flag", [("pitch_limit", -1.0, "--pitch-band"), ("smooth_weight", -1.0, "--smooth"),
                                                ("coarse_factor", 0, "--coarse")])
def test_settings_errors_name_the_option_a_user_types(field, value, flag):
    with pytest.raises(PlannerInputError) as e:
        PlanSettings(**{field: value}).validate()
    assert str(e.value).startswith(f"{flag} ") and e.value.field == field and e.value.why


def test_file_errors_read_as_path_and_reason(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(["plan", "finger_runner", "--nodes", "12", "--distance", "0.2", "--out", str(blocker / "x"),
                 "--quiet"]) == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert "Errno" not in err and str(blocker / "x") in err and "choose another output path" in err
    assert blocker.read_text() == "x"
    assert os_error_text(FileNotFoundError(2, "No such file or directory", "p")) == "p: no such file or directory"


def test_a_point_mass_written_with_round_off_is_a_point_mass(tmp_path):
    tiny = 'ixx="-5.42101e-20" ixy="0" ixz="0" iyy="-5.42101e-20" iyz="0" izz="0"'
    assert judge(np.diag([-5.42101e-20, -5.42101e-20, 0.0])).kind == "point"
    assert judge(np.diag([-1e-8, 1e-3, 1e-3])).kind == "unphysical"        # not round-off: refused still
    p = write(tmp_path, robot(link("base"), link("leg", mass="0.5"), link("tip", mass="0.2", inertia=tiny),
                              joint("hip", "base", "leg"), joint("tip_joint", "leg", "tip", type="fixed", limit=None)))
    m = load_character(p)
    leg = next(b for b in m.bodies if b.name == "leg")
    assert np.all(np.linalg.eigvalsh(np.asarray(leg.inertia)) >= 0)


def test_zero_limits_are_read_as_not_given_and_say_so(tmp_path):
    p = write(tmp_path, robot(link("base"), link("leg", mass="0.5"),
                              joint("hip", "base", "leg", limit='<limit lower="-1" upper="1" effort="0" velocity="0"/>')))
    m = load_character(p)
    text = " ".join(m.warnings)
    assert "effort limit of 0 (read as not given" in text and "velocity limit of 0 is read as not given" in text
    assert math.isinf(m.joints[0].velocity) and m.joints[0].effort > 0


def test_schedule_names_with_commas_round_trip(tmp_path):
    names = ("hip L", "knee,R", 'toe"x')
    t = np.linspace(0, 0.1, 11)
    s = Schedule.from_array(np.column_stack([t] + [np.sin(t + i) for i in range(9)]), names)
    back = Schedule.read_csv(s.write_csv(tmp_path / "s.csv"))
    assert back.joint_names == names and np.array_equal(back.pos, s.pos)


def test_a_servo_map_by_character_name_or_folder(tmp_path):
    from gaitforge.servo_maps import servo_map_path
    from urdf_io.character import characters_dir

    assert servo_map_path("servo_quad") == characters_dir() / "servo_quad" / "servos.toml"
    (tmp_path / "servos.toml").write_text("")
    assert servo_map_path(tmp_path) == tmp_path / "servos.toml"
    assert servo_map_path("no_such_map.toml") == __import__("pathlib").Path("no_such_map.toml")


def test_a_ragged_height_map_names_its_row(tmp_path):
    from planner.errors import TerrainError
    from planner.terrain import read_height_grid

    p = tmp_path / "h.csv"
    p.write_text("0,0,0,0\n0,0,0\n0,0,0,0\n")
    with pytest.raises(TerrainError, match="row 2 has 3 values, row 1 has 4"):
        read_height_grid(p)
    p.write_text("\ufeff# heights, m\n0,0.01  # first row\n0.02,0.03\n")
    assert read_height_grid(p).tolist() == [[0.0, 0.01], [0.02, 0.03]]
    # a NaN is named where it is, before the grid's size (a 3 x 3 grid with a hole said only "4 x 4")
    from planner.terrain import parse_terrain

    p.write_text("0,0,0\n0,nan,0\n0,0,0\n")
    with pytest.raises(TerrainError, match="non-finite height \\(nan at row 2, column 2\\)"):
        parse_terrain(f"heightmap:{p},0.1")


def test_play_mock_with_a_port_is_refused(tmp_path, capsys):
    assert main(["play", str(tmp_path / "s.csv"), "--servos", "servo_quad", "--mock", "--port", "/dev/null"]) \
        == exitcodes.BAD_INPUT
    assert "--mock plays on its own emulated bus" in capsys.readouterr().err


def test_a_reach_of_nothing_is_refused_unless_it_turns():
    with pytest.raises(PlannerInputError, match="a reach of 0 m has nothing to do"):
        PlanSettings(distance=0.0).validate()
    PlanSettings(distance=0.0, mode="3d", heading=math.radians(90)).validate()


def test_a_supply_outside_the_servos_input_range_is_refused(tmp_path):
    from hw_export.errors import ServoMapError
    from hw_export.servomap import load_servo_map
    from urdf_io.character import characters_dir

    text = (characters_dir() / "servo_quad" / "servos.toml").read_text()
    assert "supply_v = 12.0" in text
    p = tmp_path / "servos.toml"
    p.write_text(text.replace("supply_v = 12.0", "supply_v = 30"))
    with pytest.raises(ServoMapError, match="30 V is outside the XM430-W350's input range 9.5-16 V"):
        load_servo_map(p)
    p.write_text(text.replace("supply_v = 12.0", "supply_v = 14.8"))
    assert load_servo_map(p).supply_v == 14.8


def test_a_saved_plan_finds_its_own_character(tmp_path):
    from gaitforge.plan_character import plan_character

    traj = tmp_path / "plan" / "trajectory.npz"
    traj.parent.mkdir()
    assert plan_character("/elsewhere/site-packages/gaitforge/characters/canine/canine.toml", traj) == "canine"
    assert plan_character("/nowhere/mine.toml", traj) == "/nowhere/mine.toml"      # for the loader's error
    (traj.parent / "mine.toml").write_text("")
    assert plan_character("mine.toml", traj) == str(traj.parent / "mine.toml")
    (traj.parent / "character").mkdir()
    (traj.parent / "character" / "v.toml").write_text("")
    assert plan_character("/base/finger_runner.toml", traj) == str(traj.parent / "character" / "v.toml")


@pytest.mark.timeout(60)
def test_a_malformed_scheduler_address_is_one_line_bad_input(address="notaurl"):
    pytest.importorskip("distributed")
    from gaitforge.sweep.cluster import dask_client
    from gaitforge.sweep.errors import SchedulerError

    with pytest.raises(SchedulerError, match="not a scheduler address, expected tcp://HOST:PORT"):
        with dask_client(address):
            pass


def test_the_version_is_the_installed_one(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"gaitforge {version('gaitforge')}"


def test_plan_with_servos_names_the_joints_the_map_leaves_out(tmp_path):
    """A joint the plan moves with no servo and not in 'ignore' is named (it is planned at its URDF torque
    and play would refuse it); one listed in 'ignore' is not."""
    import re

    from gaitforge.cmd_plan import unmapped_joints_note
    from hw_export.servomap import load_servo_map
    from urdf_io import load_character
    from urdf_io.character import characters_dir

    m = load_character("servo_quad")
    src = characters_dir() / "servo_quad" / "servos.toml"
    full = load_servo_map(src)
    assert unmapped_joints_note(m, full, "sagittal") is None
    gone = full.servos[0].joint
    text = src.read_text()
    cut = re.sub(rf"\[servos\.{gone}\][^\[]*", "", text)
    assert cut != text
    (tmp_path / "servos.toml").write_text(cut)
    note = unmapped_joints_note(m, load_servo_map(tmp_path / "servos.toml"), "sagittal")
    assert note is not None and f"no servo for {gone} (" in note and "ignore" in note
    (tmp_path / "servos.toml").write_text(f'ignore = ["{gone}"]\n' + cut)
    assert unmapped_joints_note(m, load_servo_map(tmp_path / "servos.toml"), "sagittal") is None


def test_placeholder_limits_are_said_and_a_character_file_silences_them(tmp_path):
    """Solo12's and Bolt's URDFs give every joint 1000 N m and +-10 rad: read as real, the plan swings legs
    through full turns and the feedback law is sized for 1000 N m on a 2.5 kg robot. Said in one line each;
    the same values set in a character file are the user's and are not."""
    def bot(limit: str, extra: str = "", name: str = "bot"):
        urdf = write(tmp_path, robot(link("base", mass="1.0"), link("leg", mass="0.5"),
                                     joint("hip", "base", "leg", xyz="0 0 -0.1", limit=limit)), name=f"{name}.urdf")
        p = tmp_path / f"{name}.toml"
        p.write_text(f'urdf = "{urdf.name}"\n[[contacts]]\nlink = "leg"\npoint = [0, 0, -0.3]\n{extra}', encoding="utf-8")
        return load_character(p).warnings

    wild = '<limit lower="-10" upper="10" effort="1000" velocity="20"/>'
    text = " ".join(bot(wild))
    assert "joint 'hip': effort 1000 N m" in text and "a placeholder?" in text
    from urdf_io.build import PLACEHOLDER_EFFORT_NOTE

    assert PLACEHOLDER_EFFORT_NOTE in text         # what plan --servos drops
    assert "joint 'hip': a range of more than a turn ([-10, 10] rad)" in text
    assert not any("placeholder" in w for w in bot(wild, "[joints.hip]\neffort = 1000.0\nlower = -10.0\nupper = 10.0\n",
                                                   name="mine"))
    real = '<limit lower="-3.14159" upper="3.14159" effort="2" velocity="20"/>'
    assert not any("placeholder" in w for w in bot(real, name="real"))


def test_placeholder_notes_come_first_and_servos_answer_the_effort_one(tmp_path):
    """``plan`` prints five notes: those on placeholder limits go first, so older notes (guessed contacts,
    tolerated quirks) cannot push them out; with a servo map the effort note goes (the servos cap what
    they drive, and the unmapped-joints note names the rest with their efforts), the range note stays."""
    from dataclasses import replace

    from gaitforge.cmd_plan import model_notes
    from hw_export.servomap import load_servo_map
    from urdf_io.character import characters_dir

    m = load_character("servo_quad")
    efforts = "joint 'hip': effort 1000 N m, 500x or more the body's weight times the lever to its contacts: a placeholder? ..."
    ranges = "joint 'hip': a range of more than a turn ([-10, 10] rad): a placeholder? ..."
    m = replace(m, warnings=tuple(f"note {i}" for i in range(6)) + (efforts, ranges))
    assert model_notes(m)[:2] == [efforts, ranges] and model_notes(m)[2:] == [f"note {i}" for i in range(6)]
    smap = load_servo_map(characters_dir() / "servo_quad" / "servos.toml")
    assert model_notes(m, smap) == [ranges] + [f"note {i}" for i in range(6)]
