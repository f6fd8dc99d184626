"""Transcriptions: each scheme's order on a known motion, and what the default buys on a real plan."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from planner.plan import plan
from planner.settings import PlanSettings
from planner.step_accuracy import step_errors
from planner.dynamics import get_dynamics
from planner.transcription import TRANSCRIPTIONS, get_transcription
from urdf_io import load_character


def _oscillator_step(name: str, h: float) -> float:
    """|q_1 - cos h| after one step of q'' = -q from q = 1, v = 0, through the scheme's own rows."""
    tr = get_transcription(name)
    qk, vk = ca.DM([1.0]), ca.DM([0.0])
    z = ca.SX.sym("z", 2 + tr.n_extra(1))
    q1, v1, e = z[0], z[1], z[2:]
    st = tr.stages(qk, vk, q1, v1, e, h, 1.0)
    G = ca.vertcat(tr.integration(qk, vk, q1, v1, e, h, 1.0), tr.internal(qk, vk, e, h, 1.0),
                   *[s.a + s.q for s in st])
    assert G.shape[0] == z.shape[0], "a transcription's rows must determine its step"
    J = ca.Function("J", [z], [ca.jacobian(G, z), G])
    Jz, G0 = J(np.zeros(z.shape[0]))
    sol = -np.linalg.solve(np.array(Jz), np.array(G0)).ravel()     # the rows are linear here
    return abs(sol[0] - np.cos(h))


@pytest.mark.parametrize("name", sorted(TRANSCRIPTIONS))
def test_each_scheme_has_its_order(name):
    """Halving the step divides the local error by 2^(order+1) (within a margin)."""
    tr = get_transcription(name)
    e1, e2 = _oscillator_step(name, 0.2), _oscillator_step(name, 0.1)
    observed = np.log2(e1 / e2) - 1
    assert observed > tr.order - 0.35, f"{name}: observed order {observed:.2f}, claimed {tr.order}"


def test_lifted_and_compact_collocation_give_the_same_step():
    tr = get_transcription("radau3")
    assert tr.lifted
    a = _oscillator_step("radau3", 0.3)
    tr.lifted = False
    try:
        b = _oscillator_step("radau3", 0.3)
    finally:
        tr.lifted = True
    assert a == pytest.approx(b, rel=1e-9, abs=1e-15)


@pytest.fixture(scope="module")
def runner():
    return load_character("finger_runner")


@pytest.mark.slow
def test_default_transcription_is_accurate_in_continuous_time(runner, tmp_path):
    """At the method's 20 ms step the default's steps are the continuous motion (issue 11 target:
    median <= 1e-3 rad, 90th percentile <= 1e-2 rad); backward Euler's are not."""
    dyn = get_dynamics(runner, "sagittal")
    errs = {}
    for integ in (PlanSettings().integrator, "backward"):
        r = plan(runner, PlanSettings(nodes=30, distance=1.0, integrator=integ), tmp_path / integ, quiet=True)
        assert r.converged, r.status
        errs[integ] = step_errors(r.trajectory, dyn)
        assert r.report["step_accuracy"]["joint_error_rad"]["median"] == pytest.approx(errs[integ].median)
    default = errs[PlanSettings().integrator]
    assert default.median <= 1e-3 and default.p90 <= 1e-2
    assert errs["backward"].p90 > 1e-2 and errs["backward"].p90 > 20 * default.p90


def test_normal_force_cap(runner, tmp_path):
    r = plan(runner, PlanSettings(nodes=20, distance=0.5, max_grf=1.5), tmp_path, quiet=True)
    assert r.converged, r.status
    assert r.report["loads"]["peak_normal_bw"] <= 1.5 + 1e-6
    assert r.report["settings"]["max_grf"] == 1.5
