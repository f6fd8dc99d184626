"""sim_playback.contact_match: where a replay's contact loads part from the plan's."""
from __future__ import annotations

import numpy as np
import pytest

from sim_playback.contact_match import HOLD_S, agreement, mismatches, planned_at


def test_planned_force_is_the_steps_held_force():
    t_nodes = np.array([0.0, 0.02, 0.05])
    fn = np.array([[1.0, 0.0], [0.0, 2.0]])
    got = planned_at(np.array([0.0, 0.019, 0.02, 0.049, 0.06]), t_nodes, fn)
    assert np.array_equal(got[:, 0], [1, 1, 0, 0, 0]) and np.array_equal(got[:, 1], [0, 0, 2, 2, 2])


def test_a_late_touch_down_and_an_early_strike_are_named_in_time_order():
    t = np.arange(0, 0.2, 0.005)                                 # 200 Hz
    plan = np.zeros((len(t), 2))
    plan[(t >= 0.05) & (t < 0.15), 0] = 1.0                     # foot a loaded 50-150 ms
    sim = plan.copy()
    sim[(t >= 0.05) & (t < 0.08), 0] = 0.0                      # ... it lands 30 ms late
    sim[(t >= 0.10) & (t < 0.11), 1] = 0.8                      # foot b strikes for 10 ms, unplanned
    sim[(t >= 0.17) & (t < 0.175), 1] = 0.8                     # a 5 ms tap: shorter than HOLD_S, ignored
    found = mismatches(t, sim, plan, ("a", "b"))
    assert [(m.kind, m.contact) for m in found] == [("missing", "a"), ("unplanned", "b")]
    late, strike = found
    assert late.t == pytest.approx(0.05) and late.duration == pytest.approx(0.03)
    assert late.planned_bw == pytest.approx(1.0) and late.replay_bw == 0.0
    assert strike.duration == pytest.approx(HOLD_S) and "b at 0.100 s" in strike.describe()
    assert mismatches(t, sim, plan, ("a", "b"), until=0.04) == ()   # nothing before the cut-off
    # agreement: decided pairs (all here) that agree
    a = agreement(sim, plan)
    assert a == pytest.approx(1 - (6 + 2 + 1) / (2 * len(t)))
    assert agreement(plan, plan) == 1.0


def test_ramps_between_the_thresholds_are_not_mismatches():
    t = np.arange(0, 0.1, 0.005)
    plan = np.full((len(t), 1), 1.0)
    sim = np.full((len(t), 1), 0.2)                              # neither loaded nor unloaded
    assert mismatches(t, sim, plan, ("a",)) == ()
    assert np.isnan(agreement(sim, np.full_like(sim, 0.2)))
