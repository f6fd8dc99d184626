"""Terrain: the surfaces, their specs, plans on a slope and on stairs, and the same ground in MuJoCo."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from planner.errors import ImpossibleTaskError, TerrainError
from planner.terrain import FLAT, Terrain, parse_terrain, split_forces, terrain_from_mapping
from planner.trajectory import FLAT_JSON, Trajectory

MU = 5.0


# ---- the surfaces -----------------------------------------------------------------------------------

def test_slope_height_normal_and_rounded_foot():
    t = parse_terrain("slope:10,0.5")
    x = np.array([-1.0, 0.4, 0.5, 0.6, 3.0])
    h = t.heights_np(x, np.zeros_like(x))
    tan = np.tan(np.radians(10))
    assert h[0] == pytest.approx(0.0, abs=1e-12) and h[1] == pytest.approx(0.0, abs=1e-9)
    assert h[3] == pytest.approx(0.1 * tan, abs=1e-9) and h[4] == pytest.approx(2.5 * tan, rel=1e-12)
    assert 0 < h[2] < 0.005 * tan               # the foot is rounded over a few mm, not a kink
    (nx, ny, nz), (t1x, _, t1z), _ = t.frame(np.array(3.0), np.array(0.0), "3d")
    assert np.allclose([nx, ny, nz], [-np.sin(np.radians(10)), 0, np.cos(np.radians(10))])
    assert np.isclose(t1z / t1x, tan)


def test_stairs_are_flat_treads_with_edges_smoothed_over_millimetres():
    t = parse_terrain("stairs:0.1,0.3,1.0,3")
    x = np.array([0.9, 0.99, 1.0, 1.01, 1.1, 1.4, 1.7, 5.0])
    h = t.heights_np(x, np.zeros_like(x))
    assert np.allclose(h[[0, 4, 5, 6, 7]], [0.0, 0.1, 0.2, 0.3, 0.3], atol=1e-12)
    assert h[2] == pytest.approx(0.05) and 0.0 < h[1] < 0.002 and 0.098 < h[3] < 0.1
    hx, _ = t.gradient(np.array([1.1]), np.array([0.0]))
    assert abs(float(hx[0])) < 1e-9                # treads are exactly flat 10 cm from an edge


def test_flat_rows_are_the_plain_height():
    p = ca.SX.sym("p", 3, 2)
    assert str(FLAT.gap(p)) == str(p[2, :])        # z itself, not z - 0
    n, t1, t2 = FLAT.frame(np.zeros(2), np.zeros(2), "3d")
    assert np.array_equal(np.stack(n), [[0, 0], [0, 0], [1, 1]]) and np.array_equal(np.stack(t2), [[0, 0], [1, 1], [0, 0]])
    F = np.array([[1.0, 2.0, 3.0]])
    fn, ft = split_forces(FLAT, "3d", F, np.zeros((1, 3)))
    assert fn[0] == 3.0 and np.array_equal(ft, [[1.0, 2.0, 0.0]])


def test_terrain_expressions_are_twice_differentiable():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    for t in (parse_terrain("slope:10"), parse_terrain("stairs:0.1,0.3,0.0")):
        H = ca.Function("H", [x, y], [ca.hessian(t.height(x, y), ca.vertcat(x, y))[0]])
        for xv in np.linspace(-0.02, 0.02, 9):
            assert np.all(np.isfinite(np.array(H(xv, 0.1))))


def test_heightmap_from_csv_and_png(tmp_path):
    from PIL import Image

    X, Y = np.meshgrid(np.arange(12) * 0.1, np.arange(8) * 0.1)
    H = 0.02 * X + 0.01 * Y
    np.savetxt(tmp_path / "m.csv", H, delimiter=",")
    t = parse_terrain(f"heightmap:{tmp_path / 'm.csv'},0.1,1.0,0.0,0.0")
    assert float(t.heights_np(0.55, 0.35)) == pytest.approx(0.02 * 0.55 + 0.01 * 0.35, abs=1e-9)
    assert float(t.heights_np(5.0, 0.35)) == pytest.approx(0.02 * 1.1 + 0.01 * 0.35, abs=1e-9)   # held at the border
    img = np.round(H / H.max() * 255).astype(np.uint8)
    Image.fromarray(img).save(tmp_path / "m.png")
    tp = parse_terrain(f"heightmap:{tmp_path / 'm.png'},0.1,{H.max()},0.0,0.0")
    assert float(tp.heights_np(0.55, 0.35)) == pytest.approx(float(t.heights_np(0.55, 0.35)), abs=H.max() / 255)
    assert Terrain.from_json(t.to_json()) == t


@pytest.mark.parametrize("spec, words", [
    ("slope", "expected slope:ANGLE_DEG"), ("slope:steep", "angle 'steep' is not a number"),
    ("slope:75", "between -60 and 60"), ("stairs:0.1,0.3", "expected stairs:RISE,RUN,X0"),
    ("stairs:0.1,0.001,0", "run 0.001"), ("stairs:0.1,0.3,0,2.5", "steps"), ("waves:3", "kind 'waves'"),
    ("heightmap:nowhere.csv,0.05", "no such file"), ("heightmap:{bad},0.05", "not a CSV grid"),
    ("heightmap:{small},0.05", "at least 4 x 4"), ("heightmap:{ok},-1", "cell -1"),
    ("heightmap:{ok},0.05,1e160", "check the height scale"), ("heightmap:{empty},0.05", "is empty"),
    ("heightmap:{big},0.01", "resample it coarser"), ("stairs:0.05,0.25,1e300", "x0 1e+300"),
    ("slope:5,-2e4", "within +-10000"), ("heightmap:{ok},1e6", "at most 100"),
])
def test_bad_terrain_specs_say_what_is_wrong(spec, words, tmp_path):
    (tmp_path / "bad.csv").write_text("1,2,x\n")
    np.savetxt(tmp_path / "small.csv", np.zeros((2, 2)), delimiter=",")
    np.savetxt(tmp_path / "ok.csv", np.ones((5, 5)), delimiter=",")
    (tmp_path / "empty.csv").write_text("")
    np.savetxt(tmp_path / "big.csv", np.zeros((501, 501)), delimiter=",", fmt="%d")
    spec = spec.format(bad=tmp_path / "bad.csv", small=tmp_path / "small.csv", ok=tmp_path / "ok.csv",
                       empty=tmp_path / "empty.csv", big=tmp_path / "big.csv")
    with pytest.raises(TerrainError) as e:
        parse_terrain(spec)
    msg = str(e.value)
    assert words in msg and "\n" not in msg


def test_cli_bad_terrain_is_one_line_and_writes_nothing(plan_cli_error):
    line, err = plan_cli_error("--terrain", "stairs:0.1")
    assert "stairs:RISE,RUN,X0" in line, err


def test_character_file_terrain(tmp_path, capsys):
    from gaitforge.cmd_plan import terrain_of
    from urdf_io import load_character
    from urdf_io.errors import CharacterFileError
    from urdf_io.character import characters_dir

    src = characters_dir() / "finger_runner"
    (tmp_path / "finger_runner.urdf").write_text((src / "finger_runner.urdf").read_text())
    np.savetxt(tmp_path / "bumps.csv", np.zeros((6, 6)), delimiter=",")
    base = (src / "finger_runner.toml").read_text()
    assert "[planning]" in base
    toml = tmp_path / "finger_runner.toml"
    toml.write_text(base.replace("[planning]", '[planning]\nterrain = { kind = "stairs", rise = 0.05, run = 0.3, x0 = 0.4 }'))
    m = load_character(toml)
    assert terrain_of(m, None) == Terrain(kind="stairs", rise=0.05, run=0.3, x0=0.4, steps=10)
    assert terrain_of(m, "slope:5").kind == "slope"           # the command line wins
    toml.write_text(base.replace("[planning]", '[planning]\nterrain = { kind = "heightmap", file = "bumps.csv", cell = 0.1 }'))
    assert terrain_of(load_character(toml), None).kind == "heightmap"     # the file is found beside the toml
    toml.write_text(base.replace("[planning]", '[planning]\nterrain = { kind = "dunes" }'))
    with pytest.raises(CharacterFileError, match="planning.terrain.kind"):
        load_character(toml)
    # info reads the terrain as plan does: it says which, and a bad table or map file fails there too
    from gaitforge.cli import main

    toml.write_text(base.replace("[planning]", '[planning]\nterrain = { kind = "heightmap", file = "bumps.csv", cell = 0.1 }'))
    assert main(["info", str(toml)]) == 0
    assert "terrain (its [planning]): a height map bumps.csv" in capsys.readouterr().out
    toml.write_text(base.replace("[planning]", '[planning]\nterrain = { kind = "heightmap", file = "gone.csv", cell = 0.1 }'))
    assert main(["info", str(toml)]) == 2
    assert "gone.csv: no such file" in capsys.readouterr().err
    toml.write_text(base.replace("[planning]", '[planning]\nterrain = { kind = "slope" }'))
    with pytest.raises(TerrainError, match="planning.terrain: terrain slope: needs angle"):
        terrain_of(load_character(toml), None)


def test_old_trajectory_files_load_as_flat(plan_dir, tmp_path):
    z = dict(np.load(plan_dir / "trajectory.npz"))
    z.pop("terrain", None)
    np.savez(tmp_path / "old.npz", **z)
    assert Trajectory.load(tmp_path / "old.npz").terrain == FLAT_JSON
    t = replace(Trajectory.load(plan_dir / "trajectory.npz"), terrain=parse_terrain("slope:7").to_json())
    t.save(tmp_path / "new.npz")
    assert Trajectory.load(tmp_path / "new.npz").terrain_model() == parse_terrain("slope:7")


def test_a_cycle_on_ground_that_does_not_repeat_is_refused():
    from planner.errors import PlannerInputError
    from planner.settings import PlanSettings

    for spec in ("stairs:0.05,0.25,0.2,3", "heightmap:" + str(Path(__file__).parents[1] / "docs/terrain/bumps5.csv") + ",0.1"):
        with pytest.raises(PlannerInputError, match="flat ground or a slope only"):
            PlanSettings(task="cycle", terrain=parse_terrain(spec)).validate()
    with pytest.raises(PlannerInputError, match="turning --cycle loops on flat ground only"):
        PlanSettings(task="cycle", mode="3d", turn_rate=0.5, terrain=parse_terrain("slope:5,-1")).validate()
    PlanSettings(task="cycle", terrain=parse_terrain("slope:5,-1")).validate()


# ---- plans ------------------------------------------------------------------------------------------

def _plan(tmp_path_factory, name, terrain):
    from planner.plan import plan
    from planner.settings import PlanSettings
    from urdf_io import load_character

    out = tmp_path_factory.mktemp(name)
    # without the loading-rate limit: these two 0.5 m plans pass verify --perturb without it and fail
    # verify with it (bench/NOTES.md, seventh session); the tests are about the terrain, not the limit
    res = plan(load_character("finger_runner"), PlanSettings(distance=0.5, nodes=30, terrain=terrain,
                                                             max_loading_rate=None), out, quiet=True)
    return res, out


@pytest.fixture(scope="module")
def slope_plan(tmp_path_factory, _private_dynamics_cache):
    return _plan(tmp_path_factory, "slope", parse_terrain("slope:10,-0.5"))


@pytest.fixture(scope="module")
def stairs_plan(tmp_path_factory, _private_dynamics_cache):
    return _plan(tmp_path_factory, "stairs", parse_terrain("stairs:0.05,0.25,0.2,3"))


def _contacts_on_terrain(traj: Trajectory, mu: float):
    """(gap (N+1, nc) m above the terrain, loaded (N, nc), normal (N, nc), tangential norm (N, nc)) N."""
    T = traj.terrain_model()
    P = traj.contact_pos
    gap = P[:, :, 2] - T.heights_np(P[:, :, 0], P[:, :, 1])
    fn, ft = split_forces(T, traj.mode, traj.contact_force, P[1:])
    return gap, fn > 0.05 * traj.mass * 9.81, fn, np.linalg.norm(ft, axis=2)


def _on_the_surface(res, traj, gap, fn):
    """Loaded feet lie on the surface as the relaxed complementarity lets them: gap (m) x force (body
    weights) within eps (body-weight metres), and every foot carrying half a body weight within 0.1 mm."""
    bw = fn / (traj.mass * 9.81)
    assert (gap[1:] * bw).max() <= 1.2 * res.report["eps"] + 1e-12
    heavy = bw > 0.5
    assert heavy.any() and np.abs(gap[1:][heavy]).max() < 1e-4


def test_a_slope_plan_converges_with_loaded_feet_on_the_slope(slope_plan):
    res, out = slope_plan
    assert res.converged, (res.status, res.report["within_tolerance"])
    traj = Trajectory.load(out / "trajectory.npz")
    assert traj.terrain_model() == parse_terrain("slope:10,-0.5")
    gap, loaded, fn, ft = _contacts_on_terrain(traj, MU)
    assert gap.min() > -1e-6                               # never below the slope
    assert np.abs(gap[0]).min() < 1e-9                     # the start pose stands on it (8.8 cm up at x = 0)
    assert traj.contact_pos[0, :, 2].min() == pytest.approx(0.5 * np.tan(np.radians(10)), abs=1e-3)
    assert loaded.any()
    _on_the_surface(res, traj, gap, fn)                     # loaded feet lie on the slope
    assert np.all(fn > -1e-6 * traj.mass) and np.all(ft <= MU * fn + 1e-6 * traj.mass * 9.81)  # the slope's cone
    # the force is along the slope's normal, not the vertical: a foot standing still pushes on a tilted surface
    tilt = np.degrees(np.arctan2(-traj.contact_force[:, :, 0], traj.contact_force[:, :, 2]))[loaded]
    assert np.any(np.abs(tilt) > 1.0)


def test_a_stairs_plan_climbs(stairs_plan):
    res, out = stairs_plan
    assert res.converged, (res.status, res.report["within_tolerance"])
    traj = Trajectory.load(out / "trajectory.npz")
    gap, loaded, fn, ft = _contacts_on_terrain(traj, MU)
    assert gap.min() > -1e-6
    _on_the_surface(res, traj, gap, fn)
    assert np.all(ft <= MU * fn + 1e-6 * traj.mass * 9.81)
    P = traj.contact_pos[1:]
    # feet carry load up on the stairs, not only on the ground before them: on the first step (0.05 m up;
    # its edge is rounded over 5 mm, and a plan may stand on the rounding, 0.04 m up)
    up = P[:, :, 2][loaded]
    assert np.any((up > 0.04) & (up < 0.055))
    assert traj.base_pos[-1, 0] >= 0.5 - 1e-6


def test_with_edge_clearance_feet_stand_on_treads_and_limbs_clear_the_edges(tmp_path_factory, _private_dynamics_cache):
    """--edge-clearance: planned on from the edge-free plan, loaded feet keep off the edges (the ridge
    along each), limb points clear the edges (in min_body_height), the feet still climb."""
    from planner.constraints import edge_clearance_points, edge_gap
    from planner.dynamics import get_dynamics
    from planner.plan import plan
    from planner.settings import PlanSettings
    from planner.residuals import layout_columns
    from planner.terrain import EDGE_ZONE
    from urdf_io import load_character

    m = load_character("finger_runner")
    out = tmp_path_factory.mktemp("stairs_edges")
    res = plan(m, PlanSettings(distance=0.5, nodes=30, terrain=parse_terrain("stairs:0.05,0.25,0.2,3"),
                               max_loading_rate=None, edge_clearance=True), out, quiet=True)
    assert res.converged, (res.status, res.report["within_tolerance"])
    assert [st["stage"] for st in res.report["stages"]][:2] == ["edge-free coarse", "edge-free fine"]
    traj = Trajectory.load(out / "trajectory.npz")
    T = traj.terrain_model()
    gap, loaded, fn, ft = _contacts_on_terrain(traj, MU)
    assert gap.min() > -1e-6 and np.all(ft <= MU * fn + 1e-6 * traj.mass * 9.81)
    P = traj.contact_pos[1:]
    assert np.any((P[:, :, 2][loaded] > 0.045) & (P[:, :, 2][loaded] < 0.055))      # a foot carries on the first step
    edges = T.x0 + T.run * np.arange(T.steps)
    off_edge = np.abs(P[:, :, 0][loaded][:, None] - edges[None, :]).min(axis=1)
    assert off_edge.min() > 1.5 * EDGE_ZONE * T.run, off_edge.min()
    assert res.report["residuals"]["min_body_height"] >= -1e-6
    dyn = get_dynamics(m, traj.mode)
    q = traj.q[:, layout_columns(traj, dyn)]
    low = min(float(np.min(np.array(edge_gap(np.array(p), T, env)))) for qk in q[1:]
              for p, env in edge_clearance_points(dyn, T, qk))
    assert low >= -1e-6                                  # with the planner's margin (EDGE_MARGIN of a rise)
    assert res.report["settings"]["edge_clearance"] is True
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args

    ap = build_parser()
    argv = ["plan", "finger_runner", "--terrain", "stairs:0.05,0.25,0.2,3"]
    assert settings_from_args(m, ap.parse_args(argv + ["--edge-clearance"])).edge_clearance is True
    assert settings_from_args(m, ap.parse_args(argv)).edge_clearance is False   # off by default


def test_plot_and_animation_draw_the_terrain(stairs_plan, tmp_path):
    from sim_playback.animate import filmstrip, plan_motion
    from sim_playback.plots import plot_trajectory

    traj = Trajectory.load(stairs_plan[1] / "trajectory.npz")
    p = plot_trajectory(traj, tmp_path / "p.png")
    flat = plot_trajectory(replace(traj, terrain=FLAT_JSON), tmp_path / "f.png")
    from PIL import Image

    assert Image.open(p).size[1] > Image.open(flat).size[1]          # the side view over the stairs
    m = plan_motion(traj)
    assert m.terrain == traj.terrain
    a = np.asarray(Image.open(filmstrip(m, tmp_path / "s.png", frames=2, progress=False)).convert("L"), dtype=float)
    b = np.asarray(Image.open(filmstrip(replace(m, terrain=FLAT_JSON), tmp_path / "sf.png", frames=2,
                                        progress=False)).convert("L"), dtype=float)
    assert np.abs(a - b).mean() > 0.1


def test_a_long_height_map_name_keeps_every_legend_inside_the_figure(stairs_plan):
    """A 3d plan over a height map with a long file name: the side view (half the figure's width) names
    the map in its wrapped title, and no panel's legend or title reaches past the figure's edges."""
    from sim_playback.plots import trajectory_figure

    traj = Trajectory.load(stairs_plan[1] / "trajectory.npz")
    hm = Terrain(kind="heightmap", heights=tuple(tuple(0.01 * ((i + j) % 3) for i in range(6)) for j in range(5)),
                 cell=0.5, x0=-1.0, y0=-1.0,
                 source="a_height_map_with_a_rather_long_name_as_a_survey_tool_writes_it_2026-12-24.csv")
    fig = trajectory_figure(replace(traj, terrain=hm.to_json(), mode="3d"))
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    boxes = [ax.get_legend().get_window_extent(r) for ax in fig.axes if ax.get_legend() is not None]
    boxes += [ax.title.get_window_extent(r) for ax in fig.axes]
    assert len(boxes) >= 10
    for b in boxes:
        assert b.x0 >= -1 and b.x1 <= W + 1 and b.y0 >= -1 and b.y1 <= H + 1, (b, W, H)
    side = [ax for ax in fig.axes if ax.get_title().startswith("side view")]
    assert side and "a_height_map_with" in side[0].get_title().replace("\n", "")


# ---- the same ground in MuJoCo ------------------------------------------------------------------------

def _mujoco_ground(T):
    """(x, y) -> the height MuJoCo's ground of ``T`` has there (a ray from 5 m above it), contact radius 0."""
    mujoco = pytest.importorskip("mujoco")
    from sim_playback.terrain_geoms import add_ground

    s = mujoco.MjSpec()
    add_ground(s, mujoco, T, 0.0, [1, 0.005, 0.0001], [0.02, 1])
    m = s.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)

    def height(x, y, top=0.0):
        gid = np.array([-1], dtype=np.int32)
        dist = mujoco.mj_ray(m, d, np.array([x, y, top + 5.0]), np.array([0, 0, -1.0]), None, 1, -1, gid)
        return top + 5.0 - dist if dist >= 0 else float("nan")
    return height

