"""The growing costmap of the live runner against one batch build over the same frames."""

from __future__ import annotations

import numpy as np
import pytest

from costmap.build import CostmapParams, build_costmap
from costmap.errors import CostmapError
from costmap.live.grow import GrowingCostmap
from tests.costmap.synthetic import drive, make_building


def _world_lookup(cm: object, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    g = cm.geometry  # type: ignore[attr-defined]
    r, c = g.world_to_cell(xs, ys)
    return cm.log_odds[r, c], cm.costs[r, c]  # type: ignore[attr-defined]


def test_growing_costmap_holds_the_batch_evidence_cell_for_cell() -> None:
    traj, p_go, _ = drive(make_building())
    params = CostmapParams()
    batch = build_costmap(traj, p_go, params)
    grow = GrowingCostmap(params, pad_m=0.5)  # a small pad: the grid must grow several times on the way
    for x, y, yaw, p in zip(traj.x, traj.y, traj.yaw, p_go, strict=True):
        grow.update(float(x), float(y), float(yaw), float(p))
    live = grow.costmap()
    assert live is not None and grow.grown >= 2
    rows, cols = np.nonzero(batch.observations > 0)
    xs, ys = batch.geometry.cell_to_world(rows, cols)
    lo, costs = _world_lookup(live, xs, ys)
    assert np.array_equal(lo, batch.log_odds[rows, cols])
    assert live.observations.sum() == batch.observations.sum()  # no evidence outside the batch grid either
    lethal = batch.costs[rows, cols] == 254
    assert lethal.any() and np.array_equal(costs[lethal], batch.costs[rows, cols][lethal])
    assert grow.builder is not None and grow.builder.frames == len(traj) and grow.builder.no_go == (p_go < 0.5).sum()


def test_growing_costmap_skips_unknown_poses_and_bounds_the_grid() -> None:
    grow = GrowingCostmap(CostmapParams(), pad_m=1.0)
    assert grow.update(float("nan"), 0.0, 0.0, 0.9) is True and grow.costmap() is None
    grow.update(0.0, 0.0, 0.0, 0.2)
    with pytest.raises(CostmapError, match="exceed"):
        grow.update(1e6, 1e6, 0.0, 0.9)
