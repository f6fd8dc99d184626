"""FATROP (Vanroye et al. 2023): the NLP in the stage-wise form a Riccati-based interior-point solver needs.

FATROP factorises the KKT system of an optimal control problem stage by stage, in time linear in the
horizon, where MUMPS treats it as a general sparse matrix. It needs (CasADi's ``fatrop`` nlpsol,
``structure_detection = "manual"``):

- variables interleaved per stage, z = [x_0 u_0 x_1 u_1 ... x_N];
- for each stage k < N first the gap-closing rows x_k+1 - F(x_k, u_k) = 0 (identity in x_k+1), then
  the stage's other rows, which may depend on x_k and u_k only.

The planner's NLP fits that form after one substitution: every transcription's first interval rows
are q_k+1 - Q(.) and v_k+1 - V(.), linear in the end node with identity, and explicit in node k and
the interval's own variables (torque, forces, slacks, step scale, stage accelerations and lifted
stage states). So x_k = (q_k, v_k, eps_k) with eps copied along the stages (eps_k+1 = eps_k),
u_k = everything else of interval k, and the end node in the interval's other rows (contact heights,
complementarity, slip) is replaced by its explicit expression. Bounds map one to one. A cycle's
periodicity couples the first and last stages, which this form cannot hold: cycles are refused here
(``PlanSettings.validate`` names IPOPT for them).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.errors import PlannerInputError
from planner.ipopt import SolveOutcome
from planner.nlp import NLP


@dataclass(frozen=True)
class StageLayout:
    """Where each stage-wise variable z[i] lives in the planner's flat vector w (``z_to_w``), and one z
    position for each w index (``w_to_z``: eps from stage 0)."""

    N: int
    nq: int
    nx: int
    nu: int
    ng: int
    local_eps: int                 # eps's place among one interval's local variables
    z_to_w: np.ndarray
    w_to_z: np.ndarray


# the NLP's rows outside the intervals (planner.nlp task rows): why FATROP cannot take each, what drops it
_TASK_ROWS = {
    "periodic": ("a cycle's periodicity couples the first and last stages", ""),
    "loading_rate": ("the loading-rate limit ties each step's forces to the next step's", "--max-loading-rate 0"),
    "standing_start": ("the standing start sums the first step's forces in a row of its own", "--no-standing-start"),
    "landed_end": ("the landed end sums the last step's forces in a row of its own", "--no-landed-end"),
    "load_share": ("the load share sums each contact's force over every step", "--load-share 0"),
}


def stage_layout(nlp: NLP) -> StageLayout:
    """The stage-wise ordering of ``nlp``'s variables."""
    rows = [g for g in _TASK_ROWS if nlp.groups.get(g)]
    if rows or int(nlp.g_task.shape[0]):
        why = "; ".join(_TASK_ROWS[g][0] for g in rows) or "the task's rows couple stages"
        fix = " ".join(_TASK_ROWS[g][1] for g in rows if _TASK_ROWS[g][1])
        raise PlannerInputError(f"--solver fatrop: {why}, which FATROP's stage-wise form cannot hold; "
                                + (f"add {fix} or " if fix else "") + "use --solver ipopt")
    nq = nlp.dyn.layout.nq
    it, N = nlp.interval, nlp.N
    n_local = it.index.shape[1]
    eps_w = nlp.vars.slice("eps").start
    local_eps = int(np.flatnonzero(it.index[0] == eps_w)[0])
    u_local = np.r_[4 * nq:local_eps, local_eps + 1:n_local]
    nx, nu = 2 * nq + 1, len(u_local)
    z = []
    for k in range(N):
        z += list(it.index[k][:2 * nq]) + [eps_w] + list(it.index[k][u_local])
    z += list(it.index[N - 1][2 * nq:4 * nq]) + [eps_w]
    z_to_w = np.array(z, dtype=np.int64)
    w_to_z = np.full(nlp.vars.n, -1, dtype=np.int64)
    for i in range(len(z_to_w) - 1, -1, -1):       # first occurrence wins: eps from stage 0
        w_to_z[z_to_w[i]] = i
    if (w_to_z < 0).any():
        raise AssertionError("stage layout misses variables")
    ng = nlp.n_interval_rows // N - 2 * nq
    return StageLayout(N=N, nq=nq, nx=nx, nu=nu, ng=ng, local_eps=local_eps, z_to_w=z_to_w, w_to_z=w_to_z)


