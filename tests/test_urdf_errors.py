"""Every bad input urdf_io refuses: its own exception type, the file and the element in the message."""
from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from gaitforge.cli import main as cli_main
from urdf_io import errors as E
from urdf_io import load_character, load_toml, load_urdf

# --- tiny URDF / character builders -----------------------------------------------------------

INERTIA = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'


def link(name, mass="1.0", inertia=INERTIA, xyz="0 0 0", rpy="0 0 0"):
    if mass is None:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
            f'<inertia {inertia}/></inertial></link>')


def joint(name, parent, child, type="revolute", xyz="0 0 -0.1", axis="0 1 0",
          limit='<limit lower="-1" upper="1" effort="10" velocity="5"/>', extra=""):
    ax = f'<axis xyz="{axis}"/>' if axis is not None else ""
    return (f'<joint name="{name}" type="{type}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="0 0 0"/>{ax}{limit or ""}{extra}</joint>')


def robot(*parts, name="r"):
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n"


def two_links(**jkw):
    return robot(link("base"), link("leg"), joint("hip", "base", "leg", **jkw))


def write(tmp_path: Path, text, name="r.urdf") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def character(tmp_path: Path, toml: str, urdf: str | None = None, name="c") -> Path:
    write(tmp_path, urdf or two_links(), f"{name}.urdf")
    return write(tmp_path, f'urdf = "{name}.urdf"\n' + textwrap.dedent(toml), f"{name}.toml")


CONTACT = '[[contacts]]\nlink = "leg"\npoint = [0.0, 0.0, -0.2]\n'


def raises(exc, fn, *args, contains=()):
    """Run ``fn``; check it raised exactly ``exc`` (not a sibling), and that the message names each
    of ``contains``. Returns the message."""
    with pytest.raises(E.MorphologyError) as info:
        fn(*args)
    assert type(info.value) is exc, f"{type(info.value).__name__} raised, {exc.__name__} expected: {info.value}"
    msg = str(info.value)
    for c in contains:
        assert str(c) in msg, f"{c!r} not in {msg!r}"
    assert "\n" not in msg
    return msg


# --- XML ---------------------------------------------------------------------------------------

def test_malformed_xml_names_file_and_line(tmp_path):
    p = write(tmp_path, '<robot name="r">\n<link name="a">\n</robot>\n')
    raises(E.URDFSyntaxError, load_urdf, p, contains=(p, "line"))


@pytest.mark.parametrize("data", [b"", b"hello", b"<robot"])
def test_not_xml(tmp_path, data):
    p = write(tmp_path, data)
    raises(E.URDFSyntaxError, load_urdf, p, contains=(p,))


def test_root_element_must_be_robot(tmp_path):
    p = write(tmp_path, "<sdf><model/></sdf>")
    raises(E.URDFStructureError, load_urdf, p, contains=(p, "<sdf>", "<robot>"))


PASSWD = "/etc/passwd"


def _passwd_lines():
    try:
        return [l for l in Path(PASSWD).read_text().splitlines() if l.strip()][:3]
    except OSError:  # pragma: no cover
        return ["root:x:0:0"]