@pytest.mark.mujoco
@pytest.mark.parametrize("spec", ["slope:10,0.3", "slope:-8", "stairs:0.1,0.3,1.0,3", "stairs:-0.05,0.3,0.5,2", "map"])
def test_mujoco_ground_is_the_planner_surface(spec, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    from sim_playback.terrain_geoms import add_ground

    if spec == "map":
        X, Y = np.meshgrid(np.arange(30) * 0.1, np.arange(20) * 0.1)
        np.savetxt(tmp_path / "m.csv", 0.03 * X + 0.02 * Y, delimiter=",")
        spec = f"heightmap:{tmp_path / 'm.csv'},0.1"
    T = parse_terrain(spec)
    ground = _mujoco_ground(T)
    err = []
    for x in np.linspace(-0.4, 2.3, 41):
        if T.kind == "stairs" and min(abs(x - T.x0 - i * T.run) for i in range(T.steps)) < 0.03:
            continue                     # the planner rounds stair edges over a few mm
        for y in (-0.3, 0.0, 0.25):
            err.append(abs(ground(x, y) - float(T.heights_np(x, y))))
    assert max(err) < 1e-3           # the slope's rounded foot: tan(a) x 5 mm x log 2 = 0.6 mm


@pytest.mark.mujoco
@pytest.mark.parametrize("spec", ["stairs:0.05,0.25,120,3", "slope:5,150", "stairs:0.05,0.25,-300,3"])
def test_mujoco_has_ground_under_the_start_wherever_the_terrain_begins(spec):
    """Stairs or a slope that begin far ahead (or far behind) still leave MuJoCo ground under the start
    and a plan's first metres, at the planner's height."""
    T = parse_terrain(spec)
    ground = _mujoco_ground(T)
    for x in (-1.0, 0.0, 2.0):
        top = float(T.heights_np(x, 0.013))
        assert abs(ground(x, 0.013, top) - top) < 1e-3, (spec, x)      # nan (no ground) fails too


@pytest.mark.mujoco
def test_a_height_field_follows_the_planners_spline_over_a_cliff(tmp_path):
    """A 0.3 m cliff from one cell to the next: the planner's spline rings (3 cm dip before it, 3 cm
    overshoot on top); MuJoCo's field samples that spline, so it rings alike (within 1 cm a cell either
    side of the step, 2 mm elsewhere), where the grid's own heights were 3 cm off."""
    H = np.zeros((10, 30))
    H[:, 15:] = 0.3
    np.savetxt(tmp_path / "cliff.csv", H, delimiter=",")
    T = parse_terrain(f"heightmap:{tmp_path / 'cliff.csv'},0.05")
    xs, _ = T.grid_axes()
    dip = float(T.heights_np(np.linspace(xs[10], xs[14], 200), 0.0).min())
    assert dip < -0.02                      # the spline rings: what the planner stands on
    ground = _mujoco_ground(T)
    face = (xs[13], xs[16])                 # a cell either side of the step
    for x in np.linspace(xs[1], xs[-2], 157):
        err = abs(ground(x, 0.0131) - float(T.heights_np(x, 0.0131)))   # off the field's grid lines
        assert err < (0.01 if face[0] <= x <= face[1] else 2e-3), x


def test_a_reach_off_its_height_map_or_from_a_stair_edge_is_refused(plan_cli_error, tmp_path):
    """The planner holds a map's border height outside it where MuJoCo has no ground: a reach whose
    feet start (or end) off the map is refused naming its extent; so is a start on a stair's edge."""
    np.savetxt(tmp_path / "small.csv", np.zeros((8, 8)), delimiter=",")
    line, err = plan_cli_error("--terrain", f"heightmap:{tmp_path / 'small.csv'},0.05", "--distance", "0.5", "--quiet")
    assert "covers x -0.500 to -0.150 m" in line and "off the map" in line, err
    np.savetxt(tmp_path / "short.csv", np.zeros((8, 14)), delimiter=",")
    line, err = plan_cli_error("--terrain", f"heightmap:{tmp_path / 'short.csv'},0.05", "--distance", "0.5", "--quiet")
    assert "at the end" in line, err
    line, err = plan_cli_error("--terrain", "stairs:0.08,0.25,0.0,3", "--distance", "0.5", "--quiet")
    assert "rounded edge of stair 1" in line and "x0" in line, err


def test_a_goal_with_a_heading_checks_the_end_footprint_turned(tmp_path):
    """A long, narrow body (feet 0.6 m apart in x) reaching a goal on a map 1 m long and 0.4 m wide: facing
    its start heading the end footprint fits; turned 90 degrees by --heading its feet leave the map."""
    from planner.plan import _check_ground_under
    from planner.settings import PlanSettings

    np.savetxt(tmp_path / "long.csv", np.zeros((9, 21)), delimiter=",")    # 1.0 m in x, 0.4 m in y
    T = parse_terrain(f"heightmap:{tmp_path / 'long.csv'},0.05,1,-0.4,-0.2")
    P0 = np.array([[-0.3, 0.3], [0.0, 0.0], [0.0, 0.0]])                   # (3, nc) about the base at 0, 0
    base0 = np.zeros(2)
    s = PlanSettings(task="reach", mode="3d", terrain=T, goal=(0.2, 0.0), distance=0.2)
    _check_ground_under(s, P0, base0)                                          # 0.5 m ahead: -0.1..0.5 fits
    with pytest.raises(ImpossibleTaskError, match="at the end.*another heading"):
        _check_ground_under(replace(s, heading=np.pi / 2), P0, base0)      # feet at y -0.3..0.3: off
    # an uneven footprint (feet 0.05 and 0.35 m to the base's left, y) on a map from y = -0.2 to 0.6 m: turned
    # +90 degrees about the base they go to x -0.05 and -0.35 (on the map), turned -90 to x 0.05 and 0.35 too, but
    # on a map that ends at x = 0.1 only the +90 turn stays on it: the sign of the turn counts
    np.savetxt(tmp_path / "side.csv", np.zeros((17, 11)), delimiter=",")   # x -0.4..0.1, y -0.2..0.6
    T2 = parse_terrain(f"heightmap:{tmp_path / 'side.csv'},0.05,1,-0.4,-0.2")
    P1 = np.array([[0.0, 0.0], [0.05, 0.35], [0.0, 0.0]])
    s2 = PlanSettings(task="reach", mode="3d", terrain=T2, goal=(0.0, 0.1), distance=0.1)
    _check_ground_under(replace(s2, heading=np.pi / 2), P1, base0)
    with pytest.raises(ImpossibleTaskError, match="at the end"):
        _check_ground_under(replace(s2, heading=-np.pi / 2), P1, base0)


@pytest.mark.mujoco
def test_replay_stands_on_the_plans_terrain(slope_plan):
    pytest.importorskip("mujoco")
    from sim_playback.replay import replay
    from urdf_io import load_character

    from planner.gains import Gains

    traj = Trajectory.load(slope_plan[1] / "trajectory.npz")
    gains = Gains.load(slope_plan[1] / "gains.npz")
    morph = load_character("finger_runner")
    on_slope = replay(traj, morph, gains=gains)
    on_flat = replay(replace(traj, terrain=FLAT_JSON), morph, gains=gains)
    # under its feedback law the replay on the slope follows the plan (measured: 2.9 cm in x, 1.6 cm in z);
    # the same plan on flat ground starts 9 cm up, drops, and ends 14 cm off in x, 10 cm in z
    err_slope = np.abs(on_slope.base_pos - on_slope.base_pos_plan).max()
    err_flat = np.abs(on_flat.base_pos - on_flat.base_pos_plan).max()
    assert not on_slope.fell and err_slope < 0.05
    assert err_flat > 2 * err_slope
    assert on_slope.distance > 0.9 * on_slope.planned_distance > on_flat.distance


@pytest.mark.parametrize("mode", ["sagittal", "3d"])
def test_rows_push_along_the_terrain_normal_and_slip_in_its_tangent_plane(mode):
    """One interval's force and slip on a 10 degree slope, evaluated at a pose: the normal force acts
    along the slope's normal, friction along its surface, and the contact's slip is measured in it."""
    from planner.constraints import friction_rows
    from planner.dynamics import get_dynamics
    from planner.nlp import friction_directions, interval_symbols, plan_scales, initial_pose
    from planner.settings import PlanSettings
    from planner.transcription import get_transcription
    from tests.plan_support import hopper

    m = hopper(mode)
    dyn = get_dynamics(m, mode)
    slope = parse_terrain("slope:10,-1")
    s = PlanSettings(mode=mode, terrain=slope, nodes=10)
    dirs = friction_directions(mode, s.friction_directions)
    q0 = initial_pose(m, dyn, slope)
    assert float(slope.gap(np.array(dyn.contact_pos(q0)))[0]) == pytest.approx(0.0, abs=1e-12)   # stands on it
    sc = plan_scales(m, dyn, q0)
    trans = get_transcription("backward")
    loc, x = interval_symbols(m, dyn, s, sc, dirs, trans)
    F = ca.Function("F", [loc], [x.world_force()])
    rows = ca.Function("slide", [loc], [ca.vertcat(*[ca.vec(e) for g, e, lo, hi in friction_rows(x) if g == "slide"])])
    nq = dyn.layout.nq
    K = len(dirs)
    a = np.radians(10)
    n = np.array([-np.sin(a), 0, np.cos(a)])
    t1 = np.array([np.cos(a), 0, np.sin(a)])
    w = np.zeros(loc.shape[0])
    w[:nq] = q0
    w[2 * nq:3 * nq] = q0
    o = 4 * nq + dyn.layout.nj
    w[o] = 1.0                                        # one body weight of normal force
    assert np.allclose(np.array(F(w)).ravel(), sc.mg * n, atol=1e-9)
    w[o + 1] = 0.5                                     # and friction along the first direction (+x in the plane)
    assert np.allclose(np.array(F(w)).ravel(), sc.mg * (n + 0.5 * t1), atol=1e-9)
    # the foot moving along the slope's normal does not slip; moving along its surface it does
    w[2 * nq:3 * nq] = q0
    ix, iz = dyn.layout.q_names.index("base_x"), dyn.layout.q_names.index("base_z")
    dt = s.hm * 1.0
    w[o + 1 + K + 1] = 1.0                             # h
    w[2 * nq + ix] += 1e-3 * n[0]
    w[2 * nq + iz] += 1e-3 * n[2]
    gamma0 = np.array(rows(w)).ravel()[:K]
    assert np.allclose(gamma0, 0.0, atol=1e-9)
    w[2 * nq + ix] = q0[ix] + 1e-3 * t1[0]
    w[2 * nq + iz] = q0[iz] + 1e-3 * t1[2]
    along = np.array(rows(w)).ravel()[:K]
    assert np.allclose(along, dirs[:, 0] * 1e-3 / dt, atol=1e-9)


def test_a_cycle_up_a_slope_loops_climbing_and_replays(tmp_path, _private_dynamics_cache):
    """A Finger Runner cycle up 10 degrees: the last node is the first moved forward by speed x T and up
    by tan(10 deg) of that, feet on the slope inside its cone, and MuJoCo on the same slope follows it
    under its feedback law (measured: verify --perturb passes every perturbation, 97-112%). A slope
    whose foot is under the start pose is refused with the spec that fixes it."""
    from planner.errors import ImpossibleTaskError
    from planner.plan import plan
    from planner.settings import PlanSettings
    from urdf_io import load_character

    m = load_character("finger_runner")
    with pytest.raises(ImpossibleTaskError, match=r"behind the slope's foot.*--terrain slope:10,-0\.2"):
        plan(m, PlanSettings(task="cycle", nodes=40, terrain=parse_terrain("slope:10")), tmp_path / "bad", quiet=True)
    res = plan(m, PlanSettings(task="cycle", nodes=40, terrain=parse_terrain("slope:10,-0.5")), tmp_path / "up", quiet=True)
    assert res.converged, (res.status, res.report["within_tolerance"])
    traj = Trajectory.load(tmp_path / "up" / "trajectory.npz")
    names = list(traj.q_names)
    ix, iz = names.index("base_x"), names.index("base_z")
    dx = traj.q[-1, ix] - traj.q[0, ix]
    assert dx == pytest.approx(PlanSettings().speed * traj.t[-1], abs=1e-6)
    assert traj.q[-1, iz] - traj.q[0, iz] == pytest.approx(np.tan(np.radians(10)) * dx, abs=1e-6)
    rest = [i for i in range(len(names)) if i not in (ix, iz)]
    assert np.abs(traj.q[-1, rest] - traj.q[0, rest]).max() < 1e-6
    assert np.abs(traj.qd[-1] - traj.qd[0]).max() < 1e-6
    gap, loaded, fn, ft = _contacts_on_terrain(traj, MU)
    assert gap.min() > -1e-6 and loaded.any()
    _on_the_surface(res, traj, gap, fn)
    assert np.all(ft <= MU * fn + 1e-6 * traj.mass * 9.81)
    pytest.importorskip("mujoco")
    from planner.gains import Gains
    from sim_playback.replay import replay

    r = replay(traj, m, gains=Gains.load(tmp_path / "up" / "gains.npz"))
    assert not r.fell and 0.9 <= r.distance / r.planned_distance <= 1.1
    assert r.base_pos[-1, 2] - r.base_pos[0, 2] > 0.8 * np.tan(np.radians(10)) * dx     # it climbed


def test_limb_points_above_the_stairs_envelope_keep_the_whole_segment_out_of_the_stairs():
    """Any straight segment whose ends stand on or above the stairs and whose sample points clear the
    envelope stays out of the sharp-edged stairs MuJoCo builds but for the short pieces at its ends
    (3 x the edge rounding long), and a shin across a stair's corner is caught."""
    from planner.constraints import segment_samples

    t = parse_terrain("stairs:0.1,0.35,0.5,4")
    edges = t.x0 + t.run * np.arange(t.steps)

    def sharp(x):
        return t.rise * np.sum(np.asarray(x)[..., None] >= edges, axis=-1)

    def clears(a, b):
        fr, env = segment_samples(float(np.linalg.norm(b - a)), t)
        p = a[:, None] + np.outer(b - a, fr)
        return np.all(p[1] - env.heights_np(p[0], 0 * p[0]) >= 0)

    # a knee over the lower tread, a foot just over the edge: the shin passes 1.6 cm under the corner
    corner = np.array([edges[1], 2 * t.rise])
    assert not clears(corner + [-0.1, -0.05], corner + [0.05, 0.001])
    assert clears(corner + [-0.1, 0.02], corner + [0.05, 0.001])
    rng = np.random.default_rng(3)
    caught = passed = 0
    for _ in range(1500):
        a = np.array([rng.uniform(0.3, 2.0), 0.0])
        b = a + 0.25 * np.array([np.cos(th := rng.uniform(0, 2 * np.pi)), np.sin(th)])
        a[1] = sharp(a[0]) + rng.uniform(0, 0.08)
        b[1] = sharp(b[0]) + rng.uniform(0, 0.08)
        s = np.linspace(0, 1, 2001)
        dense = a[:, None] + np.outer(b - a, s)
        depth = -np.min(dense[1] - sharp(dense[0]))
        if clears(a, b):
            passed += 1
            assert depth <= 3 * t.edge, (a, b)
        caught += depth > 3 * t.edge
    assert passed > 300 and caught > 50


def test_feet_clear_a_ridge_along_each_stair_edge_and_stand_away_from_it():
    """The contacts' lower bound on stairs: a ridge EDGE_MARGIN x the rise high at each edge, down to
    1% three zones (EDGE_ZONE x the run) out, none on other terrains (flat rows stay z itself)."""
    from planner.terrain import EDGE_MARGIN, EDGE_ZONE

    t = parse_terrain("stairs:0.1,0.35,0.5,3")
    w = EDGE_ZONE * t.run
    x = np.array([0.5, 0.85, 0.5 + 3 * w, 0.5 - 3 * w, 0.675, 3.0])
    bump = t.edge_bump(x)
    assert bump[:2] == pytest.approx([EDGE_MARGIN * 0.1] * 2)
    assert bump[2] == pytest.approx(bump[3]) and bump[2] < 0.01 * EDGE_MARGIN * 0.1
    assert bump[4] < 1e-6 and bump[5] < 1e-12                 # mid-tread and beyond the flight
    p = np.array([[0.5, 0.675], [0.0, 0.0], [0.06, 0.1]])
    assert np.allclose(t.landing_gap(p), t.gap(p) - t.edge_bump(p[0]))
    assert t.landing_gap(p)[0] < 0 < t.gap(p)[0]               # 1 cm above the edge's rounding is too low
    q = ca.SX.sym("p", 3, 2)
    assert str(FLAT.landing_gap(q)) == str(q[2, :])
    slope = parse_terrain("slope:10")
    assert np.allclose(slope.landing_gap(p), slope.gap(p))
