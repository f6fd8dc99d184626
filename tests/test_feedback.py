"""The plan's feedback law (planner.feedback): its linearisation is the plan's own step, and a replay in
real MuJoCo depends on it (zeroed or perturbed gains fail, as does a plan with 30% of its torques)."""
from __future__ import annotations

import json
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from planner.dynamics import get_dynamics
from planner.feedback import _symbolic_step, linearise, pinned_contacts
from planner.gains import Gains
from planner.nlp import row_scales
from planner.plan import plan
from planner.residuals import layout_columns, stage_accelerations
from planner.settings import PlanSettings
from planner.trajectory import Trajectory
from planner.transcription import get_transcription
from urdf_io import load_character


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("fb")
    m = load_character("finger_runner")
    r = plan(m, PlanSettings(nodes=30, distance=1.0), out, quiet=True)
    assert r.converged, r.status
    return m, r, out


def test_gains_file_follows_the_contract(planned):
    m, r, out = planned
    g = Gains.load(out / "gains.npz")
    tr = Trajectory.load(out / "trajectory.npz")
    assert np.array_equal(g.t, tr.t)
    cols = [list(tr.q_names).index(n) for n in g.x_names if not n.endswith(".vel")]
    assert np.allclose(g.x_ref[:, :len(cols)], tr.q[:, cols])
    assert g.x_names[len(cols):] == tuple(n + ".vel" for n in g.x_names[:len(cols)])
    jc = [list(tr.tau_names).index(n) for n in g.u_names]
    assert np.allclose(g.u_ref, tr.tau[:, jc]) and g.K.shape == (tr.n_intervals, len(jc), 2 * len(cols))
    rep = json.loads((out / "report.json").read_text())
    assert rep["feedback"]["file"] == "gains.npz" and rep["feedback"]["linearisation_residual"] < 1e-5
    # the law at the plan's own state gives the plan's torques
    k = 11
    assert np.allclose(g.control(float(tr.t[k]), g.x_ref[k]), np.clip(g.u_ref[k], -g.u_max, g.u_max))


def test_linearisation_is_the_derivative_of_the_plans_own_step(planned):
    """A_k x + B_k u against central finite differences of the implicit step solved by Newton."""
    m, r, out = planned
    tr = r.trajectory
    s = r.report["settings"]
    L = r.report["scales"]["length"]
    dyn = get_dynamics(m, tr.mode)
    lin = linearise(tr, dyn, s["integrator"], L, 0.1)
    trans = get_transcription(s["integrator"])
    lay = dyn.layout
    nq, nj, nc = lay.nq, lay.nj, len(tr.contact_names)
    mg = tr.mass * 9.81
    fun, ne, d = _symbolic_step(dyn, trans, nc, tr.mode, mg, L, row_scales(lay, dyn.sliders, mg, L), 0.1)
    z = ca.MX.sym("z", fun.size1_in(0))
    x, u, p = ca.MX.sym("x", 2 * nq), ca.MX.sym("u", nj), ca.MX.sym("p", fun.size1_in(3))
    G = ca.Function("G", [z, ca.vertcat(x, u, p)], [fun(z, x, u, p)[0]])
    rf = ca.rootfinder("step", "newton", G, {"abstol": 1e-13})
    cols = layout_columns(tr, dyn)
    q, qd = tr.q[:, cols], tr.qd[:, cols]
    jc = [list(tr.tau_names).index(n) for n in lay.joint_names]
    Fw = np.transpose(tr.contact_force, (0, 2, 1))
    E = stage_accelerations(dyn, trans, q, qd, tr.tau[:, jc], Fw, np.diff(tr.t), L)
    checked = 0
    pins = pinned_contacts(tr)
    for k in range(tr.n_intervals):
        pin = pins[k].astype(float)
        if k % 4 and not pin.any():
            continue
        lam = np.zeros((d, nc))
        lam[0], lam[-1] = Fw[k, 0] / mg * pin, Fw[k, 2] / mg * pin
        vt = np.array(dyn.contact_vel(q[k + 1], qd[k + 1]))
        pk = np.concatenate([Fw[k].T.ravel(), pin, vt.T.ravel(), lam.T.ravel(), [tr.t[k + 1] - tr.t[k]]])
        z0 = np.concatenate([q[k + 1], qd[k + 1], E[:, k], lam.T.ravel()])
        xk, uk = np.concatenate([q[k], qd[k]]), tr.tau[k, jc]
        rng = np.random.default_rng(k)
        dx, du = rng.normal(0, 1e-4, 2 * nq), rng.normal(0, 1e-3, nj)
        ends = [np.array(rf(z0, np.concatenate([xk + sg * dx, uk + sg * du, pk])))[:2 * nq, 0] for sg in (1, -1)]
        fd = (ends[0] - ends[1]) / 2
        pred = lin.A[k] @ dx + lin.B[k] @ du
        assert np.abs(fd - pred).max() <= 1e-3 * np.abs(pred).max() + 1e-9, f"step {k}"
        checked += 1
    assert checked >= 8


@pytest.mark.mujoco
def test_replay_depends_on_the_gains(planned):
    pytest.importorskip("mujoco")
    from sim_playback.replay import PERTURBATIONS, ReplaySettings, length_scale, replay

    m, r, out = planned
    tr, g = r.trajectory, Gains.load(out / "gains.npz")
    L = length_scale(tr, r.report)
    s = ReplaySettings(mu=r.report["settings"]["mu"])
    good = replay(tr, m, s, length=L, gains=g)
    assert good.verifies, (good.distance_ratio, good.fell_reason)
    zeroed = replay(tr, m, s, length=L, gains=g.scaled(0.0))
    assert zeroed.max_joint_error > 3 * good.max_joint_error
    # with the contact rules (feet that stick and land before they load) this short plan even replays
    # open loop, 3.5x further off; with every mass 10% off only the law keeps it up
    for pert in PERTURBATIONS[:2]:
        sp = replace(s, perturbation=pert)
        with_law, without = replay(tr, m, sp, length=L, gains=g), replay(tr, m, sp, length=L, gains=g.scaled(0.0))
        assert with_law.verifies and not without.verifies, (pert.name, with_law.distance_ratio, without.fell_reason)
    rng = np.random.default_rng(0)
    noisy = replace(g, K=g.K * rng.uniform(-1.0, 3.0, g.K.shape))
    bad = replay(tr, m, s, length=L, gains=noisy)
    assert not bad.verifies or bad.max_joint_error > 3 * good.max_joint_error
    # a plan with 30% of its torques (and a law that feeds them forward) falls short
    weak = replay(replace(tr, tau=tr.tau * 0.3), m, s, length=L, gains=replace(g, u_ref=g.u_ref * 0.3))
    assert not weak.verifies
