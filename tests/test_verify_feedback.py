"""verify with the plan's feedback law (gains.npz) and with model error (--perturb), in real MuJoCo.

One small converged Finger Runner plan per module (as tests/test_sim_playback.py). Its feedback laws
are built here from the Gains contract alone: the joint PD written as a K, scaled or zeroed versions of
it, and random ones; the planner's own LQR is not needed.
"""
from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitforge import cli, exitcodes
from planner.gains import Gains
from planner.trajectory import Trajectory, load_report
from sim_playback.errors import ControlModeError, GainsMismatchError
from urdf_io import load_character

pytestmark = pytest.mark.mujoco
mujoco = pytest.importorskip("mujoco")

from sim_playback.control import FeedbackLaw  # noqa: E402
from sim_playback.replay import (PERTURBATIONS, Perturbation, ReplaySettings, build_model,  # noqa: E402
                                 length_scale, make_law, replay, replay_local, verify)


@pytest.fixture(scope="module")
def case(plan_dir):
    path = plan_dir / "trajectory.npz"
    traj = Trajectory.load(path)
    report = load_report(path)
    return traj, load_character(traj.character), length_scale(traj, report), report


def pd_gains(traj: Trajectory, kp: float, kd: float, rng=None) -> Gains:
    """The joint PD as a feedback law: K = [-Kp on joint positions, -Kd on joint rates], u_ref the plan's
    torques, x_ref the plan's state; state and joint order shuffled by ``rng`` (names carry the meaning)."""
    nb = traj.n_base
    act = [i for i in range(len(traj.tau_names)) if traj.joint_active[i]]
    u_names = [traj.tau_names[i] for i in act]
    x_names = list(traj.q_names) + [n + ".vel" for n in traj.q_names]
    x_ref = np.concatenate([traj.q, traj.qd], axis=1)
    xo, uo = np.arange(len(x_names)), np.arange(len(u_names))
    if rng is not None:
        xo, uo = rng.permutation(xo), rng.permutation(uo)
    x_names, x_ref = [x_names[i] for i in xo], x_ref[:, xo]
    u_names = [u_names[i] for i in uo]
    K = np.zeros((traj.n_intervals, len(u_names), len(x_names)))
    for i, n in enumerate(u_names):
        K[:, i, x_names.index(n)] = -kp
        K[:, i, x_names.index(n + ".vel")] = -kd
    cols = [act[i] for i in uo]
    return Gains(traj.t.copy(), tuple(x_names), x_ref, tuple(u_names), traj.tau[:, cols].copy(), K,
                 traj.joint_effort_max[cols].copy()).validate()


@pytest.fixture(scope="module")
def pd_law(case, tmp_path_factory) -> tuple[Gains, Path]:
    """The PD law, through a gains.npz file and back."""
    traj, _, L, _ = case
    kp, kd = ReplaySettings().gains(traj.mass, L)
    path = tmp_path_factory.mktemp("gains") / "gains.npz"
    pd_gains(traj, kp, kd, np.random.default_rng(1)).save(path)
    return Gains.load(path), path


def test_a_law_that_is_the_joint_pd_replays_as_pd_mode(case, pd_law):
    traj, morph, L, _ = case
    gains, _ = pd_law
    a = replay(traj, morph, ReplaySettings(control="pd"), length=L)
    b = replay(traj, morph, ReplaySettings(), length=L, gains=gains)        # feedback is the default
    assert (a.control, b.control) == ("pd", "feedback")
    assert a.settings.dt == b.settings.dt
    assert np.abs(a.base_pos - b.base_pos).max() < 1e-9
    assert np.abs(a.torque - b.torque).max() < 1e-6 and np.abs(a.torque).max() > 1.0
    la = replay_local(traj, morph, ReplaySettings(control="pd"), length=L)
    lb = replay_local(traj, morph, ReplaySettings(), length=L, gains=gains)
    assert lb.control == "feedback" and np.allclose(la.base_error, lb.base_error, atol=1e-9)


