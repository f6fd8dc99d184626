"""The peak normal force per contact for a body's limbs (planner.nlp.nominal_grf, planner.plan.body_grf):
a character file without ``max_grf`` gets 3 body weights on one or two limbs, else 5 shared by the
limbs its contacts sit on; the command line and the file win; ``--servos`` keeps the 3 its servo walk was measured with."""
from __future__ import annotations

from dataclasses import replace

import pytest

from plan_support import hopper
from planner.nlp import LIMBS_GRF, METHOD_GRF, nominal_grf
from planner.plan import body_grf
from urdf_io import load_character, write_character
from urdf_io.morphology import Contact


def test_nominal_grf_is_a_bipeds_three_or_five_shared_between_more_limbs():
    assert nominal_grf(1) == METHOD_GRF == 3.0          # a pogo stick
    assert nominal_grf(2) == METHOD_GRF                 # a biped runs on one foot at a time
    assert nominal_grf(3) == pytest.approx(5 / 3)
    assert nominal_grf(4) == pytest.approx(1.25)
    assert nominal_grf(6) == pytest.approx(LIMBS_GRF / 6)
    assert nominal_grf(0) == METHOD_GRF                 # no contacts: nothing to share


def test_limbs_are_the_bodies_the_contacts_sit_on():
    """A heel and a toe on one foot are one limb; the bundled characters by their feet."""
    m = hopper()
    assert body_grf(m) == nominal_grf(len({c.body for c in m.contacts}))
    c0 = m.contacts[0]
    heel = Contact(c0.name + "_heel", c0.body, (c0.point[0] - 0.01, c0.point[1], c0.point[2]), c0.link)
    assert body_grf(replace(m, contacts=m.contacts + (heel,))) == body_grf(m)
    assert body_grf(load_character("finger_runner")) == METHOD_GRF
    assert body_grf(load_character("humanoid")) == METHOD_GRF
    assert body_grf(load_character("canine")) == pytest.approx(1.25)
    assert body_grf(load_character("giraffe")) == pytest.approx(1.25)


def test_gaitforge_plan_takes_the_limbs_cap_unless_told(tmp_path):
    """settings_from_args: the body's cap without max_grf in the file; --max-grf and the file's value
    win; with --servos the 3 body weights of the servo walk; the writer leaves an unset cap out."""
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args

    ap = build_parser()
    canine = load_character("canine")
    assert canine.planning.max_grf is None
    assert settings_from_args(canine, ap.parse_args(["plan", "canine"])).max_grf == pytest.approx(1.25)
    assert settings_from_args(canine, ap.parse_args(["plan", "canine", "--max-grf", "2"])).max_grf == 2.0
    servos = tmp_path / "servos.toml"       # never read: the flag alone chooses the cap
    assert settings_from_args(canine, ap.parse_args(["plan", "canine", "--servos", str(servos)])).max_grf == METHOD_GRF
    toml = write_character(canine, tmp_path / "c", "dog")
    assert "max_grf" not in toml.read_text()
    toml.write_text(toml.read_text().replace("[planning]", "[planning]\nmax_grf = 1.8", 1))
    m2 = load_character(toml)
    assert m2.planning.max_grf == 1.8
    assert settings_from_args(m2, ap.parse_args(["plan", str(toml)])).max_grf == 1.8
    assert "max_grf = 1.8" in write_character(m2, tmp_path / "c2", "dog2").read_text()


def test_a_design_sweep_takes_the_base_characters_cap(tmp_path):
    from gaitforge.sweep.design import base_settings
    from gaitforge.sweep.spec import load_spec

    spec = tmp_path / "sweep.toml"
    spec.write_text('character = "canine"\n[plan]\ndistance = 0.5\nnodes = 10\n'
                    '[[vary]]\nname = "legs"\nkind = "scale_length"\nlinks = ["front_left_upper"]\nvalues = [0.9, 1.1]\n')
    assert base_settings(load_spec(spec), load_character("canine")).max_grf == pytest.approx(1.25)
    spec.write_text(spec.read_text().replace("nodes = 10", "nodes = 10\nmax_grf = 2.0"))
    assert base_settings(load_spec(spec), load_character("canine")).max_grf == 2.0
