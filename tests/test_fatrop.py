"""The stage-wise form FATROP needs (planner/fatrop.py): same rows as the planner's NLP, a structure
FATROP's interface accepts, and clear refusals where the form cannot hold the problem."""
from __future__ import annotations


import casadi as ca
import numpy as np
import pytest

from planner.dynamics import get_dynamics
from planner.errors import PlannerInputError
from planner.fatrop import _stage_function, solve_fatrop, stage_layout
from planner.ipopt import solve
from planner.nlp import build_nlp
from planner.plan import _guess
from planner.settings import PlanSettings
from urdf_io import load_character


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    m = load_character("finger_runner")
    s = PlanSettings(distance=0.3, nodes=12, coarse_factor=1, max_loading_rate=None)   # its rows couple stages
    nlp = build_nlp(m, get_dynamics(m, s.mode), s)
    x0 = np.clip(nlp.vars.pack(_guess(nlp, m)), nlp.lbw, nlp.ubw)
    o = solve(nlp, x0, log_path=tmp_path_factory.mktemp("fatrop") / "solver.log", label="ipopt", quiet=True)
    assert o.success, o.status
    return nlp, o


def test_layout_is_a_permutation_with_eps_on_every_stage(solved):
    nlp, _ = solved
    lay = stage_layout(nlp)
    assert len(lay.z_to_w) == (lay.N + 1) * lay.nx + lay.N * lay.nu
    assert sorted(set(lay.z_to_w.tolist())) == list(range(nlp.vars.n))     # every variable, once or as eps
    eps = nlp.vars.slice("eps").start
    assert (lay.z_to_w == eps).sum() == lay.N + 1
    assert np.array_equal(lay.z_to_w[lay.w_to_z], np.arange(nlp.vars.n))


def test_stage_rows_equal_the_planners_at_a_solution(solved):
    """At a point that meets the integration rows, the stage-wise rows (end node substituted) are the
    planner's rows: gaps zero, the other rows equal."""
    nlp, o = solved
    lay = stage_layout(nlp)
    S = _stage_function(nlp, lay)
    z = o.x[lay.z_to_w]
    stride = lay.nx + lay.nu
    rows = np.array(ca.Function("g", [nlp.w], [nlp.g])(o.x)).ravel().reshape(lay.N, -1)
    nq2 = lay.nx - 1
    for k in range(lay.N):
        xk, uk = z[k * stride:k * stride + lay.nx], z[k * stride + lay.nx:(k + 1) * stride]
        xk1 = z[(k + 1) * stride:(k + 1) * stride + lay.nx]
        out = np.array(S(xk, uk, xk1)).ravel()
        assert np.abs(out[:lay.nx]).max() < 1e-7                          # gaps close at the solution
        assert np.allclose(out[lay.nx:], rows[k, nq2:], atol=1e-6)
    # and the path rows do not depend on the next stage's state
    xs, us, x1s = ca.SX.sym("x", lay.nx), ca.SX.sym("u", lay.nu), ca.SX.sym("x1", lay.nx)
    assert not ca.depends_on(S(xs, us, x1s)[lay.nx:], x1s)


def test_fatrop_accepts_the_structure_and_reports_its_outcome(solved):
    nlp, o = solved
    r = solve_fatrop(nlp, o.x, max_iter=3)
    assert r.iterations >= 1 and r.x.shape == (nlp.vars.n,)
    assert r.success == (r.status == "Solve_Succeeded")


def test_refusals_name_the_reason():
    m = load_character("finger_runner")
    dyn = get_dynamics(m, "sagittal")
    with pytest.raises(PlannerInputError, match="implicit"):
        be = build_nlp(m, dyn, PlanSettings(distance=0.3, nodes=6, integrator="backward", max_loading_rate=None))
        _stage_function(be, stage_layout(be))
    with pytest.raises(PlannerInputError, match="periodicity"):
        PlanSettings(task="cycle", solver="fatrop", max_loading_rate=None).validate()
    with pytest.raises(PlannerInputError, match="periodicity"):
        stage_layout(build_nlp(m, dyn, PlanSettings(task="cycle", nodes=6, max_loading_rate=None)))
    with pytest.raises(PlannerInputError, match="loading-rate limit ties each step's forces"):
        stage_layout(build_nlp(m, dyn, PlanSettings(distance=0.3, nodes=6)))
    with pytest.raises(PlannerInputError, match="loading-rate"):
        PlanSettings(solver="fatrop", max_loading_rate=60.0).validate()
    with pytest.raises(PlannerInputError, match=r"load share sums each contact's force.*--load-share 0"):
        stage_layout(build_nlp(m, dyn, PlanSettings(distance=0.3, nodes=6, max_loading_rate=None, load_share=0.5)))
    with pytest.raises(PlannerInputError, match="--load-share 0 or use ipopt"):
        PlanSettings(solver="fatrop", max_loading_rate=None, load_share=0.5).validate()