def test_the_law_interpolates_its_reference_and_saturates(case, pd_law):
    """The torque written to MuJoCo is u_ref[k] + K[k] (x - x_ref(t)), x_ref linear within the
    interval, x read from qpos/qvel by name, clipped at u_max (scaled by a torque-limit perturbation)."""
    traj, morph, L, _ = case
    g0, _ = pd_law
    rng = np.random.default_rng(2)
    K = rng.normal(0.0, 3.0, g0.K.shape)
    u_max = np.full(len(g0.u_names), 1.5)
    gains = replace(g0, K=K, u_max=u_max)
    mm = build_model(morph, traj, ReplaySettings(), L)
    data = mujoco.MjData(mm.model)
    law = make_law(traj, mm, ReplaySettings(), L, gains)
    assert isinstance(law, FeedbackLaw)
    k, s = 7, 0.3
    t = traj.t[k] + s * (traj.t[k + 1] - traj.t[k])
    col = {n: i for i, n in enumerate(traj.q_names)}
    x_ref = g0.x_ref[k] + s * (g0.x_ref[k + 1] - g0.x_ref[k])

    def torque(dx):
        x = x_ref + dx
        for j, n in enumerate(g0.x_names):
            c = col[n.removesuffix(".vel")]
            if mm.qpos_idx[c] < 0:
                continue
            if n.endswith(".vel"):
                data.qvel[mm.dof_idx[c]] = x[j]
            else:
                data.qpos[mm.qpos_idx[c]] = x[j]
        data.time = t
        law.apply(data)
        jv = [mm.dof_idx[col[n]] for n in g0.u_names]
        return data.qfrc_applied[jv].copy()

    # on the interpolated reference the law gives the feed-forward of interval k (clipped)
    assert np.allclose(torque(np.zeros(len(x_ref))), np.clip(g0.u_ref[k], -u_max, u_max), atol=1e-9)
    dx = rng.normal(0.0, 0.05, len(x_ref))
    want = np.clip(g0.u_ref[k] + K[k] @ dx, -u_max, u_max)
    got = torque(dx)
    assert np.allclose(got, want, atol=1e-9) and np.any(np.abs(want) == 1.5)
    # a whole replay never exceeds the (perturbed) saturation, and reaches it
    for scale in (1.0, 0.9):
        p = Perturbation("limits", effort_scale=scale)
        rep = replay(traj, morph, ReplaySettings(perturbation=p), length=L, gains=replace(g0, u_max=u_max))
        peak = np.abs(rep.torque).max()
        assert peak <= 1.5 * scale + 1e-12 and peak >= 1.5 * scale - 1e-9


def test_a_zeroed_law_changes_the_replay_and_is_open_loop(case, pd_law):
    traj, morph, L, _ = case
    gains, _ = pd_law
    fb = replay(traj, morph, ReplaySettings(), length=L, gains=gains)
    zero = replay(traj, morph, ReplaySettings(), length=L, gains=gains.scaled(0.0))
    ol = replay(traj, morph, ReplaySettings(control="open-loop"), length=L)
    assert np.abs(fb.base_pos - zero.base_pos).max() > 5e-3
    assert np.abs(fb.joint_error).max() < 0.5 * np.abs(zero.joint_error).max()
    assert np.abs(zero.base_pos - ol.base_pos).max() < 1e-9
    flipped = replay(traj, morph, ReplaySettings(), length=L, gains=gains.scaled(-1.0))   # positive feedback
    assert np.abs(flipped.joint_error).max() > 2 * np.abs(fb.joint_error).max()


