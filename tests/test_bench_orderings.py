"""The orderings benchmark (bench/orderings.py) times IPOPT's search direction from a real solve's log."""
from __future__ import annotations

import math

import bench.orderings as orderings


def test_orderings_times_a_real_fine_stage_per_iteration():
    m, s = orderings.settings_for(["finger_runner", "--cycle", "--nodes", "16"])
    assert s.task == "cycle" and s.nodes == 16
    ms = orderings.ms_per_iteration(m, s, 6, 3)          # QAMD, 3 iterations of the fine stage
    assert math.isfinite(ms) and 0 < ms < 5000
    m, r = orderings.settings_for(["finger_runner"])
    assert r.task == "reach" and r.nodes > 300          # 8 m within the speed limit: 316 nodes, not 150
