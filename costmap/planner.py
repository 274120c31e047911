"""A global planner on a costmap: A* or Dijkstra with ROS global_planner's cost model.

Cost of entering a cell (``global_planner`` ``PotentialCalculator::getCost``, defaults ``neutral_cost`` 50,
``cost_factor`` 3.0, ``lethal_cost`` 253): a costmap cost ``c`` below ``lethal_cost - 1`` costs
``min(neutral_cost + cost_factor * c, lethal_cost - 1)``; anything else is impassable, except unknown cells (255)
which cost ``lethal_cost - 1`` when ``allow_unknown`` is on (the default, as in global_planner). So lethal (254) and
inscribed (253) cells are never entered, and the planner prefers free cells (50) over inflated or unknown ones
(up to 252).

**Unknown space beside the path** (only when the plan may not enter unknown cells, ``allow_unknown=False``): the
planner moves the robot's centre on the inflated costmap, and unknown cells are not inflated, so a path through
observed cells could still put the robot's body over cells nobody observed, where an obstacle the camera never
looked at may stand (a forward camera sees ahead, not beside the robot). So a cell within
``unknown_clearance_m`` (default: the robot's inscribed radius, 0.18 m) of an unknown cell costs as a cell that
close to an obstacle would in costmap_2d (252, the most a passable cell costs; beyond it
``252 * exp(-unknown_cost_scaling * (d - unknown_clearance_m))``, the inflation layer's decay and default factor
10), without being impassable: the plan keeps to the middle of what the robot saw where it can, and may still pass
where the observed corridor is narrower than the robot. ``unknown_clearance_m=0`` turns this off.

The robot's own (start) cell counts as free unless it is lethal, as global_planner's ``clearRobotCell`` (the
robot stands there; ``clear_start=False`` refuses inscribed or unknown starts too). The search runs on the
8-connected grid: a step to a side neighbour costs 1 x the entered cell's cost, a diagonal
step sqrt(2) x (and is only taken when both cells beside it are passable: no cutting corners). Dijkstra expands
by path cost; A* adds the admissible, consistent heuristic ``neutral_cost * euclidean_distance_in_cells``,
so both return a path of the same (optimal) cost.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from costmap.errors import PlanError
from costmap.grid import GridGeometry
from costmap.inflation import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    CostArray,
    distance_to_lethal_cells,
)

ALGORITHMS = ("astar", "dijkstra")
_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class PlannerParams:
    """global_planner's cost parameters plus the search algorithm."""

    algorithm: str = "astar"
    neutral_cost: float = 50.0
    cost_factor: float = 3.0
    lethal_cost: int = 253
    allow_unknown: bool = True
    clear_start: bool = True  # global_planner's clearRobotCell: the robot's own cell is free unless lethal
    unknown_clearance_m: float = 0.18  # with allow_unknown off: cells this near unknown space cost as inscribed-near
    unknown_cost_scaling: float = 10.0  # costmap_2d's cost_scaling_factor for the decay beyond it

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise PlanError("algorithm", f"unknown algorithm {self.algorithm!r}",
                            f"use one of {', '.join(ALGORITHMS)}", reason="usage")
        if self.unknown_clearance_m < 0 or self.unknown_cost_scaling < 0:
            raise PlanError("planner", "need unknown_clearance_m >= 0 and unknown_cost_scaling >= 0",
                            "fix the planner parameters", reason="usage")
        if self.neutral_cost <= 0 or self.cost_factor < 0 or not 1 <= self.lethal_cost <= 255:
            raise PlanError("planner", "need neutral_cost > 0, cost_factor >= 0, 1 <= lethal_cost <= 255",
                            "fix the planner parameters", reason="usage")


@dataclass(frozen=True)
class Plan:
    """A planned path: cells from start to goal, their centres in metres, length and cost."""

    rows: npt.NDArray[np.intp]
    cols: npt.NDArray[np.intp]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    cell_costs: npt.NDArray[np.uint8]
    length_m: float
    cost: float  # the planner's path cost (sum of step length in cells x entered cell's cost)
    expanded: int
    algorithm: str

    @property
    def max_cell_cost(self) -> int:
        return int(self.cell_costs.max()) if self.cell_costs.size else 0