def test_a_stiff_law_shortens_the_step_and_stays_stable(case, monkeypatch):
    """Twenty times the PD: unstable at the default 0.5 ms (MuJoCo steps applied forces explicitly), fine
    at the step the law's gains ask for. (Ten times sat at the edge: it blew up on the first round's
    plans, not on today's.)"""
    import sim_playback.replay as rp

    traj, morph, L, _ = case
    kp, kd = ReplaySettings().gains(traj.mass, L)
    stiff = pd_gains(traj, 20 * kp, 20 * kd)
    s = ReplaySettings(clip_effort=False)
    rep = replay(traj, morph, s, length=L, gains=stiff)
    soft = replay(traj, morph, s, length=L, gains=pd_gains(traj, kp, kd))
    assert rep.settings.dt < 2.5e-4 and soft.settings.dt == s.dt
    # twenty times the gains track better on the whole (the worst instant is a touch-down either way)
    assert not rep.fell and np.abs(rep.joint_error).mean() < 0.7 * np.abs(soft.joint_error).mean(), (
        np.abs(rep.joint_error).mean(), np.abs(soft.joint_error).mean())
    monkeypatch.setattr(rp, "stable_dt", lambda mujoco, model, qpos, law, dt: dt)
    forced = replay(traj, morph, s, length=L, gains=stiff)
    assert forced.fell or forced.max_joint_error > 5 * rep.max_joint_error


def test_each_perturbation_changes_the_model_or_the_run(case):
    traj, morph, L, _ = case
    base = build_model(morph, traj, ReplaySettings(mu=5.0), L).model
    for p in PERTURBATIONS:
        if p.mass_scale != 1.0:
            m = build_model(morph, traj, ReplaySettings(mu=5.0, perturbation=p), L).model
            assert m.body_mass.sum() == pytest.approx(p.mass_scale * morph.total_mass, rel=1e-9)
            assert np.allclose(m.body_inertia, p.mass_scale * base.body_inertia, rtol=1e-9)
        if p.friction_scale != 1.0:
            mm = build_model(morph, traj, ReplaySettings(mu=5.0, perturbation=p), L)
            fr = mm.model.geom_friction[[mm.floor_id, *mm.sphere_ids], 0]
            assert np.allclose(fr, 0.8 * 5.0)
    eff = traj.joint_effort_max[traj.joint_active]
    assert np.all(np.isfinite(eff))
    weak = replay(traj, morph, ReplaySettings(perturbation=PERTURBATIONS[3], torque_scale=3.0), length=L)
    assert np.all(np.abs(weak.torque[:, traj.joint_active]) <= 0.9 * eff + 1e-12)
    assert np.any(np.abs(weak.torque[:, traj.joint_active]) >= 0.9 * eff - 1e-9)
    push = PERTURBATIONS[4]
    a = replay(traj, morph, ReplaySettings(), length=L)
    b = replay(traj, morph, ReplaySettings(perturbation=push), length=L)
    J = push.push_bw * traj.mass * 9.80665 * push.push_s
    assert b.push_impulse[0] == pytest.approx(J, rel=0.02) and abs(b.push_impulse[1:]).max() == 0
    t0, t1 = push.push_window(float(traj.t[-1]))
    dv = np.gradient(b.base_pos[:, 0], b.t) - np.gradient(a.base_pos[:, 0], a.t)
    assert np.abs(dv[b.t < t0 - 0.01]).max() < 1e-9                # nothing before the push
    end = np.searchsorted(b.t, t1)
    assert dv[end] > 0.5 * J / traj.mass                            # forward, about impulse / mass


def test_gains_that_do_not_fit_the_plan_are_refused(case, pd_law):
    traj, morph, L, _ = case
    gains, _ = pd_law
    with pytest.raises(GainsMismatchError, match="node times"):
        replay(traj, morph, ReplaySettings(), length=L, gains=replace(gains, t=gains.t * 1.01))
    bad = replace(gains, x_names=tuple("nope" if n == "base_x" else n for n in gains.x_names))
    with pytest.raises(GainsMismatchError, match="'nope'"):
        replay(traj, morph, ReplaySettings(), length=L, gains=bad)
    with pytest.raises(ControlModeError, match="gains.npz"):
        replay(traj, morph, ReplaySettings(control="feedback"), length=L)
    with pytest.raises(ControlModeError, match="use one of"):
        replay(traj, morph, ReplaySettings(control="lqr"), length=L)


@pytest.fixture()
def gains_dir(plan_dir, pd_law, tmp_path) -> Path:
    """The plan with its (PD) feedback law beside it."""
    for f in ("trajectory.npz", "report.json"):
        shutil.copy(plan_dir / f, tmp_path / f)
    shutil.copy(pd_law[1], tmp_path / "gains.npz")
    return tmp_path


