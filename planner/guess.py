"""Initial guesses: the simple default, and interpolation of an earlier solution onto new nodes."""
from __future__ import annotations

import numpy as np

from planner.nlp import NLP


def default_guess(nlp: NLP) -> dict[str, np.ndarray]:
    """Base moving at constant speed from the initial pose, pose held, weight shared by the feet."""
    s, V = nlp.settings, nlp.vars
    lay = nlp.dyn.layout
    N, nc = s.nodes, len(nlp.dyn.contact_names)
    h_lo, h_hi = float(V.view(nlp.lbw, "h").min()), float(V.view(nlp.ubw, "h").max())
    h = 0.5 * (h_lo + h_hi)
    if s.period is not None:
        h = s.period / (N * s.hm)
    T = N * s.hm * h
    ix = lay.q_names.index("base_x")
    dist = s.distance * 1.02 if s.task == "reach" else s.speed * T
    q = np.tile(nlp.q_init, (N + 1, 1))
    q[:, ix] = np.linspace(0.0, dist, N + 1)
    qd = np.zeros_like(q)
    qd[:, ix] = dist / T
    if s.mode == "3d" and (s.goal is not None or s.heading is not None or s.turn_rate):
        iy, iw = lay.q_names.index("base_y"), lay.q_names.index("base_yaw")
        tt = np.linspace(0.0, T, N + 1)
        if s.turn_rate:          # along the arc of the turning cycle
            w, r = s.turn_rate, s.speed / s.turn_rate
            q[:, ix], q[:, iy], q[:, iw] = r * np.sin(w * tt), r * (1 - np.cos(w * tt)), w * tt
            qd[:, ix], qd[:, iy], qd[:, iw] = s.speed * np.cos(w * tt), s.speed * np.sin(w * tt), w
        else:                    # straight to the goal, turning evenly to the heading
            if s.goal is not None:
                q[:, ix], q[:, iy] = np.linspace(0.0, s.goal[0], N + 1), np.linspace(0.0, s.goal[1], N + 1)
                qd[:, ix], qd[:, iy] = s.goal[0] / T, s.goal[1] / T
            if s.heading is not None:
                q[:, iw], qd[:, iw] = np.linspace(0.0, s.heading, N + 1), s.heading / T
            qd[0, :] = 0.0
    if not s.terrain.is_flat:   # the base rides over the terrain at its start height
        iz = lay.q_names.index("base_z")
        hz = s.terrain.heights_np(q[:, ix], 0.0)
        q[:, iz] += hz - hz[0]
        qd[:, iz] = np.gradient(q[:, iz], np.linspace(0.0, T, N + 1))
    if s.task == "reach":
        qd[0, ix] = 0.0
    K = len(nlp.dirs)
    g = {name: np.zeros(shape) for name, (_, shape) in V.parts.items()}
    g["q"], g["qd"] = q, qd
    g["fn"][:] = 1.0 / max(nc, 1)
    g["gamma"][:] = abs(dist / T)
    g["beta"][:] = 0.0
    g["h"][:] = h
    g["eps"][:] = 0.1
    return fill_extra(g, nlp)


def fill_extra(values: dict[str, np.ndarray], nlp: NLP) -> dict[str, np.ndarray]:
    """Seed the transcription's extra variables (stage accelerations) from the nodes: each interval's
    constant acceleration (v_k+1 - v_k) / dt."""
    tr, N = nlp.transcription, len(values["h"])
    nq = nlp.dyn.layout.nq
    out = dict(values)
    acc_scale = 9.81 / nlp.scales.length
    dt = np.asarray(values["h"]) * nlp.settings.hm
    q, qd = values["q"], values["qd"]
    out["acc"] = np.stack([tr.extra_guess(q[k], qd[k], q[k + 1], qd[k + 1], dt[k], acc_scale) for k in range(N)]) \
        if tr.n_extra(nq) else np.zeros((N, 0))
    return out


