"""sim_playback: animation, filmstrip and plots read back from disk; replay and verify in MuJoCo.

One small converged Finger Runner plan is made per test module (40 nodes of ~10 ms, 0.4 m: a few
seconds). Its replay must verify, and the same plan with its torques scaled to 30% must not.
"""
from __future__ import annotations

import json
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from gaitforge import cli, exitcodes
from planner.dynamics import base_position, base_rotation, get_dynamics, quat_wxyz
from planner.trajectory import Trajectory, load_report
from sim_playback.animate import filmstrip, frame_times, plan_motion
from sim_playback.errors import OutputFormatError, ReplayModelError, VideoBackendMissing
from urdf_io import load_character

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def weak_dir(plan_dir, tmp_path_factory) -> Path:
    """The same plan with every torque scaled to 30%."""
    traj = Trajectory.load(plan_dir / "trajectory.npz")
    out = tmp_path_factory.mktemp("weak")
    replace(traj, tau=0.3 * traj.tau).save(out / "trajectory.npz")
    shutil.copy(plan_dir / "report.json", out / "report.json")
    return out


def _frames(path: Path) -> list[np.ndarray]:
    im = Image.open(path)
    out = []
    for i in range(im.n_frames):
        im.seek(i)
        out.append(np.asarray(im.convert("RGB")))
    return out


def test_animate_gif_has_the_asked_frames_and_size(plan_dir, tmp_path, capsys):
    path = plan_dir / "trajectory.npz"
    traj = Trajectory.load(path)
    out = tmp_path / "run.gif"
    assert cli.main(["animate", str(path), "--out", str(out), "--fps", "20", "--size", "200x150"]) == 0
    frames = _frames(out)
    want = int(np.floor(traj.t[-1] * 20 + 1e-9)) + 1
    assert len(frames) == want == len(frame_times(traj.t[-1], 20)) and want > 5
    assert all(f.shape == (150, 200, 3) for f in frames)
    assert Image.open(out).info["duration"] == 50  # ms: real time
    # the drawing moves: first and last frames differ, and no frame is blank
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0
    assert all(f.std() > 1.0 for f in frames)
    assert "frames" in capsys.readouterr().err  # the progress bar
    # GIF delays are whole centiseconds: 12 fps is played (and sampled) at 12.5 fps to stay real time
    assert cli.main(["animate", str(path), "--out", str(out), "--fps", "12", "--size", "80x60", "--quiet"]) == 0
    assert len(_frames(out)) == len(frame_times(traj.t[-1], 12.5))
    assert Image.open(out).info["duration"] == 80


def test_filmstrip_png_has_the_asked_panels(plan_dir, tmp_path):
    traj = Trajectory.load(plan_dir / "trajectory.npz")
    morph = load_character(traj.character)
    from sim_playback.animate import infer_contact_body

    assert [traj.body_names[b] for b in infer_contact_body(traj)] == [c.body for c in morph.contacts]
    out = filmstrip(plan_motion(traj), tmp_path / "strip.png", frames=5, size=(120, 100), progress=False)
    im = Image.open(out)
    assert im.size == (5 * 120, 100)
    assert im.text["frames"] == "5"
    times = [float(x) for x in im.text["times"].split(",")]
    assert np.allclose(times, np.linspace(0, traj.t[-1], 5), atol=1e-4)
    a = np.asarray(im.convert("RGB")).astype(int)
    panels = [a[:, i * 120:(i + 1) * 120] for i in range(5)]
    assert all(p.std() > 1.0 for p in panels)
    assert np.abs(panels[0] - panels[-1]).sum() > 0


def test_animate_refuses_unknown_formats_and_says_when_mp4_is_unavailable(plan_dir, tmp_path, monkeypatch, capsys):
    path = str(plan_dir / "trajectory.npz")
    assert cli.main(["animate", path, "--out", str(tmp_path / "run.avi")]) == exitcodes.BAD_INPUT
    assert ".gif, .mp4 or .png" in capsys.readouterr().err
    assert cli.main(["animate", path, "--out", str(tmp_path / "a.gif"), "--size", "big"]) == exitcodes.BAD_INPUT
    with pytest.raises(OutputFormatError):
        frame_times(1.0, 0.0)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import now raises ImportError
    from sim_playback.animate import animate

    with pytest.raises(VideoBackendMissing, match="imageio-ffmpeg"):
        animate([plan_motion(Trajectory.load(path))], tmp_path / "run.mp4", progress=False)
    assert not (tmp_path / "run.mp4").exists()


