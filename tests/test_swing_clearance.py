"""Feet that lift off and touch down at an angle (``swing_clearance``), and the base's height band on a
terrain: the rows on one interval evaluated at poses, and a real solve that keeps them."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from planner.terrain import parse_terrain
from planner.trajectory import Trajectory


def _interval(mode="sagittal", terrain="slope:10,-1", swing=1.0):
    from planner.dynamics import get_dynamics
    from planner.nlp import friction_directions, initial_pose, interval_symbols, plan_scales
    from planner.settings import PlanSettings
    from planner.transcription import get_transcription
    from tests.plan_support import hopper

    m = hopper(mode)
    dyn = get_dynamics(m, mode)
    s = PlanSettings(mode=mode, terrain=parse_terrain(terrain), nodes=10, swing_clearance=swing)
    q0 = initial_pose(m, dyn, s.terrain)
    sc = plan_scales(m, dyn, q0)
    loc, x = interval_symbols(m, dyn, s, sc, friction_directions(mode, s.friction_directions),
                              get_transcription("backward"))
    return dyn, q0, loc, x, sc


def _rows(loc, x, family, group):
    return ca.Function("r", [loc], [ca.vertcat(*[ca.vec(e) for g, e, lo, hi in family(x) if g == group])])


def _step(dyn, q0, loc, dx, dz):
    """Local variables of a step from the start pose to the base moved by (dx, dz), feet with it."""
    nq = dyn.layout.nq
    ix, iz = dyn.layout.q_names.index("base_x"), dyn.layout.q_names.index("base_z")
    w = np.zeros(loc.shape[0])
    w[:nq] = q0
    w[2 * nq:3 * nq] = q0
    w[2 * nq + ix] += dx
    w[2 * nq + iz] += dz
    return w


@pytest.mark.parametrize("mode", ["sagittal", "3d"])
def test_a_foot_skimming_along_the_slope_breaks_the_swing_row_and_one_lifting_at_the_slope_meets_it(mode):
    from planner.constraints import swing_rows

    dyn, q0, loc, x, sc = _interval(mode)
    f = _rows(loc, x, swing_rows, "swing")
    a = np.radians(10)
    t1 = np.array([np.cos(a), np.sin(a)])        # along the slope in x-z
    n = np.array([-np.sin(a), np.cos(a)])        # its normal
    d = 0.02
    at_rest = float(f(_step(dyn, q0, loc, 0.0, 0.0)))
    skim = float(f(_step(dyn, q0, loc, *(d * t1))))           # 2 cm along the surface, on it
    up = float(f(_step(dyn, q0, loc, *(d * n))))              # 2 cm off it along the normal
    lift = d * t1 + 0.5 * d * np.array([0.0, 1.0 / np.cos(a)])  # 2 cm along, 1 cm (normal) up: slope 0.5
    half = float(f(_step(dyn, q0, loc, *lift)))
    assert at_rest == pytest.approx(0.0, abs=1e-12)
    assert skim == pytest.approx(-(np.hypot(d, 1e-3 * sc.length) - 1e-3 * sc.length), rel=1e-6)
    assert up == pytest.approx(d / np.cos(a), rel=1e-6)      # the vertical gap of a point 2 cm off along the normal
    assert half < 0.0                                         # a 0.5 lift at a 1.0 rule: still too flat
    assert float(_rows(*_interval(mode, swing=0.4)[2:4], swing_rows, "swing")(_step(dyn, q0, loc, *lift))) > 0.0
    assert _interval(mode, swing=0.0)[3].settings.swing_clearance == 0.0
    assert not swing_rows(_interval(mode, swing=0.0)[3])


def test_the_base_band_rides_on_the_terrain():
    from planner.constraints import band_rows

    dyn, q0, loc, x, sc = _interval("sagittal", "slope:10,-1")
    f = _rows(loc, x, band_rows, "band")
    lo, hi = x.band
    rel0 = float(f(_step(dyn, q0, loc, 0.0, 0.0)))
    assert lo < rel0 < hi and hi - lo == pytest.approx(2 * x.settings.height_band)
    g = np.tan(np.radians(10))
    assert float(f(_step(dyn, q0, loc, 2.0, 2.0 * g))) == pytest.approx(rel0, abs=1e-9)  # 2 m on, as high above it
    assert float(f(_step(dyn, q0, loc, 3.0, 0.0))) < lo      # the start's height 3 m on: below the slope
    assert not band_rows(_interval("sagittal", "flat")[3])    # flat ground: the variables' bounds do it
    st = _interval("sagittal", "stairs:0.3,0.5,0.5,4")[3]    # a rise over the base's band: the band takes it too
    assert st.band[1] - st.band[0] == pytest.approx(2 * (st.settings.height_band + 0.3))


def _margin(traj: Trajectory, a: float) -> np.ndarray:
    """gap_k + gap_k+1 - a x tangential travel per step and contact (m), on a slope in the x-z plane."""
    T = traj.terrain_model()
    P = traj.contact_pos
    gap = P[:, :, 2] - T.heights_np(P[:, :, 0], P[:, :, 1])
    d = np.diff(P, axis=0)
    ang = np.radians(T.angle_deg)
    on = P[1:, :, 0] > T.x0                                  # past the foot of the slope: its tangent
    tx = np.where(on, np.cos(ang), 1.0)
    tz = np.where(on, np.sin(ang), 0.0)
    travel = np.abs(d[:, :, 0] * tx + d[:, :, 2] * tz)
    return gap[:-1] + gap[1:] - a * travel


def test_a_slope_plan_with_swing_clearance_lifts_its_feet(tmp_path, _private_dynamics_cache):
    """A real solve: the Finger Runner 0.5 m up 10 degrees with swing_clearance 1 converges, and no foot
    travels along the slope over a step by more than its two heights above it (to the smoothing's 1 mm
    x L and IPOPT's tolerance); the base stays in its band above the slope."""
    from planner.plan import plan
    from planner.settings import PlanSettings
    from urdf_io import load_character

    s = PlanSettings(distance=0.5, nodes=30, terrain=parse_terrain("slope:10,-0.5"), max_loading_rate=None,
                     swing_clearance=1.0)
    res = plan(load_character("finger_runner"), s, tmp_path, quiet=True)
    assert res.converged, (res.status, res.report["within_tolerance"])
    traj = Trajectory.load(tmp_path / "trajectory.npz")
    assert res.report["settings"]["swing_clearance"] == 1.0
    assert _margin(traj, 1.0).min() > -2e-3 * 0.5            # the norm's smoothing: at most d = 1e-3 L
    above = traj.base_pos[:, 2] - traj.terrain_model().heights_np(traj.base_pos[:, 0], traj.base_pos[:, 1])
    assert np.ptp(above) <= 2 * s.height_band + 1e-6


def test_swing_clearance_from_the_command_line_and_the_character_file(tmp_path):
    from gaitforge.cli import build_parser
    from gaitforge.cmd_plan import settings_from_args
    from planner.errors import PlannerInputError
    from planner.settings import PlanSettings
    from urdf_io import characters_dir, load_character
    from urdf_io.errors import CharacterFileError
    from urdf_io.writer import character_toml

    runner = load_character("finger_runner")
    ap = build_parser()
    assert settings_from_args(runner, ap.parse_args(["plan", "finger_runner"])).swing_clearance == 0.0
    assert settings_from_args(runner, ap.parse_args(["plan", "finger_runner", "--swing-clearance", "1"])).swing_clearance == 1.0
    with pytest.raises(PlannerInputError, match="--swing-clearance"):
        PlanSettings(swing_clearance=-0.5).validate()
    src = characters_dir() / "finger_runner" / "finger_runner.toml"
    text = src.read_text().replace('urdf = "', f'urdf = "{src.parent}/', 1)
    toml = tmp_path / "fr.toml"
    toml.write_text(text.replace("[planning]", "[planning]\nswing_clearance = 0.8", 1))
    m = load_character(toml)
    assert m.planning.swing_clearance == 0.8
    assert settings_from_args(m, ap.parse_args(["plan", str(toml)])).swing_clearance == 0.8
    assert settings_from_args(m, ap.parse_args(["plan", str(toml), "--swing-clearance", "0"])).swing_clearance == 0.0
    assert "swing_clearance = 0.8" in character_toml(m, "fr.urdf")
    assert "swing_clearance" not in character_toml(runner, "fr.urdf")
    toml.write_text(text.replace("[planning]", "[planning]\nswing_clearance = 30", 1))
    with pytest.raises(CharacterFileError, match="planning.swing_clearance"):
        load_character(toml)
