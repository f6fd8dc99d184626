"""Test-session settings: a private dynamics cache, headless matplotlib; one shared small plan."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def _private_dynamics_cache(tmp_path_factory):
    """Tests never read or write the user's ~/.cache/gaitforge."""
    old = os.environ.get("GAITFORGE_CACHE")
    os.environ["GAITFORGE_CACHE"] = str(tmp_path_factory.mktemp("gaitforge-cache"))
    yield
    if old is None:
        os.environ.pop("GAITFORGE_CACHE", None)
    else:
        os.environ["GAITFORGE_CACHE"] = old


@pytest.fixture(scope="session")
def _runner_plan(tmp_path_factory, _private_dynamics_cache) -> Path:
    """The Finger Runner's 0.4 m plan (40 nodes of 10 ms), solved once per session."""
    from planner.plan import plan
    from planner.settings import PlanSettings
    from urdf_io import load_character

    out = tmp_path_factory.mktemp("finger_runner_plan")
    res = plan(load_character("finger_runner"), PlanSettings(nodes=40, hm=0.01, distance=0.4), out, quiet=True)
    assert res.converged, res.status
    return out


@pytest.fixture(scope="module")
def plan_dir(_runner_plan, tmp_path_factory) -> Path:
    """A private copy of the shared plan's folder for one test module (tests may write beside it)."""
    out = tmp_path_factory.mktemp("finger_runner")
    for f in _runner_plan.iterdir():
        if f.is_file():
            shutil.copy(f, out / f.name)
    return out


@pytest.fixture
def plan_cli_error(tmp_path):
    """Run ``gaitforge plan finger_runner ARGS --out DIR`` in a fresh process; assert it fails with a
    one-line message and writes nothing; return (that line, the whole stderr)."""
    def run(*argv: str) -> tuple[str, str]:
        out = tmp_path / "run"
        r = subprocess.run([sys.executable, "-m", "gaitforge", "plan", "finger_runner", *argv, "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode != 0 and len(lines) == 1, r.stderr
        assert not out.exists()
        return lines[0], r.stderr
    return run