def test_animate_mp4(plan_dir, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio

    traj = Trajectory.load(plan_dir / "trajectory.npz")
    from sim_playback.animate import animate

    out = animate([plan_motion(traj)], tmp_path / "run.mp4", fps=10, size=(160, 120), progress=False)
    r = imageio.get_reader(str(out))
    n = sum(1 for _ in r)
    assert n == len(frame_times(traj.t[-1], 10))
    assert r.get_meta_data()["size"] == (160, 120)


def test_plot_writes_one_figure(plan_dir, tmp_path):
    out = tmp_path / "fig.png"
    assert cli.main(["plot", str(plan_dir / "trajectory.npz"), "--out", str(out)]) == 0
    im = np.asarray(Image.open(out).convert("L")).astype(float)
    assert im.shape[0] > 400 and im.shape[1] > 600 and im.std() > 5
    from sim_playback.plots import gait_diagram

    on = gait_diagram(Trajectory.load(plan_dir / "trajectory.npz"))
    assert on.any() and not on.all()  # a gait has both stance and flight


@pytest.mark.mujoco
def test_verify_passes_on_a_converged_plan(plan_dir, tmp_path, capsys):
    js = tmp_path / "v.json"
    code = cli.main(["verify", str(plan_dir / "trajectory.npz"), "--json", str(js)])
    text = capsys.readouterr().out
    assert code == exitcodes.OK, text
    assert "verified" in text.splitlines()[-1]
    v = json.loads(js.read_text())
    rep = v["replay"]                       # the checked replay: under the plan's feedback law
    assert v["control"] == "feedback" and rep["control"] == "feedback"
    assert v["verifies"] and 0.9 <= rep["distance_ratio"] <= 1.1 and not rep["fell"]
    assert rep["max_joint_error_rad"] < 0.1
    assert v["replay_open_loop"]["control"] == "open-loop" and v["replay_pd"]["control"] == "pd"
    assert v["step_accuracy"]["meets_target"] and v["step_accuracy"]["joint_error_rad"]["p90"] < 1e-3
    loc = v["replay_local"]
    assert loc["segments"] >= 4 and loc["base_error_per_L"]["median"] <= 0.05
    assert cli.main(["verify", str(plan_dir)]) == exitcodes.OK   # the plan's folder is accepted too


@pytest.mark.mujoco
def test_verify_fails_when_torques_are_scaled_to_30_percent(weak_dir, tmp_path, capsys):
    js = tmp_path / "v.json"
    code = cli.main(["verify", str(weak_dir / "trajectory.npz"), "--json", str(js)])
    text = capsys.readouterr().out
    assert code == exitcodes.VERIFY_FAILED
    assert "NOT verified" in text
    v = json.loads(js.read_text())
    # the residuals and the step check catch it, and so does the replay on the torques alone (under the
    # plan's own LQR, or a joint PD, this short plan is carried its distance all the same: feedback makes
    # up the missing torque)
    assert "residuals" in v["failed"] and "steps" in v["failed"]
    assert v["replay_open_loop"]["distance_ratio"] < 0.9 or v["replay_open_loop"]["fell"]
    # short replays from the plan's own states catch the wrong torques too (a diagnostic line)
    assert not v["locally_consistent"]
    assert [c for c in v["checks"] if c["name"] == "local"][0] == {**[c for c in v["checks"] if c["name"] == "local"][0],
                                                                   "ok": False, "gate": False}


@pytest.mark.mujoco
def test_replay_animation_side_by_side(plan_dir, tmp_path):
    out = tmp_path / "both.gif"
    assert cli.main(["animate", str(plan_dir / "trajectory.npz"), "--out", str(out), "--fps", "8",
                     "--size", "120x100", "--replay", "--quiet"]) == 0
    frames = _frames(out)
    assert frames[0].shape == (100, 240, 3)
    last = frames[-1].astype(int)
    assert np.abs(last[:, :120] - last[:, 120:]).sum() > 0  # the two panels are drawn separately


def _moving(name: str, mode: str):
    """(morph, trajectory) of tests/data/NAME.toml: a random pose 1 m up with random rates (joints a
    sagittal plan holds at rate 0), held for one 4 ms step."""
    morph = load_character(DATA / f"{name}.toml")
    lay = get_dynamics(morph, mode).layout
    q = np.random.default_rng(3).uniform(-0.5, 0.5, lay.nq)
    q[lay.q_names.index("base_z")] = 1.0
    traj = _synthetic(morph, mode, q, str(DATA / f"{name}.toml"))
    qd = np.random.default_rng(4).normal(0.0, 0.3, traj.qd.shape)
    qd[:, traj.n_base:][:, ~traj.joint_active] = 0.0
    return morph, replace(traj, qd=qd)


def _synthetic(morph, mode, q_layout, character) -> Trajectory:
    """A two-node trajectory holding the pose ``q_layout`` (dynamics layout order) still."""
    dyn = get_dynamics(morph, mode)
    lay = dyn.layout
    held = dict(lay.held)
    jvals = dict(zip(lay.q_names[lay.n_base:], q_layout[lay.n_base:]))
    names = morph.joint_names
    q = np.concatenate([q_layout[:lay.n_base], [jvals.get(n, held.get(n, 0.0)) for n in names]])
    qs = np.stack([q, q])
    bp = np.array(dyn.body_pos(q_layout)).T
    cp = np.array(dyn.contact_pos(q_layout)).T
    R = base_rotation(q_layout, lay)
    nj, nc = len(names), len(morph.contacts)
    inf = np.full(nj, np.inf)
    return Trajectory(
        t=np.array([0.0, 0.004]), q_names=lay.q_names[:lay.n_base] + names, q=qs, qd=np.zeros_like(qs),
        base_pos=np.stack([base_position(q_layout, lay)] * 2), base_quat_wxyz=np.stack([quat_wxyz(R)] * 2),
        tau_names=names, tau=np.zeros((1, nj)), joint_active=np.array([n in lay.joint_names for n in names]),
        joint_lower=-inf, joint_upper=inf, joint_vel_max=inf, joint_effort_max=inf,
        contact_names=tuple(c.name for c in morph.contacts), contact_pos=np.stack([cp, cp]),
        contact_force=np.zeros((1, nc, 3)), body_names=morph.body_names, body_parent=np.array(morph.parent_index()),
        body_pos=np.stack([bp, bp]), character=character, mode=mode, task="reach", mass=morph.total_mass)


@pytest.mark.mujoco
@pytest.mark.parametrize("name,mode", [("quad3d", "3d"), ("arm3d", "sagittal")])
def test_replay_model_reproduces_the_planner_kinematics(name, mode):
    """3d base Euler order, and joints a sagittal plan holds (an oblique revolute at 0.2 rad and a
    prismatic at 0.03 m) welded at their value: MuJoCo's body origins equal the planner's."""
    from sim_playback.replay import ReplaySettings, replay

    morph = load_character(DATA / f"{name}.toml")
    if mode == "sagittal":
        init = dict(morph.initial_joints) | {"slide": 0.03}
        morph = replace(morph, initial_joints=tuple(init.items()))
    lay = get_dynamics(morph, mode).layout
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, lay.nq)
    q[lay.q_names.index("base_z")] = 1.0
    traj = _synthetic(morph, mode, q, str(DATA / f"{name}.toml"))
    assert (~traj.joint_active).any() == (mode == "sagittal")
    rep = replay(traj, morph, ReplaySettings(), length=0.5)   # raises ReplayModelError on a mismatch
    assert np.allclose(rep.body_pos[0], traj.body_pos[0], atol=1e-9)
    bad = replace(traj, body_pos=traj.body_pos + np.array([0.0, 0.0, 0.01]))
    with pytest.raises(ReplayModelError, match="body origins"):
        replay(bad, morph, ReplaySettings(), length=0.5)