@pytest.mark.parametrize("encoding", ["utf-8", "utf-16"])
@pytest.mark.parametrize("use", ["attribute", "text"])
def test_external_entity_refused_and_never_read(tmp_path, encoding, use):
    ent = "&x;"
    body = (link(ent) if use == "attribute" else
            f'<link name="base">{ent}<inertial><mass value="1"/><inertia {INERTIA}/></inertial></link>')
    text = (f'<?xml version="1.0" encoding="{encoding.upper()}"?>\n'
            f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{PASSWD}">]>\n<robot name="r">{body}</robot>\n')
    p = write(tmp_path, text.encode(encoding))
    msg = raises(E.ForbiddenEntityError, load_urdf, p, contains=(p, "entit"))
    for line in _passwd_lines():
        assert line not in msg
    assert isinstance(E.ForbiddenEntityError(None, "x", "y"), E.URDFSyntaxError)


def test_internal_entity_bomb_refused(tmp_path):
    lol = "".join(f'<!ENTITY l{i} "{("&l%d;" % (i - 1)) * 10}">' for i in range(1, 9))
    text = f'<!DOCTYPE robot [<!ENTITY l0 "lol">{lol}]><robot name="r"><link name="&l8;"/></robot>'
    p = write(tmp_path, text)
    raises(E.ForbiddenEntityError, load_urdf, p, contains=(p,))


def test_parameter_entity_refused(tmp_path):
    text = '<!DOCTYPE robot [<!ENTITY % p SYSTEM "http://127.0.0.1:9/x.dtd"> %p;]>' + robot(link("base"))[22:]
    p = write(tmp_path, text)
    raises(E.ForbiddenEntityError, load_urdf, p, contains=(p,))


def test_unexpanded_xacro_gets_a_hint(tmp_path):
    p = write(tmp_path, robot(link("base", mass="${body_mass}")))
    raises(E.NotANumberError, load_urdf, p, contains=(p, "link 'base'", "${body_mass}", "xacro"))


def test_undeclared_xacro_prefix_gets_a_hint(tmp_path):
    p = write(tmp_path, '<robot name="r"><xacro:property name="m" value="1"/>' + link("base") + "</robot>")
    raises(E.URDFSyntaxError, load_urdf, p, contains=(p, "xacro"))


# --- tree structure ----------------------------------------------------------------------------

def test_no_link_is_no_root(tmp_path):
    p = write(tmp_path, robot())
    raises(E.RootError, load_urdf, p, contains=(p, "no <link>"))


def test_several_roots(tmp_path):
    p = write(tmp_path, robot(link("base"), link("leg"), link("stray"), joint("hip", "base", "leg")))
    raises(E.RootError, load_urdf, p, contains=(p, "base", "stray"))


def test_cycle_with_a_root_elsewhere(tmp_path):
    p = write(tmp_path, robot(link("base"), link("a"), link("b"), joint("j1", "a", "b"), joint("j2", "b", "a")))
    raises(E.CycleError, load_urdf, p, contains=(p, "cycle", "'a'"))


def test_everything_in_a_cycle(tmp_path):
    p = write(tmp_path, robot(link("a"), link("b"), joint("j1", "a", "b"), joint("j2", "b", "a")))
    raises(E.CycleError, load_urdf, p, contains=(p, "cycle"))


def test_self_loop(tmp_path):
    p = write(tmp_path, robot(link("base"), link("a"), joint("j0", "base", "a"), joint("j1", "a", "a")))
    msg = raises(E.MultipleParentsError, load_urdf, p, contains=(p, "j1", "'a'"))
    assert "child of two joints" in msg or "already the child" in msg


def test_link_child_of_two_joints(tmp_path):
    p = write(tmp_path, robot(link("base"), link("a"), link("b"), joint("j1", "base", "a"),
                              joint("j2", "base", "b"), joint("j3", "a", "b")))
    raises(E.MultipleParentsError, load_urdf, p, contains=(p, "joint 'j3'", "link 'b'", "j2"))
    assert issubclass(E.MultipleParentsError, E.CycleError)


@pytest.mark.parametrize("tag", ["parent", "child"])
def test_joint_names_missing_link(tmp_path, tag):
    parent, child = ("ghost", "leg") if tag == "parent" else ("base", "ghost")
    p = write(tmp_path, robot(link("base"), link("leg"), joint("hip", parent, child)))
    raises(E.MissingLinkError, load_urdf, p, contains=(p, "joint 'hip'", f"<{tag} link='ghost'>"))


def test_duplicate_link_and_joint_names(tmp_path):
    p = write(tmp_path, robot(link("base"), link("base")))
    raises(E.DuplicateNameError, load_urdf, p, contains=(p, "link 'base'"))
    p = write(tmp_path, robot(link("base"), link("a"), link("b"), joint("j", "base", "a"), joint("j", "base", "b")))
    raises(E.DuplicateNameError, load_urdf, p, contains=(p, "joint 'j'"))


# --- missing or non-numeric attributes ---------------------------------------------------------

def test_link_without_name(tmp_path):
    p = write(tmp_path, robot(link("base"), '<link><inertial><mass value="1"/></inertial></link>'))
    raises(E.MissingAttributeError, load_urdf, p, contains=(p, "<link> #2", "name"))


def test_joint_without_name(tmp_path):
    p = write(tmp_path, robot(link("base"), link("leg"), joint("hip", "base", "leg").replace(' name="hip"', "")))
    raises(E.MissingAttributeError, load_urdf, p, contains=(p, "<joint> #1", "name"))


def test_joint_without_child(tmp_path):
    p = write(tmp_path, robot(link("base"), link("leg"), joint("hip", "base", "leg").replace('<child link="leg"/>', "")))
    raises(E.MissingAttributeError, load_urdf, p, contains=(p, "joint 'hip'", "<child"))


def test_inertial_without_mass(tmp_path):
    p = write(tmp_path, robot(f'<link name="base"><inertial><inertia {INERTIA}/></inertial></link>'))
    raises(E.MissingAttributeError, load_urdf, p, contains=(p, "link 'base'", "<mass"))


def test_inertia_without_a_diagonal_moment_is_not_a_phantom_one(tmp_path):
    # yourdfpy would silently put ixx = 1 kg m^2 here
    p = write(tmp_path, robot(link("base", inertia='iyy="0.01" izz="0.01"')))
    raises(E.MissingAttributeError, load_urdf, p, contains=(p, "link 'base'", "ixx"))


@pytest.mark.parametrize("where,urdf,expect", [
    ("origin", robot(link("base"), link("leg"), joint("hip", "base", "leg", xyz="a b c")), ["joint 'hip'", "<origin>", "a b c"]),
    ("count", robot(link("base"), link("leg"), joint("hip", "base", "leg", xyz="1 2")), ["joint 'hip'", "needs 3"]),
    ("mass", robot(link("base", mass="heavy")), ["link 'base'", "<mass>", "heavy"]),
    ("inertia", robot(link("base", inertia='ixx="big" iyy="1" izz="1"')), ["link 'base'", "<inertia>", "big"]),
    ("limit", two_links(limit='<limit lower="x" upper="1" effort="1" velocity="1"/>'), ["joint 'hip'", "<limit>", "lower='x'"]),
    ("axis", two_links(axis="0 one 0"), ["joint 'hip'", "<axis>", "0 one 0"]),
    ("damping", two_links(extra='<dynamics damping="lots"/>'), ["joint 'hip'", "<dynamics>", "lots"]),
    ("inertial rpy", robot(link("base", rpy="0 0 q")), ["link 'base'", "<origin>", "0 0 q"]),
])
def test_non_numeric_attributes(tmp_path, where, urdf, expect):
    p = write(tmp_path, urdf)
    raises(E.NotANumberError, load_urdf, p, contains=[p, *expect])
    assert issubclass(E.NotANumberError, E.URDFStructureError)


# --- joint types -------------------------------------------------------------------------------

@pytest.mark.parametrize("jtype", ["ball", "spherical", ""])
def test_unknown_joint_type(tmp_path, jtype):
    p = write(tmp_path, two_links(type=jtype))
    raises(E.UnknownJointTypeError, load_urdf, p, contains=(p, "joint 'hip'", f"type='{jtype}'"))


def test_joint_without_type(tmp_path):
    p = write(tmp_path, two_links().replace(' type="revolute"', ""))
    raises(E.UnknownJointTypeError, load_urdf, p, contains=(p, "joint 'hip'", "type"))


@pytest.mark.parametrize("jtype", ["floating", "planar"])
def test_floating_or_planar_inside_the_tree(tmp_path, jtype):
    p = write(tmp_path, robot(link("base"), link("thigh"), link("shank"), joint("hip", "base", "thigh"),
                              joint("knee", "thigh", "shank", type=jtype, limit=None)))
    raises(E.UnsupportedJointError, load_urdf, p, contains=(p, "joint 'knee'", jtype))


def test_floating_joint_from_a_massive_root_is_refused(tmp_path):
    p = write(tmp_path, robot(link("world"), link("base"), joint("float", "world", "base", type="floating", limit=None)))
    raises(E.UnsupportedJointError, load_urdf, p, contains=(p, "joint 'float'", "floating"))


# --- mass and inertia --------------------------------------------------------------------------

@pytest.mark.parametrize("mass", ["0", "-1.5", "inf", "nan", "-inf"])
def test_bad_mass(tmp_path, mass):
    p = write(tmp_path, robot(link("base"), link("leg", mass=mass), joint("hip", "base", "leg")))
    raises(E.MassError, load_urdf, p, contains=(p, "link 'leg'", "<mass>", mass))


def test_inertia_not_positive_definite(tmp_path):
    p = write(tmp_path, robot(link("base", inertia='ixx="-0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"')))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'base'", "<inertia>", "positive definite"))


def test_inertia_singular(tmp_path):
    p = write(tmp_path, robot(link("base", inertia='ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"')))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'base'", "zero inertia", "singular", "give it a rotational inertia"))


def test_inertia_off_diagonal_makes_it_indefinite(tmp_path):
    p = write(tmp_path, robot(link("base", inertia='ixx="0.01" ixy="0.02" ixz="0" iyy="0.01" iyz="0" izz="0.01"')))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'base'", "positive definite"))


def test_inertia_breaks_triangle_inequality(tmp_path):
    p = write(tmp_path, robot(link("base", inertia='ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.03"')))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'base'", "triangle"))


def test_inertia_non_finite(tmp_path):
    p = write(tmp_path, robot(link("base", inertia='ixx="nan" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"')))
    raises(E.InertiaError, load_urdf, p, contains=(p, "link 'base'", "nan"))


def test_no_mass_anywhere(tmp_path):
    p = write(tmp_path, robot(link("base", mass=None)))
    raises(E.MassError, load_urdf, p, contains=(p, "no mass"))


def test_moving_massless_subtree_names_the_joint(tmp_path):
    p = write(tmp_path, robot(link("base"), link("arm", mass=None), link("hand", mass=None),
                              joint("shoulder", "base", "arm"), joint("wrist", "arm", "hand", type="fixed")))
    raises(E.MassError, load_urdf, p, contains=(p, "joint 'shoulder'", "arm", "hand"))


# --- axes and limits ---------------------------------------------------------------------------

@pytest.mark.parametrize("axis", ["0 0 0", "nan 0 1", "inf 0 0"])
def test_bad_axis(tmp_path, axis):
    p = write(tmp_path, two_links(axis=axis))
    raises(E.AxisError, load_urdf, p, contains=(p, "joint 'hip'", "<axis>", axis))


def test_lower_above_upper(tmp_path):
    p = write(tmp_path, two_links(limit='<limit lower="1.5" upper="-0.5" effort="1" velocity="1"/>'))
    raises(E.LimitError, load_urdf, p, contains=(p, "joint 'hip'", "<limit>", "1.5", "-0.5"))


def test_nan_limit(tmp_path):
    p = write(tmp_path, two_links(limit='<limit lower="nan" upper="1" effort="1" velocity="1"/>'))
    raises(E.LimitError, load_urdf, p, contains=(p, "joint 'hip'", "lower", "nan"))


@pytest.mark.parametrize("attr", ["effort", "velocity"])
def test_negative_effort_or_velocity(tmp_path, attr):
    lim = {"lower": "-1", "upper": "1", "effort": "1", "velocity": "1", attr: "-3"}
    p = write(tmp_path, two_links(limit="<limit " + " ".join(f'{k}="{v}"' for k, v in lim.items()) + "/>"))
    raises(E.LimitError, load_urdf, p, contains=(p, "joint 'hip'", attr, "-3"))


def test_character_limits_lower_above_upper(tmp_path):
    t = character(tmp_path, CONTACT + "[joints.hip]\nlower = 0.5\nupper = 0.1\n")
    raises(E.LimitError, load_toml, t, contains=(t, "hip", "0.5", "0.1"))


def test_character_negative_effort(tmp_path):
    t = character(tmp_path, CONTACT + "[joints.hip]\neffort = -2.0\n")
    raises(E.LimitError, load_toml, t, contains=(t, "joints.hip.effort", "-2.0"))


# --- character file ----------------------------------------------------------------------------

def test_contact_on_missing_link(tmp_path):
    t = character(tmp_path, '[[contacts]]\nlink = "toe"\nname = "left_toe"\n')
    raises(E.ContactError, load_toml, t, contains=(t, "contact 'left_toe'", "link 'toe'", "c.urdf"))


def test_contact_point_malformed(tmp_path):
    t = character(tmp_path, '[[contacts]]\nlink = "leg"\npoint = [0.0, 1.0]\n')
    raises(E.ContactError, load_toml, t, contains=(t, "contacts[0].point"))


def test_contact_names_clash(tmp_path):
    t = character(tmp_path, CONTACT + CONTACT)
    raises(E.ContactError, load_toml, t, contains=(t, "contact 'leg'"))


@pytest.mark.parametrize("toml,where,key", [
    (CONTACT + "colour = 'red'\n", "contacts[0]", "colour"),
    ("mass_scale = 2.0\n" + CONTACT, "top level", "mass_scale"),
    (CONTACT + "[joints.hip]\nkind = 'knee'\nstifness = 3.0\n", "joints.hip", "stifness"),
    (CONTACT + "[planning]\nmu = 1.0\nfriction = 0.5\n", "planning", "friction"),
    (CONTACT + "[initial]\nbase_yaw = 0.3\n", "initial", "base_yaw"),
])
def test_unknown_keys(tmp_path, toml, where, key):
    t = character(tmp_path, toml)
    raises(E.CharacterFileError, load_toml, t, contains=(t, where, key))


def test_toml_syntax_error(tmp_path):
    t = character(tmp_path, CONTACT + "[planning\nmu = 1\n")
    raises(E.CharacterFileError, load_toml, t, contains=(t, "TOML"))


def test_toml_without_urdf_key(tmp_path):
    t = write(tmp_path, CONTACT, "c.toml")
    raises(E.CharacterFileError, load_toml, t, contains=(t, "urdf"))


def test_toml_urdf_missing_on_disk(tmp_path):
    t = write(tmp_path, 'urdf = "nowhere.urdf"\n' + CONTACT, "c.toml")
    raises(E.CharacterFileError, load_toml, t, contains=(t, "nowhere.urdf"))


def test_toml_without_contacts_guesses_them_and_an_empty_list_is_refused(tmp_path):
    """A character file that only sets limits (as the placeholder warnings advise) gets its contacts
    guessed as the bare model file does, and says so; an explicit empty list is refused."""
    t = character(tmp_path, "[joints.hip]\nlower = -1.0\nupper = 1.0\n")
    m = load_toml(t)
    assert [c.body for c in m.contacts] == ["leg"] and m.joints[0].lower == -1.0
    assert any("no [[contacts]] in the character file: contacts guessed at" in w for w in m.warnings)
    t = character(tmp_path, "contacts = []\n")
    raises(E.CharacterFileError, load_toml, t, contains=(t, "contacts", "at least one"))
    t = character(tmp_path, "contacts = 3\n")
    raises(E.CharacterFileError, load_toml, t, contains=(t, "contacts", "[[contacts]] tables"))


@pytest.mark.parametrize("toml,element", [
    (CONTACT + "[joints.hip]\nkind = 'ankle'\n", "joints.hip.kind"),
    (CONTACT + "[joints.hip]\nbend = 'sideways'\n", "joints.hip.bend"),
    (CONTACT + "[joints.hip]\nlower = 'low'\n", "joints.hip.lower"),
    (CONTACT + "[planning]\nplane = 'frontal'\n", "planning.plane"),
    (CONTACT + "[planning]\nnodes = 0\n", "planning.nodes"),
    (CONTACT + "[planning]\nmu = -1.0\n", "planning.mu"),
    (CONTACT + "[planning]\nmu = nan\n", "planning.mu"),
    (CONTACT + "[initial]\njoints = { hip = 'bent' }\n", "initial.joints.hip"),
    (CONTACT + "[joints.elbow]\nkind = 'elbow'\n", "[joints.elbow]"),
    (CONTACT + "[initial]\njoints = { elbow = 0.1 }\n", "elbow"),
])
def test_bad_character_values(tmp_path, toml, element):
    t = character(tmp_path, toml)
    raises(E.CharacterFileError, load_toml, t, contains=(t, element))


def test_marking_a_fixed_joint(tmp_path):
    urdf = robot(link("base"), link("leg"), link("foot"), joint("hip", "base", "leg"),
                 joint("ankle", "leg", "foot", type="fixed", limit=None))
    t = character(tmp_path, CONTACT + "[joints.ankle]\nkind = 'knee'\n", urdf=urdf)
    raises(E.CharacterFileError, load_toml, t, contains=(t, "ankle", "fixed"))


def test_initial_pose_outside_range(tmp_path):
    t = character(tmp_path, CONTACT + "[initial]\njoints = { hip = 2.0 }\n")
    raises(E.LimitError, load_toml, t, contains=(t, "hip", "2.0"))


def test_unknown_character(tmp_path):
    raises(E.CharacterNotFoundError, load_character, str(tmp_path / "nobody"), contains=("nobody", "bundled"))
    raises(E.CharacterNotFoundError, load_character, "no_such_character", contains=("no_such_character",))


def test_every_error_is_a_value_error_naming_its_file():
    e = E.MassError("x.urdf", "link 'a'", "bad")
    assert isinstance(e, ValueError) and isinstance(e, E.MorphologyError)
    assert str(e) == "x.urdf: link 'a': bad" and e.file == "x.urdf" and e.element == "link 'a'"


# --- the command line: exit 2 and one line, never a traceback ----------------------------------

CLI_CASES = {
    "malformed": (robot(link("base"))[:-12], "urdf"),
    "xxe": (f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{PASSWD}">]><robot name="r">{link("&x;")}</robot>', "urdf"),
    "cycle": (robot(link("a"), link("b"), joint("j1", "a", "b"), joint("j2", "b", "a")), "urdf"),
    "mass": (robot(link("base", mass="-1")), "urdf"),
    "type": (two_links(type="ball"), "urdf"),
    "nan": (two_links(axis="0 nan 1"), "urdf"),
    "unknown_key": ("mass_scale = 2\n" + CONTACT, "toml"),
    "bad_toml": ("urdf = \n", "toml"),
    "missing_contact_link": ('[[contacts]]\nlink = "toe"\n', "toml"),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_info_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    text, kind = CLI_CASES[case]
    path = write(tmp_path, text) if kind == "urdf" else character(tmp_path, text)
    assert cli_main(["info", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and str(path) in err
    for line in _passwd_lines():
        assert line not in err


def test_cli_info_unknown_character(capsys):
    assert cli_main(["info", "no_such_character"]) == 2
    out, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "no_such_character" in err and "Traceback" not in err


def test_cli_info_unreadable_file_is_bad_input(tmp_path, capsys):
    d = tmp_path / "folder.urdf"
    d.mkdir()
    (d / "folder.urdf").mkdir()  # a directory where a file is expected
    assert cli_main(["info", str(d / "folder.urdf")]) == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_knee_mark_on_a_prismatic_joint(tmp_path):
    t = character(tmp_path, CONTACT + "[joints.hip]\nkind = 'knee'\n", urdf=two_links(type="prismatic"))
    raises(E.CharacterFileError, load_toml, t, contains=(t, "[joints.hip]", "prismatic"))


def test_massless_base_with_one_moving_joint_is_singular(tmp_path):
    p = write(tmp_path, robot(link("base", mass=None), link("leg"), joint("hip", "base", "leg")))
    raises(E.MassError, load_urdf, p, contains=(p, "link 'base'", "no mass", "hip"))


def test_triangle_inequality_allows_rounding_only(tmp_path):
    ok = write(tmp_path, robot(link("base", inertia='ixx="0.01" iyy="0.01" izz="0.0200000001"')), "ok.urdf")
    assert load_urdf(ok).total_mass == 1.0
    bad = write(tmp_path, robot(link("base", inertia='ixx="0.01" iyy="0.01" izz="0.0201"')), "bad.urdf")
    raises(E.InertiaError, load_urdf, bad, contains=(bad, "triangle", "0.0201"))


def test_unescaped_ampersand_is_malformed_not_an_entity_attack(tmp_path):
    p = write(tmp_path, robot(link("a&b")))
    raises(E.URDFSyntaxError, load_urdf, p, contains=(p, "malformed XML"))


def test_external_dtd_is_never_loaded(tmp_path):
    # were the DTD read, its default would give the second link a name
    dtd = write(tmp_path, '<!ATTLIST link name CDATA "from_dtd">', "r.dtd")
    text = f'<?xml version="1.0"?><!DOCTYPE robot SYSTEM "{dtd.as_uri()}">' + robot(link("base"), "<link/>")[22:]
    p = write(tmp_path, text)
    raises(E.MissingAttributeError, load_urdf, p, contains=(p, "<link> #2"))


def test_xinclude_is_never_expanded(tmp_path):
    inc = f'<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="file://{PASSWD}" parse="text"/>'
    leg = link("leg").replace("</link>", inc + "</link>")
    p = write(tmp_path, robot(link("base"), leg, joint("hip", "base", "leg")))
    m = load_urdf(p)
    assert m.body_names == ("base", "leg")
    text = " ".join(m.body_names + m.warnings)
    assert all(line not in text for line in _passwd_lines())


@pytest.mark.parametrize("bad", ['name = "../../x"', 'name = ""', 'name = [1]', 'urdf = "a\\u0000b.urdf"'])
def test_character_name_and_urdf_path_are_checked(tmp_path, bad):
    """A name that would escape runs/ and a NUL in the URDF path are bad input, not tracebacks."""
    from urdf_io import load_character
    from urdf_io.errors import MorphologyError

    (tmp_path / "r.urdf").write_text('<robot name="r"><link name="b"><inertial><mass value="1"/>'
                                     '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>')
    lines = ['urdf = "r.urdf"', bad] if not bad.startswith("urdf") else [bad]
    (tmp_path / "c.toml").write_text("\n".join(lines) + "\n")
    with pytest.raises(MorphologyError) as ei:
        load_character(tmp_path / "c.toml")
    assert ("name" if "name" in bad else "urdf") in str(ei.value)
