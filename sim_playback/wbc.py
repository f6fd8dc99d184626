"""A contact-aware tracking controller for replays: one small QP per control step (``control = "wbc"``).

The plan's feedback law (gains.npz) is a linear law of the state alone: it cannot see that a foot the
plan loads has not touched down yet, and then pushes with a stance torque on a leg in the air (the
failure bench/NOTES.md follows on the Canine's and the random creatures' replays). This controller
measures which contact points touch the ground (as a foot switch would) and, at every control step
(at most ``RATE`` Hz), chooses accelerations a, joint torques tau and contact forces f by

    min  sum_i w_i (a_i - a_i*)^2                                   every coordinate tracks the plan
         + w_c sum_stance |J_c a + dJ_c v + k_c v_c|^2              a support neither slides nor lifts
         + w_p sum_other  |J_c a + dJ_c v - a_c*|^2                 any other contact point follows its
                                                                    planned path in the world
         + w_f |f - f^plan|^2 / (m g)^2 + w_t |(tau - tau^plan) / tau^max|^2
    s.t. M(q) a + b(q, v) = S^T tau + sum_c J_c^T f_c               the rigid-body dynamics
         f_c in a friction pyramid on the ground's normal (in 3d inside the cone), 0 <= n.f_c <= F_max
         n.(J_c a + dJ_c v) >= -k_c min(0, n.v_c)                   a touching contact the plan has in
                                                                    the air does not sink (pulled to f 0)
         f_c = 0 where nothing touches;  |tau_j| <= tau_j^max

A *stance* contact touches and the plan loads it (at this step or a neighbour); a contact the plan
loads that has not touched yet reaches ``SEEK_DEPTH`` L below the surface for the ground, and counts
on no force until it does. Tracking accelerations a* = a^plan + kp (q^plan - q) + kd (v^plan - v)
(critically damped, ``BASE_W`` and ``JOINT_W`` sqrt(g / L) rad/s; the contact paths ``FOOT_W``), the
plan's state linear between nodes, its acceleration the slope of its rates over the step; while
nothing touches, the base's weight drops to ``FLIGHT_BASE`` (its motion is then the momentum's, and
the joints track). M, b and the contact Jacobians come from a MuJoCo model of the character at its
*nominal* masses (a replay with model error does not tell the controller), the QP from DAQP
(CasADi's ``conic``).

This is a simulation controller: it needs joint torques and foot contact sensing. A position-servo
prototype (hw_export) plays the plan's joint schedule instead. Weights and frequencies were chosen on
20 random creatures' plans (bench/NOTES.md, fifteenth session).
"""
from __future__ import annotations

import math

import numpy as np

from planner.dynamics import GRAVITY
from planner.trajectory import Trajectory
from sim_playback.control import _Law, full_mass_matrix, interval

LOADED_BW = 0.02        # a contact the plan's step (or a neighbour) loads above this counts as a support
BASE_W = 3.0            # natural frequency of the base's tracking, in sqrt(g / L)
JOINT_W = 10.0          # ... and of the joints'
BASE_WEIGHT = 100.0     # cost weight of a base coordinate's acceleration error (joints: 1)
CONTACT_WEIGHT = 100.0  # cost weight of a support's acceleration (it should neither slide nor lift)
FORCE_WEIGHT = 0.1      # pull towards the planned force (supports)
FREE_FORCE_WEIGHT = 10.0   # pull towards no force (touching contacts the plan has in the air)
CONTACT_RATE = 20.0     # a support's velocity decays at this rate, in sqrt(g / L)
FLIGHT_BASE = 1e-4      # the base's weight, relative, while nothing touches the ground
ROWS = 6                # QP rows per contact
FOOT_WEIGHT = 10.0      # cost weight of a contact point's path (in L) while it is not a support
FOOT_W = 10.0           # natural frequency of that path's tracking, in sqrt(g / L)
SEEK_DEPTH = 0.02       # a planned support not yet down reaches this far (in L) below the surface
TORQUE_WEIGHT = 0.01    # pull towards the planned torque
FORCE_MAX_BW = 6.0      # at most this normal force per contact, body weights
MU_SHARE = 0.9          # the controller uses this share of the replay's friction coefficient (verify: the
                        # plan's unless --mu; a friction perturbation is not told)
QP_SOLVER = "daqp"      # CasADi's conic plugin: a dual active-set solver for small dense QPs
RATE = 1000.0           # Hz, at most this many QPs per simulated second (torques held between)


