"""The obstacle mix of a building: its own weights of the movable kinds, within the fixed ranges."""

from __future__ import annotations

import numpy as np

from simulator.obstacles import OBSTACLE_WEIGHTS, obstacle_mix
from simulator.world import KINDS


def test_each_building_draws_its_own_obstacle_mix_within_the_fixed_ranges() -> None:
    mixes = [obstacle_mix(np.random.default_rng([s, 1])) for s in range(6)]
    assert len({tuple(sorted(m.items())) for m in mixes}) == 6
    for m in mixes:
        assert set(m) == set(OBSTACLE_WEIGHTS) and set(m) <= set(KINDS)
        assert all(lo <= m[k] <= hi for k, (lo, hi) in OBSTACLE_WEIGHTS.items())