def unknown_proximity_costs(costs: CostArray, params: PlannerParams, resolution: float) -> npt.NDArray[np.float64]:
    """The cost a cell gets for being near unknown space (see the module docstring; 0 when off or far)."""
    unknown = costs == NO_INFORMATION
    if params.allow_unknown or params.unknown_clearance_m <= 0 or not unknown.any():
        return np.zeros(costs.shape)
    d = distance_to_lethal_cells(unknown) * resolution
    r = params.unknown_clearance_m
    near = np.where(d <= r, float(MAX_NON_OBSTACLE),
                    np.floor(MAX_NON_OBSTACLE * np.exp(-params.unknown_cost_scaling * (d - r))))
    return np.where(unknown, 0.0, near)


def traversal_costs(costs: CostArray, params: PlannerParams, resolution: float = 0.05) -> npt.NDArray[np.float64]:
    """Cost of entering each cell (``inf`` where impassable) on a grid of ``resolution`` metres."""
    c = np.maximum(costs.astype(np.float64), unknown_proximity_costs(costs, params, resolution))
    out = np.minimum(c * params.cost_factor + params.neutral_cost, params.lethal_cost - 1.0)
    passable = costs < params.lethal_cost - 1
    if params.allow_unknown:
        passable |= costs == NO_INFORMATION
    return np.where(passable, out, np.inf)


def _describe(cost: int) -> str:
    if cost == LETHAL_OBSTACLE:
        return "a lethal cell (cost 254)"
    if cost == INSCRIBED_INFLATED_OBSTACLE:
        return "an inscribed cell (cost 253: the robot would touch an obstacle)"
    if cost == NO_INFORMATION:
        return "an unknown cell (cost 255, and unknown space is not allowed)"
    return f"an impassable cell (cost {cost})"


def plan_path(costs: CostArray, geometry: GridGeometry, start: tuple[float, float], goal: tuple[float, float],
              params: PlannerParams | None = None) -> Plan:
    """Plan from ``start`` to ``goal`` (world metres) on ``costs``.

    Raises:
        PlanError: start or goal outside the map or in an impassable cell, or no route (``reason`` says which).
    """
    params = params or PlannerParams()
    if costs.shape != geometry.shape:
        raise PlanError("costmap", f"array {costs.shape} does not match the grid {geometry.shape}",
                        "re-create the costmap", reason="usage")
    ends: list[tuple[int, int]] = []
    for name, (wx, wy) in (("start", start), ("goal", goal)):
        r, c = geometry.world_to_cell(wx, wy)
        row, col = int(r), int(c)
        if not geometry.contains(row, col):
            x1 = geometry.origin_x + geometry.width * geometry.resolution
            y1 = geometry.origin_y + geometry.height * geometry.resolution
            raise PlanError(f"{name} ({wx:g}, {wy:g})",
                            f"outside the map (x {geometry.origin_x:g}..{x1:g}, y {geometry.origin_y:g}..{y1:g} m)",
                            f"pick a {name} inside the map", reason="outside")
        ends.append((row, col))
    step = traversal_costs(costs, params, geometry.resolution)
    for name, (row, col) in zip(("start", "goal"), ends, strict=True):
        cleared = name == "start" and params.clear_start and costs[row, col] != LETHAL_OBSTACLE
        if not math.isfinite(step[row, col]) and not cleared:
            wx, wy = start if name == "start" else goal
            raise PlanError(f"{name} ({wx:g}, {wy:g})", f"lies in {_describe(int(costs[row, col]))}",
                            f"move the {name} into free space", reason=f"{name}_blocked")
    path, total, expanded = _search(step, ends[0], ends[1], params)
    if path is None:
        raise PlanError(f"goal ({goal[0]:g}, {goal[1]:g})",
                        "no free route from the start: every way is blocked by lethal or inscribed cells"
                        + ("" if params.allow_unknown else " or unknown space"),
                        "pick another goal" + ("" if params.allow_unknown else " or allow unknown space"),
                        reason="no_route")
    rows = np.array([p[0] for p in path], np.intp)
    cols = np.array([p[1] for p in path], np.intp)
    x, y = geometry.cell_to_world(rows, cols)
    steps = np.hypot(np.diff(rows), np.diff(cols))
    return Plan(rows=rows, cols=cols, x=x, y=y, cell_costs=costs[rows, cols].astype(np.uint8),
                length_m=float(steps.sum() * geometry.resolution), cost=total, expanded=expanded,
                algorithm=params.algorithm)


