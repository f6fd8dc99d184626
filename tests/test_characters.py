"""The four bundled characters of the paper: counts, marks, round trip through the writer, MuJoCo."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from gaitforge.cli import main as cli_main
from urdf_io import bundled_characters, characters_dir, load_character, load_toml, urdf_string, write_character

# name: (links, contacts, knees, elbows) as in the paper (knees/elbows: how many of each are marked)
PAPER = {
    "finger_runner": (5, 2, 2, 0),
    "canine": (11, 4, 2, 2),
    "humanoid": (11, 2, 2, 2),
    "giraffe": (13, 4, 2, 2),
}
NAMES = sorted(PAPER)


def test_all_four_are_bundled():
    assert set(PAPER) <= set(bundled_characters())
    for name in PAPER:
        d = characters_dir() / name
        assert (d / f"{name}.urdf").is_file() and (d / f"{name}.toml").is_file()


@pytest.mark.parametrize("name", NAMES)
def test_counts_match_the_paper(name):
    links, contacts, _, _ = PAPER[name]
    m = load_character(name)
    assert m.name == name
    assert len(m.bodies) == links and m.n_joints == links - 1
    assert sum(len(b.links) for b in m.bodies) == links  # no fixed joints hiding extra links
    assert len(m.contacts) == contacts
    assert m.warnings == ()


@pytest.mark.parametrize("name", NAMES)
def test_knees_and_elbows_are_marked_and_one_sided(name):
    _, _, knees, elbows = PAPER[name]
    m = load_character(name)
    k = [j for j in m.joints if j.kind == "knee"]
    e = [j for j in m.joints if j.kind == "elbow"]
    assert (len(k), len(e)) == (knees, elbows)
    for j in k:
        assert j.lower >= 0.0 and j.upper > 0.5
    for j in e:
        assert j.upper <= 0.0 and j.lower < -0.5


@pytest.mark.parametrize("name", NAMES)
def test_plausible_real_world_bodies(name):
    m = load_character(name)
    lo, hi = {"finger_runner": (1, 10), "canine": (10, 50), "humanoid": (50, 100), "giraffe": (200, 1500)}[name]
    assert lo < m.total_mass < hi
    for b in m.bodies:
        assert b.mass > 0
        ev = np.linalg.eigvalsh(np.asarray(b.inertia))
        assert ev[0] > 0 and ev[0] + ev[1] >= ev[2] * (1 - 1e-9)
    for j in m.joints:
        assert np.isfinite(j.lower) and np.isfinite(j.upper) and j.lower < j.upper
        assert 0 < j.effort < np.inf
    q0 = dict(m.initial_joints)
    for j in m.joints:
        assert j.lower <= q0.get(j.name, 0.0) <= j.upper


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_through_the_writer(tmp_path, name):
    m = load_character(name)
    toml = write_character(m, tmp_path)
    assert toml == tmp_path / f"{name}.toml" and (tmp_path / f"{name}.urdf").is_file()
    m2 = load_toml(toml)
    assert m.differences(m2) == []
    assert m.isclose(m2)
    assert m2.dynamics_key() == m.dynamics_key()
    assert m2.planning == m.planning and m2.initial_base_pitch == m.initial_base_pitch
    assert [j.kind for j in m2.joints] == [j.kind for j in m.joints]


@pytest.mark.parametrize("name", NAMES)
def test_bundled_files_match_their_generator(name):
    spec = importlib.util.spec_from_file_location("make_characters", characters_dir() / "make_characters.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    generated = mod.ALL[name]()
    assert generated.differences(load_character(name)) == []


@pytest.mark.mujoco
@pytest.mark.parametrize("name", NAMES + ["quad3d", "arm3d"])
def test_written_urdf_loads_in_mujoco_with_the_same_mass(tmp_path, name):
    mujoco = pytest.importorskip("mujoco")
    data = Path(__file__).resolve().parent / "data"
    m = load_character(data / f"{name}.toml" if name in ("quad3d", "arm3d") else name)
    write_character(m, tmp_path)
    model = mujoco.MjModel.from_xml_string((tmp_path / f"{m.name}.urdf").read_text())
    massless = sum(1 for b in m.bodies if b.mass == 0)
    assert float(model.body_mass.sum()) == pytest.approx(m.total_mass, abs=1e-12 + 2e-9 * massless)
    assert model.njnt == m.n_joints
    for b in m.bodies:
        assert float(model.body(b.name).mass[0]) == pytest.approx(b.mass, abs=2e-9)
    for j in m.joints:
        mj = model.joint(j.name)
        if np.isfinite(j.lower):
            assert bool(model.jnt_limited[mj.id]) and np.allclose(model.jnt_range[mj.id], [j.lower, j.upper])


@pytest.mark.parametrize("name", NAMES)
def test_cli_info_prints_the_summary(capsys, name):
    assert cli_main(["info", name]) == 0
    out, err = capsys.readouterr()
    links = PAPER[name][0]
    assert f"DOF: 6 + {links - 1} = {links + 5} (3d); sagittal: 3 + {links - 1} = {links + 2}" in out
    assert f"{PAPER[name][1]} contacts" in out and err == ""


def test_every_bundled_character_ships_in_the_wheel():
    """pyproject lists each character folder as package data, so `pip install gaitforge` can load it."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert cfg["package-dir"]["gaitforge.characters"] == "characters"
    for name in bundled_characters():
        assert f"gaitforge.characters.{name}" in cfg["packages"], name
        assert "*.urdf" in cfg["package-data"][f"gaitforge.characters.{name}"], name


def test_an_installed_wheel_finds_its_characters(tmp_path, monkeypatch):
    """Without a checkout beside urdf_io, the copy under gaitforge/characters is used."""
    import urdf_io.character as ch

    fake_pkg = tmp_path / "site" / "gaitforge" / "characters" / "finger_runner"
    fake_pkg.mkdir(parents=True)
    src = characters_dir() / "finger_runner"
    for f in ("finger_runner.urdf", "finger_runner.toml"):
        (fake_pkg / f).write_text((src / f).read_text())
    monkeypatch.delenv("GAITFORGE_CHARACTERS", raising=False)
    monkeypatch.setattr(ch, "__file__", str(tmp_path / "site" / "urdf_io" / "character.py"))
    spec = importlib.util.spec_from_loader("gaitforge", loader=None, is_package=True)
    spec.submodule_search_locations = [str(tmp_path / "site" / "gaitforge")]
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: spec if name == "gaitforge" else None)
    assert ch.characters_dir() == tmp_path / "site" / "gaitforge" / "characters"
    m = ch.load_character("finger_runner")
    assert len(m.bodies) == 5 and Path(m.source).is_relative_to(tmp_path)
