"""The package as a user gets it: build the wheel, `pip install` it (with exactly the dependencies
pyproject.toml declares) into a fresh venv, and run `gaitforge` from an empty folder.

Marked ``install``; it runs in ``make test`` (pip reuses its cache, so about a minute).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "gaitforge", "urdf_io", "planner", "hw_export", "sim_playback",
           "characters")

pytestmark = [pytest.mark.install, pytest.mark.timeout(600)]

MJCF = """<mujoco model="stick">
  <worldbody>
    <body name="torso" pos="0 0 0.5">
      <freejoint name="root"/>
      <geom type="capsule" fromto="-0.1 0 0 0.1 0 0" size="0.04"/>
      <body name="leg" pos="0 0 0">
        <joint name="hip" type="hinge" axis="0 1 0" range="-60 60"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "GAITFORGE_CHARACTERS", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def _run(cmd, cwd, env, timeout=300):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv bin folder, env, an empty working folder) with the wheel installed."""
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"))
        else:
            shutil.copy2(p, src / name)
    env = _env()
    env["GAITFORGE_CACHE"] = str(tmp / "cache")
    wheels = tmp / "wheels"
    r = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", wheels, src], tmp, env)
    assert r.returncode == 0, r.stderr[-3000:]
    (wheel,) = wheels.glob("gaitforge-*.whl")
    venv = tmp / "venv"
    base_python = getattr(sys, "_base_executable", None) or sys.executable
    r = _run([base_python, "-m", "venv", venv], tmp, env)
    assert r.returncode == 0, r.stderr[-3000:]
    bin_ = venv / "bin"
    r = _run([bin_ / "python", "-m", "pip", "install", "-q", wheel], tmp, env, timeout=500)
    assert r.returncode == 0, r.stderr[-3000:]
    work = tmp / "empty"
    work.mkdir()
    return bin_, env, work


def test_wheel_declares_every_import_and_nothing_else(installed):
    bin_, env, work = installed
    r = _run([bin_ / "python", "-m", "pip", "list", "--format=freeze"], work, env)
    names = {line.split("==")[0].lower() for line in r.stdout.splitlines()}
    assert "gaitforge" in names
    assert not names & {"yourdfpy", "trimesh", "scipy", "networkx"}, names
    r = _run([bin_ / "python", "-c", "import gaitforge.cli, urdf_io, planner, hw_export, sim_playback; "
              "print(urdf_io.__file__)"], work, env)
    assert r.returncode == 0, r.stderr
    assert str(installed[0].parent) in r.stdout  # the venv's copy, not the checkout


def test_info_from_an_empty_folder(installed):
    bin_, env, work = installed
    r = _run([bin_ / "gaitforge", "info", "finger_runner"], work, env)
    assert r.returncode == 0, r.stderr
    assert "finger_runner" in r.stdout and "contacts" in r.stdout
    assert "Traceback" not in r.stderr


def test_short_plan_from_an_empty_folder(installed):
    bin_, env, work = installed
    r = _run([bin_ / "gaitforge", "plan", "finger_runner", "--distance", "0.3", "--nodes", "20", "--out", "out"],
             work, env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert (work / "out" / "trajectory.npz").is_file() and (work / "out" / "report.json").is_file()
    # without the sim extra (no MuJoCo) a plan is made once and not replayed
    assert "replay in MuJoCo" not in r.stdout and "replay_tries" not in (work / "out" / "report.json").read_text()


def test_export_from_an_empty_folder(installed):
    """glTF needs pygltflib, a core dependency: `pip install .` alone exports both formats."""
    bin_, env, work = installed
    if not (work / "out" / "trajectory.npz").is_file():
        r = _run([bin_ / "gaitforge", "plan", "finger_runner", "--distance", "0.3", "--nodes", "20", "--out", "out"],
                 work, env)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    for name in ("run.glb", "run.bvh"):
        r = _run([bin_ / "gaitforge", "export", "out", "--out", name], work, env)
        assert r.returncode == 0, r.stderr
        assert (work / name).stat().st_size > 1000
    assert (work / "run.glb").read_bytes()[:4] == b"glTF"


def test_mjcf_without_the_sim_extra_says_which_extra(installed):
    bin_, env, work = installed
    (work / "stick.xml").write_text(MJCF)
    r = _run([bin_ / "gaitforge", "info", "stick.xml"], work, env)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "mujoco" in r.stderr and "gaitforge[sim]" in r.stderr


def test_sweep_without_the_sweep_extra_says_which_extra(installed):
    bin_, env, work = installed
    (work / "sweep.toml").write_text('character = "finger_runner"\n[plan]\ndistance = 0.3\nnodes = 20\n'
                                     '[[vary]]\nname = "mu"\nkind = "mu"\nvalues = [1.0, 2.0]\n')
    r = _run([bin_ / "gaitforge", "sweep", "sweep.toml", "--out", "sw"], work, env)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "gaitforge[sweep]" in r.stderr and "Dask" in r.stderr
    # nothing planned, and a spec error still comes first and names its field
    assert not (work / "sw").exists()
    (work / "bad.toml").write_text('character = "finger_runner"\n[[vary]]\nname = "x"\nkind = "wingspan"\nvalues = [1]\n')
    r = _run([bin_ / "gaitforge", "sweep", "bad.toml", "--out", "sw2"], work, env)
    assert r.returncode == 2 and "vary[0] (x).kind" in r.stderr, r.stderr