def plan_with_fallback(costs: CostArray, geometry: GridGeometry, start: tuple[float, float],
                       goal: tuple[float, float], params: PlannerParams) -> tuple[Plan | None, str | None, str | None]:
    """Plan with ``params``; if observed cells hold no route, plan through unknown space as global_planner would.

    Returns:
        ``(plan, note, error)``: the plan or None, a note when the fallback was used, the error when none was found.
    """
    try:
        return plan_path(costs, geometry, start, goal, params), None, None
    except PlanError as err:
        if params.allow_unknown or err.reason not in ("no_route", "start_blocked", "goal_blocked"):
            return None, None, str(err)
        try:
            plan = plan_path(costs, geometry, start, goal, replace(params, allow_unknown=True))
        except PlanError as err2:
            return None, None, str(err2)
        why = "observed cells hold no route" if err.reason == "no_route" else f"the {err.thing} {err.problem}"
        return plan, f"through unknown space: {why}", None


def _search(step: npt.NDArray[np.float64], start: tuple[int, int], goal: tuple[int, int],
            params: PlannerParams) -> tuple[list[tuple[int, int]] | None, float, int]:
    """Best-first search on a grid padded with an impassable border (so no bounds checks in the loop)."""
    h, w = step.shape
    W = w + 2
    padded = np.full((h + 2, W), np.inf)
    padded[1:-1, 1:-1] = step
    cell_cost: list[float] = padded.reshape(-1).tolist()
    s = (start[0] + 1) * W + start[1] + 1
    g = (goal[0] + 1) * W + goal[1] + 1
    # (offset, step length, the two side cells a diagonal step passes between; 0 for side steps)
    moves = [(-W - 1, _SQRT2, -W, -1), (-W, 1.0, 0, 0), (-W + 1, _SQRT2, -W, 1), (-1, 1.0, 0, 0), (1, 1.0, 0, 0),
             (W - 1, _SQRT2, W, -1), (W, 1.0, 0, 0), (W + 1, _SQRT2, W, 1)]
    use_h = params.algorithm == "astar"
    hn = params.neutral_cost
    gr, gc = divmod(g, W)

    def heuristic(n: int) -> float:
        if not use_h:
            return 0.0
        r, c = divmod(n, W)
        return hn * math.hypot(r - gr, c - gc)

    best: dict[int, float] = {s: 0.0}
    parent: dict[int, int] = {}
    done: set[int] = set()
    heap: list[tuple[float, float, int]] = [(heuristic(s), 0.0, s)]
    expanded = 0
    inf = math.inf
    while heap:
        _, cost, n = heapq.heappop(heap)
        if n in done:
            continue
        done.add(n)
        expanded += 1
        if n == g:
            path = [n]
            while path[-1] != s:
                path.append(parent[path[-1]])
            path.reverse()
            return [(p // W - 1, p % W - 1) for p in path], cost, expanded
        for off, length, side_a, side_b in moves:
            m = n + off
            c = cell_cost[m]
            if c == inf or m in done:
                continue
            if side_a and (cell_cost[n + side_a] == inf or cell_cost[n + side_b] == inf):
                continue  # no cutting corners between impassable cells
            nc = cost + length * c
            if nc < best.get(m, inf):
                best[m] = nc
                parent[m] = n
                heapq.heappush(heap, (nc + heuristic(m), nc, m))
    return None, inf, expanded