def resample(values: dict[str, np.ndarray], n_new: int, qd_scale: float = 1.0) -> dict[str, np.ndarray]:
    """Interpolate a solution's variables onto ``n_new`` intervals over the same normalised time.

    Node variables (q, qd) are interpolated linearly in time; interval variables (u, fn, beta, gamma)
    are held piecewise constant; the step scale h is kept. ``qd_scale`` multiplies the rates: the old
    duration over the new one, when the new nodes span a different time.
    """
    h_old = values["h"]
    t_old = np.concatenate([[0.0], np.cumsum(h_old)])
    t_old /= t_old[-1]
    n_old = len(h_old)
    # new intervals follow the old step-scale profile
    centers = (np.arange(n_new) + 0.5) / n_new
    idx_c = np.clip(np.searchsorted(t_old, centers) - 1, 0, n_old - 1)
    h_new = h_old[idx_c]
    t_new = np.concatenate([[0.0], np.cumsum(h_new)])
    t_new /= t_new[-1]
    out = {}
    for name in ("q", "qd"):
        a = values[name]
        out[name] = np.stack([np.interp(t_new, t_old, a[:, i]) for i in range(a.shape[1])], axis=1)
    out["qd"] = out["qd"] * qd_scale
    mid_new = 0.5 * (t_new[:-1] + t_new[1:])
    idx = np.clip(np.searchsorted(t_old, mid_new) - 1, 0, n_old - 1)
    for name in ("u", "fn", "beta", "gamma"):
        out[name] = values[name][idx].copy()
    out["h"] = h_new.copy()
    out["eps"] = values["eps"].copy()
    return out


def settle_contacts(values: dict[str, np.ndarray], nlp: NLP) -> dict[str, np.ndarray]:
    """Make interpolated interval variables agree with the interpolated nodes (a coarse-to-fine seed).

    Interpolation keeps a coarse step's stance force on fine steps whose foot is already in the air
    and keeps a slack that no longer covers the slip, so the seed violates complementarity by tens of
    body-weight metres. Here: no force on a contact that ends its step (with ``contact_at_start``,
    or starts it) more than 2% of the characteristic length above the ground, the sliding slack set
    to the slip speed over each step, and eps raised to the largest remaining complementarity
    product (capped at its bound of 1), so the seed is feasible in every complementarity row that eps
    can cover. Halves the fine stage's iterations on the Finger Runner (bench/NOTES.md).
    """
    s, dyn = nlp.settings, nlp.dyn
    nc = len(dyn.contact_names)
    if nc == 0:
        return fill_extra(values, nlp)
    out = {k: v.copy() for k, v in values.items()}
    N = len(out["h"])
    P = np.stack([np.array(dyn.contact_pos(out["q"][k])) for k in range(N + 1)])   # N+1 x 3 x nc
    dt = out["h"] * s.hm
    vt = (P[1:, :2, :] - P[:-1, :2, :]) / dt[:, None, None]                         # N x 2 x nc
    if s.mode == "sagittal":
        vt[:, 1, :] = 0.0
    gap = P[:, 2, :]                                                                # N+1 x nc
    if not s.terrain.is_flat:   # height above the terrain, slip in its tangent plane
        gap = np.stack([s.terrain.gap(P[k]) for k in range(N + 1)])
        vel = (P[1:] - P[:-1]) / dt[:, None, None]                                  # N x 3 x nc
        _, t1, t2 = s.terrain.frame(P[1:, 0, :], P[1:, 1, :], s.mode)
        vt = np.stack([np.sum(vel * np.stack(t1, axis=1), axis=1),
                       np.sum(vel * np.stack(t2, axis=1), axis=1) if s.mode == "3d" else 0 * vel[:, 0]], axis=1)
    z = gap[1:]                                                                     # N x nc, step ends
    z0 = gap[:-1] if s.contact_at_start else None   # force also needs the ground at the step's first node
    air = (z if z0 is None else np.maximum(z, z0)) > 0.02 * nlp.scales.length
    out["fn"][air] = 0.0
    out["beta"][air] = 0.0
    along = np.einsum("de,kec->kcd", nlp.dirs, vt)                                  # N x nc x K
    out["gamma"] = np.clip(np.max(-along, axis=2), 0.0, None)
    cone = s.mu * out["fn"] - out["beta"].sum(axis=2)
    slide = out["gamma"][:, :, None] + along
    f = s.hover_load(out["fn"], out["beta"].sum(axis=2))         # as contact_rows
    worst = max(float(np.max(np.maximum(z, 0) * f)), float(np.max(cone * out["gamma"])),
                float(np.max(np.maximum(z0, 0) * f)) if z0 is not None else 0.0,
                float(np.max(out["beta"] * slide)), float(out["eps"][0]),
                float(np.max(out["fn"] * out["gamma"])) if s.no_slide else 0.0,
                float(np.max(cone * out["gamma"] + np.sum(out["beta"] * slide, axis=2)))
                if (s.mode == "3d" and s.slip_rows == "dissipation") else 0.0)   # the summed row
    out["eps"] = np.array([min(worst, 1.0)])
    return fill_extra(out, nlp)