def test_cli_verify_control_and_gains(plan_dir, gains_dir, tmp_path, capsys):
    js = tmp_path / "v.json"
    assert cli.main(["verify", str(gains_dir), "--json", str(js)]) == exitcodes.OK
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("control: feedback (feedback law ") and "verified (feedback)" in out
    v = json.loads(js.read_text())
    assert v["control"] == "feedback" and v["replay"]["control"] == "feedback"
    assert {"replay_feedback", "replay_pd", "replay_open_loop"} <= set(v) and v["gains_file"].endswith("gains.npz")
    assert v["perturbed"] is False and v["perturbations"] == []
    code = cli.main(["verify", str(gains_dir), "--control", "pd", "--json", str(js)])
    assert code == exitcodes.OK and json.loads(js.read_text())["control"] == "pd"
    assert "MuJoCo replay, pd, checked" in capsys.readouterr().out
    # no gains beside the plan: pd, and it says so; feedback then is an error
    bare = tmp_path / "bare"
    bare.mkdir()
    for f in ("trajectory.npz", "report.json"):
        shutil.copy(plan_dir / f, bare / f)
    plan_dir = bare
    assert cli.main(["verify", str(plan_dir)]) == exitcodes.OK
    assert "control: pd (no gains.npz beside the plan: joint PD)" in capsys.readouterr().out
    assert cli.main(["verify", str(plan_dir), "--control", "feedback"]) == exitcodes.BAD_INPUT
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--gains" in err


