from __future__ import annotations

import math

import numpy as np
import pytest

from costmap.errors import PlanError
from costmap.grid import GridGeometry
from costmap.inflation import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION
from costmap.planner import PlannerParams, plan_path, traversal_costs

G = GridGeometry(resolution=0.1, origin_x=0.0, origin_y=0.0, width=12, height=9)


def _centre(row: int, col: int) -> tuple[float, float]:
    x, y = G.cell_to_world(row, col)
    return float(x), float(y)


def _path_cost(costs: np.ndarray, rows: np.ndarray, cols: np.ndarray, params: PlannerParams) -> float:
    step = traversal_costs(costs, params, G.resolution)
    total = 0.0
    for i in range(1, len(rows)):
        length = math.hypot(rows[i] - rows[i - 1], cols[i] - cols[i - 1])
        assert length in (1.0, math.sqrt(2))  # 8-connected steps only
        total += length * step[rows[i], cols[i]]
    return total


def test_traversal_costs_follow_global_planner() -> None:
    costs = np.array([[0, 10, 67, 68, 251, 252, INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION]],
                     np.uint8)
    step = traversal_costs(costs, PlannerParams())
    assert step[0, :5].tolist() == [50.0, 80.0, 251.0, 252.0, 252.0]
    assert np.isinf(step[0, 5:8]).all() and step[0, 8] == 252.0
    assert np.isinf(traversal_costs(costs, PlannerParams(allow_unknown=False))[0, 8])


def test_with_unknown_space_forbidden_the_plan_keeps_the_robot_off_cells_nobody_observed() -> None:
    """An observed corridor 0.8 m wide between unknown space: a plan from edge to edge keeps to the middle, where
    no cell nobody observed lies within a robot radius (0.18 m) or the cost's decay beyond it; a corridor narrower
    than that is still passed; a plan allowed through unknown space is planned as before."""
    g = GridGeometry(resolution=0.05, origin_x=0.0, origin_y=0.0, width=60, height=20)
    costs = np.full(g.shape, NO_INFORMATION, np.uint8)
    costs[2:18, :] = 0  # rows 2..17 observed free

    def centre(row: int, col: int) -> tuple[float, float]:
        x, y = g.cell_to_world(row, col)
        return float(x), float(y)

    start, goal = centre(17, 0), centre(17, 59)  # at the corridor's edge, beside unknown row 18
    hug = plan_path(costs, g, start, goal, PlannerParams(allow_unknown=False, unknown_clearance_m=0.0))
    assert set(hug.rows.tolist()) == {17}  # straight along the edge, a cell from unknown space
    kept = plan_path(costs, g, start, goal, PlannerParams(allow_unknown=False))
    assert {8, 9, 10, 11} & set(kept.rows.tolist()) and int((kept.rows == 17).sum()) <= 2  # off the edge
    step = traversal_costs(costs, PlannerParams(allow_unknown=False), g.resolution)
    assert step[17, 30] == 252.0 and step[9, 30] < 252.0  # dearer near unknown space, not impassable
    assert int(np.argmin(step[2:18, 30])) + 2 in (9, 10)  # cheapest in the middle
    costs[2:12, :] = NO_INFORMATION  # a corridor 0.3 m wide: no cell keeps the clearance, the plan still passes
    narrow = plan_path(costs, g, centre(14, 0), centre(14, 59), PlannerParams(allow_unknown=False))
    assert narrow.rows.size >= 60
    free_to_cross = PlannerParams(allow_unknown=True)
    assert plan_path(costs, g, start, goal, free_to_cross).cost == plan_path(
        costs, g, start, goal, PlannerParams(allow_unknown=True, unknown_clearance_m=0.0)).cost