def _stage_function(nlp: NLP, lay: StageLayout) -> ca.Function:
    """S(x_k, u_k, x_k+1) -> [gap; path] of one stage, the path rows free of x_k+1."""
    nq, local_eps = lay.nq, lay.local_eps
    it = nlp.interval
    loc = ca.SX.sym("loc", it.index.shape[1])
    rows = it.rows(loc)
    xb = loc[2 * nq:4 * nq]
    # the first rows are xb - end(node k, interval): linear in the end node with identity, for the
    # collocation schemes; then end = -rows(xb = 0)
    J = ca.jacobian(rows[:2 * nq], xb)
    explicit = not ca.depends_on(J, loc) and np.allclose(np.array(ca.DM(ca.densify(ca.evalf(J)))), np.eye(2 * nq))
    end = -ca.substitute(rows[:2 * nq], xb, ca.DM.zeros(2 * nq))
    if not explicit:
        raise PlannerInputError(f"--solver fatrop: the {nlp.settings.integrator} transcription's end node is "
                                "implicit (it needs the collocation schemes' stage accelerations: radau3, radau2, "
                                "gauss2, hermite_simpson)")
    path = ca.substitute(rows[2 * nq:], xb, end)
    xk, uk, xk1 = ca.SX.sym("x", lay.nx), ca.SX.sym("u", lay.nu), ca.SX.sym("x1", lay.nx)
    a = local_eps - 4 * nq                            # controls before eps in the local layout
    loc_of = ca.vertcat(xk[:2 * nq], xk1[:2 * nq], uk[:a], xk[2 * nq], uk[a:])
    gap = ca.vertcat(xk1[:2 * nq] - ca.substitute(end, loc, loc_of), xk1[2 * nq] - xk[2 * nq])
    return ca.Function("stage", [xk, uk, xk1], [ca.vertcat(gap, ca.substitute(path, loc, loc_of))])


def solve_fatrop(nlp: NLP, x0: np.ndarray, *, f=None, tol: float | None = None, max_iter: int | None = None,
                 mu_init: float | None = None, quiet: bool = True, lam_g0: np.ndarray | None = None,
                 lam_x0: np.ndarray | None = None, options: dict | None = None) -> SolveOutcome:
    """Solve ``nlp`` (objective ``f`` if given) with FATROP from ``x0`` (in the planner's w ordering;
    ``lam_g0`` and ``lam_x0``: IPOPT's multipliers in the planner's row and variable order, for a warm
    start)."""
    s = nlp.settings
    t0 = time.monotonic()
    lay = stage_layout(nlp)
    S = _stage_function(nlp, lay)
    N, nx, nu = lay.N, lay.nx, lay.nu
    nz = len(lay.z_to_w)
    Z = ca.MX.sym("z", nz)
    stride = nx + nu
    xi = (np.arange(N)[:, None] * stride + np.arange(nx)[None, :])            # x_k, k < N
    ui = (np.arange(N)[:, None] * stride + nx + np.arange(nu)[None, :])
    x1i = xi + stride                                                          # x_k+1
    Xk = ca.reshape(Z[xi.ravel().tolist()], nx, N)
    Uk = ca.reshape(Z[ui.ravel().tolist()], nu, N)
    Xk1 = ca.reshape(Z[x1i.ravel().tolist()], nx, N)
    g = ca.vec(S.map(N)(Xk, Uk, Xk1))
    W = Z[lay.w_to_z.tolist()]                                                  # w from z
    f = nlp.f if f is None else f
    F = ca.Function("f", [nlp.w], [f])(W)
    nk = nlp.n_interval_rows // N
    lo_path, hi_path = nlp.lbg[2 * lay.nq:nk], nlp.ubg[2 * lay.nq:nk]
    lbg = np.tile(np.r_[np.zeros(nx), lo_path], N)
    ubg = np.tile(np.r_[np.zeros(nx), hi_path], N)
    opts = {"structure_detection": "manual", "N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0],
            "ng": [lay.ng] * N + [0], "expand": True, "print_time": False, "error_on_fail": False,
            "fatrop": {"print_level": 0 if quiet else 10, "tol": tol or s.tol,
                       "constr_viol_tol": s.constr_viol_tol, "max_iter": max_iter or s.max_iter}}
    if mu_init is not None:
        opts["fatrop"]["mu_init"] = mu_init
    opts["fatrop"].update(options or {})
    solver = ca.nlpsol("gait_fatrop", "fatrop", {"x": Z, "f": F, "g": g}, opts)
    t_setup = time.monotonic() - t0
    z0 = np.asarray(x0, dtype=float)[lay.z_to_w]
    t1 = time.monotonic()
    args = {}
    if lam_g0 is not None:
        L = np.asarray(lam_g0)[:nlp.n_interval_rows].reshape(N, nk)
        args["lam_g0"] = np.hstack([L[:, :2 * lay.nq], np.zeros((N, 1)), L[:, 2 * lay.nq:]]).ravel()   # no eps gap row
    if lam_x0 is not None:
        lx = np.zeros(nz)
        lx[lay.w_to_z] = np.asarray(lam_x0)
        args["lam_x0"] = lx
    res = solver(x0=z0, lbx=nlp.lbw[lay.z_to_w], ubx=nlp.ubw[lay.z_to_w], lbg=lbg, ubg=ubg, **args)
    wall = time.monotonic() - t1
    st = solver.stats()
    z = np.array(res["x"]).ravel()
    success = bool(st.get("success", False))
    status = "Solve_Succeeded" if success else f"FATROP_failed ({st.get('return_status', 'unknown')})"
    return SolveOutcome(x=z[lay.w_to_z], status=status, success=success, iterations=int(st.get("iter_count", -1)),
                        wall=wall, interrupted=False, t_ipopt=wall, t_setup=t_setup,
                        stats={k: v for k, v in st.items() if isinstance(v, (int, float, str, bool))}, t_first=t1)