@pytest.mark.mujoco
def test_a_limb_on_the_ground_is_reported(plan_dir):
    """Dropping the character from its plan's start with the torques off and no tracking: it
    collapses, and something other than a contact point reaches the ground."""
    from sim_playback.replay import ReplaySettings, length_scale, replay

    path = plan_dir / "trajectory.npz"
    traj = Trajectory.load(path)
    limp = replace(traj, tau=np.zeros_like(traj.tau))
    rep = replay(limp, load_character(traj.character), ReplaySettings(control="open-loop"),
                 length=length_scale(traj, load_report(path)))
    assert rep.touched_other and rep.fell and not rep.verifies


@pytest.mark.mujoco
def test_a_replay_that_overshoots_does_not_reach(plan_dir):
    """Running 50% further than planned is not following the plan either."""
    from sim_playback.replay import replay

    traj = Trajectory.load(plan_dir / "trajectory.npz")
    rep = replay(traj, load_character("finger_runner"))
    assert rep.reaches
    assert not replace(rep, distance=1.5 * rep.planned_distance).reaches
    assert not replace(rep, distance=0.5 * rep.planned_distance).reaches


def test_the_progress_bar_writes_tenths_to_a_log_not_a_line_per_frame(capsys):
    """Where stderr is a file (a log, CI), the bar writes a line at each tenth of the way, not a carriage
    return per frame."""
    from sim_playback.animate import _Progress

    bar = _Progress(200, "rendering x.gif", True)
    for k in range(201):
        bar(k)
    err = capsys.readouterr().err
    assert "\r" not in err and err.count("\n") == 11 and err.splitlines()[-1] == "rendering x.gif: 200/200 frames"