class ContactQP(_Law):
    """The ``wbc`` law of a replay (see the module docstring): ``apply(data)`` writes the torques."""

    name = "wbc"

    def __init__(self, traj: Trajectory, plant, nominal, mu: float, length: float, *,
                 effort_scale: float = 1.0, torque_scale: float = 1.0, clip: bool = True):
        import casadi as ca
        import mujoco

        super().__init__(traj, plant.qpos_idx, plant.dof_idx)
        self._mj = mujoco
        nb = traj.n_base
        self.model = nominal.model
        self.data = mujoco.MjData(self.model)
        self.nv = nv = self.model.nv
        self.cols = np.array([c for c in range(len(traj.q_names)) if plant.dof_idx[c] >= 0], dtype=int)
        self.q_adr, self.v_adr = plant.qpos_idx[self.cols], plant.dof_idx[self.cols]
        self.spheres = np.asarray(plant.sphere_ids, dtype=int)
        self.sphere_of = {int(g): i for i, g in enumerate(self.spheres)}
        self.ground = plant.ground_ids or frozenset((plant.floor_id,))
        self.nc = nc = len(self.spheres)
        self.na = na = len(self.jcols)
        self.mg = traj.mass * GRAVITY
        self.L = length
        # the pyramid's faces: in 3d its corners reach sqrt(2) x a face's coefficient, so the faces
        # take mu / sqrt(2) to stay inside the (elliptic) cone
        self.mu = MU_SHARE * mu / (math.sqrt(2.0) if traj.mode == "3d" else 1.0)
        self.terrain = traj.terrain_model()
        w0 = math.sqrt(GRAVITY / length)
        is_base = self.cols < nb
        wn = np.where(is_base, BASE_W, JOINT_W) * w0
        self.kp, self.kd = wn ** 2, 2.0 * wn
        # cost weights per coordinate: translations in units of L, angles in rad
        trans = np.array([traj.q_names[c] in ("base_x", "base_y", "base_z") for c in self.cols])
        self.w_acc = np.where(is_base, BASE_WEIGHT, 1.0) / np.where(trans, length, 1.0) ** 2
        eff = traj.joint_effort_max[self.jcols - nb]
        ok = np.isfinite(eff) & (eff > 0)
        self.t_scale = np.where(ok, eff, self.mg * length)
        # a passive joint (effort 0): its torque variable is left out of the dynamics rows (its column of
        # S is zero), unbounded, and never applied; bounded at 0 instead it made DAQP fail most solves
        self.passive = traj.joint_passive[self.jcols - nb]
        self.t_max = np.where(ok & clip, eff * effort_scale, 1e9)
        self.t_out = np.where(self.passive, 0.0, self.t_max)     # what is applied: passive joints get 0
        self.tau_plan = traj.tau[:, self.jcols - nb] * torque_scale
        self.f_plan = np.asarray(traj.contact_force, dtype=float)          # (N, nc, 3) N
        from planner.loads import normal_forces

        fn = normal_forces(traj) / self.mg if nc else np.zeros((traj.n_intervals, 0))
        loaded = fn > LOADED_BW
        self.support = loaded.copy()                                        # the step or a neighbour loads it
        self.support[1:] |= loaded[:-1]
        self.support[:-1] |= loaded[1:]
        self.acc_plan = np.diff(traj.qd, axis=0) / np.diff(traj.t)[:, None]  # (N, nq)
        self.cpos = np.asarray(traj.contact_pos, dtype=float)                # (N+1, nc, 3) planned points
        self.cvel = np.diff(self.cpos, axis=0) / np.diff(traj.t)[:, None, None]
        self.kp_foot, self.kd_foot = (FOOT_W * w0) ** 2, 2.0 * FOOT_W * w0
        # the QP: x = [a (nv), tau (na), f (3 nc)]; rows: dynamics (nv), then per contact its normal
        # force, four pyramid faces and its normal acceleration
        self.n = n = nv + na + 3 * nc
        self.m = m = nv + ROWS * nc
        self.k_contact = CONTACT_RATE * w0
        self._S = np.zeros((nv, na))
        for i, d in enumerate(self.jv_adr):
            self._S[d, i] = 0.0 if self.passive[i] else 1.0
        self._v_of_col = plant.dof_idx[self.cols]
        self._base_dofs = self._v_of_col[is_base]
        self.qp = ca.conic("wbc", QP_SOLVER, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
                           {"print_time": False, "error_on_fail": False})
        self._jac = np.zeros((3, nv))
        self._jacd = np.zeros((3, nv))
        self._M = np.zeros((nv, nv))
        self._dt_law = 1.0 / RATE
        self.reset()
        self._u = np.zeros(na)
        self.failures = 0                             # QPs that failed (the planned torque was used)
        self.last = None

    # ---- the control step --------------------------------------------------------------------------
    def reset(self) -> None:
        """A new replay (or local replay) starts: solve at the next call."""
        self._next = -math.inf
        self._last = -math.inf

    def touching(self, data) -> np.ndarray:
        """(nc,) bool: contact spheres the plant's ground presses now (a foot switch)."""
        return self._touch(data)[0]

    def _touch(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(touching (nc,), the ground's normal at each touching sphere (nc, 3), from the plant's
        deepest contact of it, pointing out of the ground)."""
        out = np.zeros(self.nc, dtype=bool)
        nrm = np.zeros((self.nc, 3))
        depth = np.full(self.nc, np.inf)
        for i in range(data.ncon):
            con = data.contact[i]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g1 in self.ground and g2 in self.sphere_of:
                c, sign = self.sphere_of[g2], 1.0        # MuJoCo's normal points from geom1 to geom2
            elif g2 in self.ground and g1 in self.sphere_of:
                c, sign = self.sphere_of[g1], -1.0
            else:
                continue
            out[c] = True
            if con.dist < depth[c]:
                depth[c] = con.dist
                nrm[c] = sign * np.asarray(con.frame[:3], dtype=float)
        return out, nrm

    def apply(self, data) -> None:
        t = float(data.time)
        if t >= self._next or t < self._last:        # a QP every 1 / RATE s (and at a restart)
            step = t - self._last if self._last < t < self._last + self._dt_law else 0.0
            self._u = self.solve(data)
            self._next = t + self._dt_law - 0.5 * step  # a whole number of physics steps, ~1 / RATE
        self._last = t
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[self.jv_adr] = self._u

    def solve(self, data) -> np.ndarray:
        """Joint torques (na,) N m for the plant's state in ``data`` at ``data.time``."""
        mj, traj = self._mj, self.traj
        k, s = interval(traj, float(data.time))
        c = self.cols
        q_ref = traj.q[k, c] + s * (traj.q[k + 1, c] - traj.q[k, c])
        v_ref = traj.qd[k, c] + s * (traj.qd[k + 1, c] - traj.qd[k, c])
        q, v = data.qpos[self.q_adr], data.qvel[self.v_adr]
        w = np.zeros(self.nv)
        w[self._v_of_col] = self.w_acc
        # the nominal model at the plant's state
        d = self.data
        d.qpos[:] = data.qpos
        d.qvel[:] = data.qvel
        mj.mj_forward(self.model, d)
        full_mass_matrix(mj, self.model, d, self._M)
        bias = d.qfrc_bias - d.qfrc_passive
        P = d.geom_xpos[self.spheres]
        Js, drifts = [], []
        for i, geom in enumerate(self.spheres):
            body = int(self.model.geom_bodyid[geom])
            mj.mj_jac(self.model, d, self._jac, None, P[i], body)
            mj.mj_jacDot(self.model, d, self._jacd, None, P[i], body)
            Js.append(self._jac.copy())
            drifts.append(self._jacd @ d.qvel)
        f_ref, u_ref = self.f_plan[k], self.tau_plan[k]
        a_star = np.zeros(self.nv)
        a_star[self._v_of_col] = self.acc_plan[k, c] + self.kp * (q_ref - q) + self.kd * (v_ref - v)
        nv, na, nc = self.nv, self.na, self.nc
        n, m = self.n, self.m
        H = np.zeros((n, n))
        g = np.zeros(n)
        touch, touch_n = self._touch(data)
        if not touch.any():             # in the air the base's motion is the momentum's: let the joints track
            w[self._base_dofs] *= FLIGHT_BASE
        H[:nv, :nv] += np.diag(w)
        g[:nv] -= w * a_star
        ia, it = slice(0, nv), slice(nv, nv + na)
        H[it, it] += np.diag(TORQUE_WEIGHT / self.t_scale ** 2)
        g[it] -= TORQUE_WEIGHT * u_ref / self.t_scale ** 2
        A = np.zeros((m, n))
        lba, uba = np.zeros(m), np.zeros(m)
        A[:nv, ia] = self._M
        A[:nv, it] = -self._S
        lba[:nv] = uba[:nv] = -bias
        lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
        lbx[it], ubx[it] = -self.t_max, self.t_max
        if nc:
            normals, t1s, t2s = (np.stack(x, axis=-1).reshape(nc, 3) for x in
                                 self.terrain.frame(P[:, 0], P[:, 1], traj.mode)) if not self.terrain.is_flat else \
                tuple(np.tile(v, (nc, 1)) for v in ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
        wc = CONTACT_WEIGHT / self.L ** 2
        wfoot = FOOT_WEIGHT / self.L ** 2
        a_ff = np.zeros(nv)
        a_ff[self._v_of_col] = self.acc_plan[k, c]
        for i, geom in enumerate(self.spheres):
            jf = slice(nv + na + 3 * i, nv + na + 3 * i + 3)
            r0 = nv + ROWS * i
            lba[r0:r0 + ROWS], uba[r0:r0 + ROWS] = -np.inf, np.inf
            J, drift = Js[i], drifts[i]
            vc = J @ d.qvel
            nrm, t1, t2 = normals[i], t1s[i], t2s[i]
            if touch[i] and np.linalg.norm(touch_n[i]) > 0.5:
                # touching: the plant's own normal (a box's tread or edge, not the plan's rounded one)
                nrm = touch_n[i] / np.linalg.norm(touch_n[i])
                if traj.mode != "3d":
                    nrm = np.array([nrm[0], 0.0, nrm[2]]) / max(1e-12, math.hypot(nrm[0], nrm[2]))
                t1 = np.array([1.0, 0.0, 0.0]) - nrm[0] * nrm
                if np.linalg.norm(t1) < 0.1:            # a wall facing along x: its tangent is up
                    t1 = np.array([0.0, 0.0, 1.0]) - nrm[2] * nrm
                t1 /= np.linalg.norm(t1)
                t2 = np.cross(nrm, t1)
            stance = bool(touch[i] and self.support[k, i])
            if not stance:
                # the point follows its planned path in the world (where the plan puts a foot down,
                # it is put down even when the body is off the plan); a support that has not touched
                # yet reaches a little below the surface for the ground
                p_ref = self.cpos[k, i] + s * (self.cpos[k + 1, i] - self.cpos[k, i])
                if self.support[k, i]:
                    p_ref = p_ref - SEEK_DEPTH * self.L * nrm
                v_ref_c = self.cvel[k, i]
                a_c = J @ a_ff + drift + self.kp_foot * (p_ref - P[i]) + self.kd_foot * (v_ref_c - vc)
                H[ia, ia] += wfoot * J.T @ J
                g[ia] += wfoot * J.T @ (drift - a_c)
            if not touch[i]:
                lbx[jf] = ubx[jf] = 0.0
                continue
            A[:nv, jf] = -J.T
            A[r0, jf] = nrm
            lba[r0], uba[r0] = 0.0, FORCE_MAX_BW * self.mg
            for j, tv in enumerate((t1, -t1, t2, -t2)):
                A[r0 + 1 + j, jf] = tv - self.mu * nrm
                uba[r0 + 1 + j] = 0.0
            if traj.mode != "3d":                       # the plane: no force across it
                lbx[jf.start + 1] = ubx[jf.start + 1] = 0.0
            if stance:
                # a support neither slides nor sinks nor lifts: its acceleration cancels its velocity
                r = drift + self.k_contact * vc
                H[ia, ia] += wc * J.T @ J
                g[ia] += wc * J.T @ r
                H[jf, jf] += np.eye(3) * FORCE_WEIGHT / self.mg ** 2
                g[jf] -= FORCE_WEIGHT * f_ref[i] / self.mg ** 2
            else:
                # a contact the plan has in the air but the ground touches: it may push (the ground
                # will), it may not accelerate into the ground, and the plan wants no force on it
                A[r0 + 5, ia] = nrm @ J
                lba[r0 + 5] = -float(nrm @ drift) - self.k_contact * min(0.0, float(nrm @ vc))
                H[jf, jf] += np.eye(3) * FREE_FORCE_WEIGHT / self.mg ** 2
        H[:nv, :nv] += 1e-8 * np.eye(nv)
        H[nv + na:, nv + na:] += 1e-10 * np.eye(3 * nc) / self.mg ** 2
        sol = self.qp(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        stats = self.qp.stats()
        x = np.array(sol["x"]).ravel()
        if not stats.get("success", True) or not np.all(np.isfinite(x)):
            self.failures += 1
            self.last = None
            return np.clip(self.tau_plan[k], -self.t_out, self.t_out)
        self.last = (x[ia], x[it], x[nv + na:].reshape(nc, 3))     # a, tau, f of this step's QP
        return np.clip(x[it], -self.t_out, self.t_out)

    # ---- what the replay asks of every law ----------------------------------------------------------
    def dof_gains(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """(P, D) (1, nv, nv): the tracking's stiffness and damping in torque terms, M kp and M kd at the
        plan's first node (for the replay's stable step)."""
        d = self.data
        act = self.q_adr
        d.qpos[act] = self.traj.q[0, self.cols]
        self._mj.mj_forward(self.model, d)
        M = full_mass_matrix(self._mj, self.model, d, np.zeros((self.nv, self.nv)))
        kp, kd = np.zeros(nv), np.zeros(nv)
        kp[self._v_of_col], kd[self._v_of_col] = self.kp, self.kd
        return (M * kp[None, :])[None], (M * kd[None, :])[None]

    def describe(self) -> str:
        failed = f", {self.failures} QPs failed (planned torques used there)" if self.failures else ""
        return (f"contact-aware QP tracking (DAQP at {RATE:g} Hz), base {BASE_W:g} and joints {JOINT_W:g} "
                f"sqrt(g/L) rad/s, supports: touching contacts the plan loads{failed}")
