"""planner.loads: peak normal force, loading rate, duty factor per contact, and time airborne."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from plan_support import make_traj, quad
from planner.dynamics import GRAVITY, get_dynamics
from planner.loads import contact_loads


def _synthetic(fz_bw, h, ft=None):
    """A still quad plan whose feet carry the normal forces ``fz_bw`` (N x 4, body weights)."""
    m = quad()
    lay = get_dynamics(m, "sagittal").layout
    fz_bw = np.asarray(fz_bw, dtype=float)
    N = len(h)
    q = np.zeros((N + 1, lay.nq))
    q[:, 1] = 0.4
    F = np.zeros((N, 4, 3))
    F[:, :, 2] = fz_bw * m.total_mass * GRAVITY
    if ft is not None:
        F[:, :, 0] = ft
    return make_traj(m, "sagittal", np.concatenate([[0.0], np.cumsum(h)]), q, np.zeros_like(q),
                     np.zeros((N, lay.nj)), F)


def test_a_hand_made_force_profile():
    h = np.array([0.01, 0.02, 0.01, 0.01, 0.02, 0.01, 0.03])
    lf = [0.0, 1.0, 3.0, 2.0, 0.5, 0.0, 0.0]      # body weights
    rf = [0.0, 0.0, 0.0, 0.04, 0.06, 1.0, 0.0]     # 0.04 is below the 5% threshold, 0.06 above
    fz = np.zeros((7, 4))
    fz[:, 0], fz[:, 1] = lf, rf
    loads = contact_loads(_synthetic(fz, h, ft=50.0))      # tangential force does not count
    a, b = loads.contact("lf_foot"), loads.contact("rf_foot")
    T = h.sum()
    assert a.peak_normal_bw == pytest.approx(3.0) and a.peak_normal_t == pytest.approx(0.03)
    # rises: 0->1 over (0.01+0.02)/2, 1->3 over (0.02+0.01)/2 = 133.3 bw/s; falls: 3->2 over 0.01 = 100,
    # 2->0.5 over 0.015 = 100, 0.5->0 over 0.015 = 33.3
    assert a.peak_loading_rate_bw_per_s == pytest.approx(2.0 / 0.015)
    assert a.peak_unloading_rate_bw_per_s == pytest.approx(100.0)
    assert a.duty_factor == pytest.approx((0.02 + 0.01 + 0.01 + 0.02) / T)
    assert a.mean_loaded_bw == pytest.approx((1.0 * 0.02 + 3.0 * 0.01 + 2.0 * 0.01 + 0.5 * 0.02) / 0.06)
    assert b.duty_factor == pytest.approx((0.02 + 0.01) / T)
    assert b.peak_loading_rate_bw_per_s == pytest.approx(0.94 / 0.015)
    # airborne: steps 0 and 6 (nothing above 5%)
    assert loads.airborne_fraction == pytest.approx((0.01 + 0.03) / T)
    assert loads.contact("lh_foot").duty_factor == 0.0 and loads.contact("lh_foot").peak_normal_bw == 0.0
    assert loads.peak_normal_bw == pytest.approx(3.0)
    assert loads.end_flight_s == pytest.approx(0.03)          # the last step: nothing loaded
    assert loads.end_base_vz == 0.0


def test_a_plan_that_ends_falling_shows_its_final_flight():
    h = np.full(6, 0.02)
    fz = np.zeros((6, 4))
    fz[:3] = 0.25
    traj = _synthetic(fz, h)
    iz = traj.q_names.index("base_z")
    qd = traj.qd.copy()
    qd[-1, iz] = -1.5
    loads = contact_loads(replace(traj, qd=qd))
    assert loads.end_flight_s == pytest.approx(0.06) and loads.end_base_vz == pytest.approx(-1.5)
    assert contact_loads(_synthetic(np.full((6, 4), 0.25), h)).end_flight_s == 0.0
    assert json.loads(json.dumps(loads.to_dict()))["end_flight_s"] == pytest.approx(0.06)


def test_standing_still_on_four_feet_is_never_airborne():
    fz = np.full((5, 4), 0.25)
    loads = contact_loads(_synthetic(fz, np.full(5, 0.02)))
    assert loads.airborne_fraction == 0.0
    assert all(c.duty_factor == pytest.approx(1.0) and c.peak_loading_rate_bw_per_s == pytest.approx(0.0)
               for c in loads.contacts)
    assert loads.peak_normal_bw == pytest.approx(0.25)


def test_threshold_and_body_weight_scale():
    fz = np.zeros((4, 4))
    fz[:, 0] = [0.1, 0.1, 0.3, 0.3]
    traj = _synthetic(fz, np.full(4, 0.02))
    assert contact_loads(traj, threshold_bw=0.2).contact("lf_foot").duty_factor == pytest.approx(0.5)
    assert contact_loads(traj).contact("lf_foot").duty_factor == pytest.approx(1.0)
    heavy = replace(traj, mass=2 * traj.mass)          # same newtons, twice the weight
    assert contact_loads(heavy).peak_normal_bw == pytest.approx(0.15)


def test_a_cycle_counts_the_change_from_its_last_step_to_its_first():
    fz = np.zeros((4, 4))
    fz[:, 0] = [2.0, 1.0, 0.0, 0.0]                 # the rise 0 -> 2 happens across the loop
    traj = _synthetic(fz, np.full(4, 0.02))
    assert contact_loads(traj).contact("lf_foot").peak_loading_rate_bw_per_s == pytest.approx(0.0)
    assert contact_loads(replace(traj, task="cycle")).contact("lf_foot").peak_loading_rate_bw_per_s == \
        pytest.approx(100.0)


def test_to_dict_is_strict_json():
    fz = np.zeros((3, 4))
    fz[1, 2] = 1.0
    d = contact_loads(_synthetic(fz, np.full(3, 0.02))).to_dict()
    back = json.loads(json.dumps(d, allow_nan=False))
    assert set(back["contacts"]) == {"lf_foot", "rf_foot", "lh_foot", "rh_foot"}
    assert back["contacts"]["lh_foot"]["peak_normal_bw"] == pytest.approx(1.0)
    assert back["airborne_fraction"] == pytest.approx(2 / 3)


def test_on_a_slope_the_load_is_the_force_along_the_surface_normal():
    """A 20 degree slope: a foot pushed 1 body weight along the normal (F_z = cos 20 bw) and one pushed
    straight up with 1 bw (normal part cos 20 bw): loads, duty and the gait diagram use the normal."""
    from planner.terrain import Terrain
    from sim_playback.plots import gait_diagram

    a = np.radians(20.0)
    traj = _synthetic(np.zeros((4, 4)), np.full(4, 0.02))
    slope = Terrain(kind="slope", angle_deg=20.0, x0=-10.0)
    n = np.array([-np.sin(a), 0.0, np.cos(a)])            # rises with x: the normal leans back
    mg = traj.mass * GRAVITY
    F = np.zeros_like(traj.contact_force)
    F[:, 0] = n * mg
    F[:, 1, 2] = mg
    F[0, 2] = n * 0.048 * mg / np.cos(a)                  # F_z 0.048 bw: under the 0.05 threshold; F_n 0.051
    traj = replace(traj, terrain=slope.to_json(), contact_force=F)
    loads = contact_loads(traj)
    assert loads.contact("lf_foot").peak_normal_bw == pytest.approx(1.0, abs=1e-6)
    assert loads.contact("rf_foot").peak_normal_bw == pytest.approx(np.cos(a), abs=1e-6)
    assert loads.contact(traj.contact_names[2]).peak_normal_bw == pytest.approx(0.048 / np.cos(a), abs=1e-6)
    assert loads.contact(traj.contact_names[2]).duty_factor == pytest.approx(0.25)
    assert gait_diagram(traj)[:, :2].all() and not gait_diagram(traj)[:, 3].any()
    # flat ground: F_z exactly, as before
    flat = contact_loads(replace(traj, terrain=Terrain().to_json()))
    assert flat.contact("lf_foot").peak_normal_bw == pytest.approx(np.cos(a))
    assert flat.contact(traj.contact_names[2]).duty_factor == 0.0