def test_cli_verify_bad_gains_files(plan_dir, tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    other = tmp_path / "other.npz"
    np.savez(other, t=np.arange(3.0))
    traj = Trajectory.load(plan_dir / "trajectory.npz")
    short = tmp_path / "short.npz"
    g = pd_gains(traj, 1.0, 0.1)
    Gains(g.t[:5], g.x_names, g.x_ref[:5], g.u_names, g.u_ref[:4], g.K[:4], g.u_max).save(short)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes((plan_dir / "gains.npz").read_bytes()[:3000])
    for path, words in ((tmp_path / "missing.npz", "no such file"), (bad, "not a readable"), (truncated, "not a readable"),
                        (other, "not a gains file"), (short, "node times")):
        assert cli.main(["verify", str(plan_dir), "--gains", str(path)]) == exitcodes.BAD_INPUT
        cap = capsys.readouterr()
        assert len(cap.err.strip().splitlines()) == 1 and words in cap.err and str(path) in cap.err, cap.err
        assert cap.out == ""


def test_cli_verify_perturb_in_the_json(gains_dir, tmp_path, capsys):
    js = tmp_path / "v.json"
    code = cli.main(["verify", str(gains_dir), "--perturb", "--json", str(js)])
    out = capsys.readouterr().out
    v = json.loads(js.read_text())
    names = [p["name"] for p in v["perturbations"]]
    assert v["perturbed"] is True and names == [p.name for p in PERTURBATIONS]
    checks = {c["name"]: c["ok"] for c in v["checks"]}
    assert all(checks[f"perturb:{n}"] == p["ok"] for n, p in zip(names, v["perturbations"]))
    assert all(p["replay"]["control"] == "feedback" and p["replay"]["perturbation"] == p["name"]
               for p in v["perturbations"])
    assert (code == exitcodes.OK) == all(checks.values()) == v["verifies"]
    assert sum(line.strip().startswith(("PASS perturb:", "FAIL perturb:")) for line in out.splitlines()) == 5
    push = next(p for p in v["perturbations"] if p["name"] == "push-0.2bw")
    assert push["replay"]["push_impulse_Ns"][0] > 0


def test_animate_replay_uses_the_law(gains_dir, plan_dir, tmp_path, monkeypatch):
    import sim_playback.animate as anim

    seen = []
    real = anim.replay_motion
    monkeypatch.setattr(anim, "replay_motion", lambda rep, *a, **k: seen.append(rep.control) or real(rep, *a, **k))
    bare = tmp_path / "bare"
    bare.mkdir()
    for f in ("trajectory.npz", "report.json"):
        shutil.copy(plan_dir / f, bare / f)
    for d in (gains_dir, bare):
        assert cli.main(["animate", str(d), "--out", str(tmp_path / "a.gif"), "--fps", "4", "--size", "80x60",
                         "--replay", "--quiet"]) == 0
    assert seen == ["feedback", "pd"]


def test_verify_api_checks_the_chosen_control(case, pd_law):
    traj, morph, _, report = case
    gains, _ = pd_law
    v = verify(traj, morph, report, gains=gains, perturb=(Perturbation("push", push_bw=0.2),))
    assert v.control == "feedback" and list(v.replays) == ["feedback", "wbc", "pd", "open-loop"]
    assert v.replay is v.replays["feedback"] and v.local.control == "feedback"
    assert [c.name for c in v.checks] == ["plan", "residuals", "steps", "distance", "fall", "local", "wbc",
                                          "perturb:push"]
    assert not next(c for c in v.checks if c.name == "wbc").gate          # a diagnostic, not a gate
    assert "feedback replay covered" in v.checks[3].detail
    assert [c.name for c in v.checks if not c.gate] == ["local", "wbc"]      # diagnostics, not part of the verdict
    from gaitforge.cmd_sim import CONTROLS
    from sim_playback import control

    assert CONTROLS == control.CONTROLS                 # the CLI's choices are the replay's modes


@pytest.mark.parametrize("name,mode", [("quad3d", "3d"), ("arm3d", "sagittal")])
def test_the_law_measures_the_plan_state_by_name(name, mode):
    """3d base angles and joints a sagittal plan holds (welded: their planned value, rate 0) read back
    from MuJoCo as the plan's own state, and the PD law as K replays as pd mode there too."""
    from test_sim_playback import _moving

    morph, traj = _moving(name, mode)
    gains = pd_gains(traj, 5.0, 0.2, np.random.default_rng(5))
    mm = build_model(morph, traj, ReplaySettings(), 0.5)
    data = mujoco.MjData(mm.model)
    act = mm.qpos_idx >= 0
    data.qpos[mm.qpos_idx[act]] = traj.q[0][act]
    data.qvel[mm.dof_idx[act]] = traj.qd[0][act]
    law = make_law(traj, mm, ReplaySettings(), 0.5, gains)
    assert np.allclose(law.state(data), gains.x_ref[0], atol=1e-12)
    a = replay(traj, morph, ReplaySettings(control="pd", kp=5.0 / (traj.mass * 9.80665 * 0.5)), length=0.5)
    kp, kd = a.kp, a.kd
    b = replay(traj, morph, ReplaySettings(), length=0.5, gains=pd_gains(traj, kp, kd))
    assert np.abs(a.body_pos - b.body_pos).max() < 1e-12 and np.abs(a.torque - b.torque).max() < 1e-9


def test_a_replay_names_where_its_contacts_part_from_the_plan(case):
    """Planned torques at 30%: the contacts' loads part from the plan's (and never after a fall)."""
    traj, morph, L, _ = case
    good = replay(traj, morph, ReplaySettings(), length=L)
    weak = replay(traj, morph, ReplaySettings(torque_scale=0.3), length=L)
    assert weak.contact_mismatches            # a weak leg leaves a foot down, or never lands it
    assert weak.contact_agreement < good.contact_agreement - 0.02
    assert not good.contact_mismatches or good.contact_mismatches[0].t > weak.contact_mismatches[0].t
    if weak.fell:
        assert all(m.t <= weak.fell_at for m in weak.contact_mismatches)
    s = weak.summary()
    assert s["contact_mismatches"][0]["contact"] in traj.contact_names and 0 <= s["contact_agreement"] <= 1
    json.dumps(s)


@pytest.fixture(scope="module")
def standing(tmp_path_factory):
    """A Finger Runner plan whose first step carries the body weight (--standing-start), 0.4 m in 40 steps."""
    from planner.plan import plan
    from planner.settings import PlanSettings

    morph = load_character("finger_runner")
    res = plan(morph, PlanSettings(nodes=40, hm=0.01, distance=0.4, standing_start=True),
               tmp_path_factory.mktemp("standing"), quiet=True)
    assert res.converged, res.status
    return res.trajectory, morph


def test_a_replay_starts_with_the_first_steps_loads(standing):
    """The contacts the first step loads carry their load from the first physics step (pressed 0.04 mm
    into the ground, the base left where the plan has it); without the press MuJoCo's soft contact at
    zero depth carries nothing at first."""
    from planner.loads import normal_forces

    traj, morph = standing
    fn0 = normal_forces(traj)[0] / (traj.mass * 9.81)
    on, off = fn0 >= 0.3, fn0 <= 0.05
    assert on.any()
    first = {}
    for press in (ReplaySettings.start_press, 0.0):
        r = replay(traj, morph, ReplaySettings(control="open-loop", sample_rate=4000.0, start_press=press))
        assert np.abs(r.base_pos[0] - traj.base_pos[0]).max() < 1e-9
        first[press] = r.contact_force[1, :, 2] / (traj.mass * 9.81)     # after the first 0.5 ms step
    pressed = first[ReplaySettings.start_press]
    assert np.all(pressed[on] >= 0.5 * fn0[on]) and np.all(pressed[off] <= 0.05)
    assert np.all(first[0.0][on] < 0.5 * fn0[on])


def test_cli_verify_in_another_physics_setup(gains_dir, capsys):
    """--mu and --contact-timeconst replay the plan on other ground; bad values are refused in one line."""
    assert cli.main(["verify", str(gains_dir), "--control", "open-loop", "--mu", "0.3",
                     "--contact-timeconst", "0.004"]) in (exitcodes.OK, exitcodes.VERIFY_FAILED)
    out = capsys.readouterr().out
    assert "mu 0.3, contact time constant 4 ms" in out and "mu 5" not in out
    for flag, v in (("--mu", "0"), ("--contact-timeconst", "-1"), ("--mu", "nan")):
        assert cli.main(["verify", str(gains_dir), flag, v]) == exitcodes.BAD_INPUT
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and flag in err and "positive" in err, err


def test_a_replay_that_mujoco_resets_is_a_fall_not_a_restart(case, tmp_path, monkeypatch, capfd):
    """Torques a million times the plan's, unclipped: MuJoCo finds huge accelerations and resets the state
    and its clock (qpos stays finite). The replay stops there and says so; its samples never go back in
    time (they restarted at t = 0 and read as the start pose). MuJoCo's own warning is the report's line,
    not a stderr line and a MUJOCO_LOG.TXT in the user's folder."""
    traj, morph, L, _ = case
    monkeypatch.chdir(tmp_path)
    wild = replay(traj, morph, ReplaySettings(control="open-loop", torque_scale=1e7, clip_effort=False), length=L)
    assert wild.fell and "went unstable" in wild.fell_reason and wild.fell_at < traj.t[-1]
    assert np.all(np.diff(wild.t) > 0) and wild.t[-1] <= wild.fell_at + 1e-3
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists() and "QACC" not in capfd.readouterr().err


def test_held_joints_over_their_limit_fail_verify():
    """The replays weld the joints a sagittal plan held, so only the plan's 3D inverse dynamics can say a
    joint cannot hold: over its limit the plan does not verify (a Berkeley Humanoid plan needed 5.04 of a
    5 N m ankle and verified); within, a passing line; no held joint, no line."""
    from sim_playback.replay import _held_check

    j = {"held_at": 0.0, "peak_abs_torque_Nm": 5.04, "effort_limit_Nm": 5.0, "peak_ratio": 1.008, "over_limit": True}
    c = _held_check({"held_joints": {"joints": {"LL_FAA": j, "LR_FAA": dict(j, over_limit=False, peak_abs_torque_Nm=2.0)}}})
    assert c.gate and not c.ok and "LL_FAA 5.04 of 5" in c.detail and "LR_FAA" not in c.detail
    c = _held_check({"held_joints": {"joints": {"LR_FAA": dict(j, over_limit=False, peak_abs_torque_Nm=2.0)}}})
    assert c.ok and "LR_FAA 2" in c.detail
    assert _held_check({"held_joints": {"joints": {}}}) is None and _held_check(None) is None
