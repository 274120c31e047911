from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from costmap.build import CostmapParams, Trajectory, build_costmap
from costmap.errors import CostmapError
from costmap.make import resolve_recording
from costmap.planner import PlannerParams, plan_with_fallback
from tests.factories import make_dataset


def test_plan_falls_back_to_unknown_space_when_observed_cells_are_blocked() -> None:
    # a first pass along +x frees the corridor to x = 4; back at x = 0.5, five NO GO frames block it at 1.3..1.5 m
    # (the band projection: the nearest one marks nothing in a rectangle its GO frames saw free everywhere)
    xs = np.concatenate([np.arange(31) * 0.1, np.full(5, 0.5)])
    traj = Trajectory.from_arrays(xs, np.zeros_like(xs), np.zeros_like(xs))
    p_go = np.concatenate([np.full(31, 0.95), np.full(5, 0.05)])
    assert not build_costmap(traj, p_go, CostmapParams(projection="nearest")).lethal.any()
    cm = build_costmap(traj, p_go, CostmapParams())
    r, c = cm.geometry.world_to_cell(1.4, 0.0)
    assert cm.lethal[int(r), int(c)]
    known = PlannerParams(allow_unknown=False)
    plan, note, error = plan_with_fallback(cm.costs, cm.geometry, (0.0, 0.0), (3.0, 0.0), known)
    assert plan is not None and error is None
    assert note is not None and note == "through unknown space: observed cells hold no route"
    assert int(plan.cell_costs.max()) == 255  # the detour leaves the observed corridor
    direct, none, _ = plan_with_fallback(cm.costs, cm.geometry, (2.0, 0.0), (3.0, 0.0), known)
    assert direct is not None and none is None and int(direct.cell_costs.max()) < 253
    _, _, outside = plan_with_fallback(cm.costs, cm.geometry, (0.0, 0.0), (90.0, 0.0), known)
    assert outside is not None and "outside the map" in outside


def test_resolve_recording_by_id_or_name(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("alpha", "beta"), frames_per_recording=4)
    assert resolve_recording(ds.layout, "rec01000000").building == "beta"
    with pytest.raises(CostmapError, match="the name matches several recordings: rec00000000 \\(alpha\\)"):
        resolve_recording(ds.layout, "rec0.bag")
    single = make_dataset(tmp_path / "one", buildings=("alpha",), frames_per_recording=4)
    assert resolve_recording(single.layout, "rec0.bag").recording_id == "rec00000000"