def gait_guess(nlp: NLP, m) -> dict[str, np.ndarray]:
    """The default guess plus a leg swing: each leg's chain of joints oscillates at a stride frequency
    of ``seed_stride`` sqrt(g / L) (default 0.3), ``seed_amplitude`` x 0.35 rad at its first joint and x
    0.25 rad below; legs alternate along each side from front to back and the sides are half a period
    apart (bipeds alternate, quadrupeds trot, hexapods tripod). Joints whose axis points along -y swing
    with the opposite sign, so mirrored legs move alike. Starts from rest in a reach task."""
    g = default_guess(nlp)
    s, lay, dyn = nlp.settings, nlp.dyn.layout, nlp.dyn
    N = s.nodes
    t = np.concatenate([[0.0], np.cumsum(g["h"] * s.hm)])
    omega = 2 * np.pi * s.seed_stride * np.sqrt(9.81 / nlp.scales.length)
    if s.task == "cycle" and s.symmetric and t[-1] > 0:
        # the two sides half a period apart mirror each other after half the cycle only with an odd
        # number of strides in it: the nearest
        strides = max(1, 2 * int(round((omega * t[-1] / (2 * np.pi) - 1) / 2)) + 1)
        omega = 2 * np.pi * strides / t[-1]
    ramp = np.clip(t / 0.3, 0.0, 1.0) if s.task == "reach" else np.ones_like(t)
    dramp = np.where((t < 0.3) & (s.task == "reach"), 1 / 0.3, 0.0)
    P0 = np.array(dyn.contact_pos(nlp.q_init))
    joint_of_child = {j.child: j for j in m.joints}
    axes = m.joint_axes_world()
    lb, ub = nlp.vars.view(nlp.lbw, "q")[1], nlp.vars.view(nlp.ubw, "q")[1]
    # legs = contacts grouped by the chain of joints that carries them (a foot with heel and toe
    # contacts is one leg)
    legs: dict[tuple, list[int]] = {}
    for c, contact in enumerate(m.contacts):
        chain, body = [], contact.body
        while body in joint_of_child:
            j = joint_of_child[body]
            if j.name in lay.joint_names:
                chain.append(j.name)
            body = j.parent
        if chain:
            legs.setdefault(tuple(reversed(chain)), []).append(c)   # proximal first
    # phases: legs alternate along each side from front to back, and the two sides are half a period
    # apart (biped: alternate; quadruped: trot; hexapod: tripod); legs within 5% L in x share a rank
    tol = 0.05 * nlp.scales.length
    phase_of = {}
    for side in (False, True):
        members = sorted((k for k, cs in legs.items() if (P0[1, cs].mean() < -tol) == side),
                         key=lambda k: -P0[0, legs[k]].mean())
        rank, last_x = 0, None
        for k in members:
            x = P0[0, legs[k]].mean()
            if last_x is not None and last_x - x > tol:
                rank += 1
            last_x = x
            phase_of[k] = np.pi * ((int(side) + rank) % 2)
    for chain, phase in phase_of.items():
        for depth, name in enumerate(chain):
            i = lay.n_base + lay.joint_names.index(name)
            # a joint whose axis points along -y (a mirrored leg) swings the other way for the same angle
            sign = -1.0 if axes[name][1] < -0.5 else 1.0
            amp = sign * s.seed_amplitude * (0.35 if depth == 0 else 0.25)
            ph = phase + (0.0 if depth == 0 else np.pi / 2)
            wave = amp * np.sin(omega * t + ph)
            dwave = amp * omega * np.cos(omega * t + ph)
            q = nlp.q_init[i] + ramp * wave
            g["q"][:, i] = np.clip(q, lb[i] + 1e-3, ub[i] - 1e-3)
            g["qd"][:, i] = ramp * dwave + dramp * wave
    if s.task == "reach":
        g["qd"][0, :] = 0.0
    return fill_extra(g, nlp)