def test_astar_is_optimal_like_dijkstra_on_random_grids() -> None:
    rng = np.random.default_rng(7)
    for trial in range(12):
        costs = rng.choice(np.array([0, 0, 0, 40, 120, 200, 253, 254, 255], np.uint8), size=G.shape)
        costs[0, 0] = costs[-1, -1] = 0
        params = {a: PlannerParams(algorithm=a, allow_unknown=bool(trial % 2)) for a in ("astar", "dijkstra")}
        try:
            plans = {a: plan_path(costs, G, _centre(0, 0), _centre(8, 11), p) for a, p in params.items()}
        except PlanError as err:
            assert err.reason == "no_route"
            with pytest.raises(PlanError):
                plan_path(costs, G, _centre(0, 0), _centre(8, 11), params["dijkstra"])
            continue
        a, d = plans["astar"], plans["dijkstra"]
        assert a.cost == pytest.approx(d.cost, rel=1e-12)
        assert a.expanded <= d.expanded
        assert a.cost == pytest.approx(_path_cost(costs, a.rows, a.cols, params["astar"]), rel=1e-12)
        assert (a.rows[0], a.cols[0], a.rows[-1], a.cols[-1]) == (0, 0, 8, 11)


def test_plan_on_free_grid_is_the_octile_shortest_path() -> None:
    costs = np.zeros(G.shape, np.uint8)
    plan = plan_path(costs, G, _centre(0, 0), _centre(3, 10), PlannerParams(algorithm="dijkstra"))
    assert plan.cost == pytest.approx(50 * (7 + 3 * math.sqrt(2)))
    assert plan.length_m == pytest.approx(0.1 * (7 + 3 * math.sqrt(2)))
    assert plan.max_cell_cost == 0


def test_plan_goes_around_a_wall_and_prefers_cheap_cells() -> None:
    costs = np.zeros(G.shape, np.uint8)
    costs[:7, 5] = LETHAL_OBSTACLE
    costs[:7, 4] = costs[:7, 6] = INSCRIBED_INFLATED_OBSTACLE
    plan = plan_path(costs, G, _centre(0, 0), _centre(0, 11))
    assert plan.rows.max() >= 7  # around the end of the wall
    assert int(plan.cell_costs.max()) < INSCRIBED_INFLATED_OBSTACLE


def test_plan_does_not_cut_corners_between_blocked_cells() -> None:
    costs = np.zeros((2, 2), np.uint8)
    costs[0, 1] = costs[1, 0] = LETHAL_OBSTACLE
    g = GridGeometry(1.0, 0.0, 0.0, 2, 2)
    with pytest.raises(PlanError, match="no free route") as info:
        plan_path(costs, g, (0.5, 0.5), (1.5, 1.5))
    assert info.value.reason == "no_route"


def test_plan_errors_say_why() -> None:
    costs = np.zeros(G.shape, np.uint8)
    costs[4, 4] = LETHAL_OBSTACLE
    costs[4, 5] = INSCRIBED_INFLATED_OBSTACLE
    costs[2, 2] = NO_INFORMATION
    cases = [
        ((5.0, 0.05), _centre(1, 1), "outside", r"start \(5, 0.05\): outside the map \(x 0..1.2, y 0..0.9 m\)"),
        (_centre(4, 4), _centre(1, 1), "start_blocked", "lies in a lethal cell"),
        (_centre(1, 1), _centre(4, 5), "goal_blocked", "lies in an inscribed cell"),
    ]
    for start, goal, reason, message in cases:
        with pytest.raises(PlanError, match=message) as info:
            plan_path(costs, G, start, goal)
        assert info.value.reason == reason
    with pytest.raises(PlanError, match="unknown cell") as info:
        plan_path(costs, G, _centre(2, 2), _centre(1, 1), PlannerParams(allow_unknown=False, clear_start=False))
    assert info.value.reason == "start_blocked"
    # the robot's own cell is cleared unless lethal (global_planner's clearRobotCell)
    assert plan_path(costs, G, _centre(2, 2), _centre(1, 1), PlannerParams(allow_unknown=False)).rows[0] == 2
    assert plan_path(costs, G, _centre(4, 5), _centre(1, 1)).cols[0] == 5
    walled = np.zeros(G.shape, np.uint8)
    walled[:, 6] = LETHAL_OBSTACLE
    with pytest.raises(PlanError, match="no free route from the start") as info:
        plan_path(walled, G, _centre(1, 1), _centre(1, 10))
    assert info.value.reason == "no_route"
