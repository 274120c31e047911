"""Where a NO GO frame puts its obstacle: what one NO GO view says, and no more.

A view is NO GO when something blocks the robot's footprint within the look-ahead: *an obstacle lies somewhere in
the rectangle* ``0 <= u <= L``, ``|v| <= w_rule / 2`` ahead (the paper's 1 m footprint; ``L`` = ``look_ahead_m``,
``w_rule`` = ``nogo_width_m``, the labelling rule's width). It does not say where in it. Two projections:

- ``band`` (the default): obstacle evidence over a fixed band ``L - hit_depth <= u <= L`` of the robot's width. Where
  the obstacle is nearer (a robot that stopped 0.3 m before a box) the band lies behind it, on floor the camera
  never judged; the evaluation finds these false marks at the assumed depth.
- ``nearest``: the obstacle is the *nearest part of the rectangle not known to be free*. Free space is
  what GO frames saw (their footprints) and where the robot's body stood; a NO GO frame marks only the cells of
  the rectangle that are not free, from the nearest one to ``hit_depth`` beyond it. A robot driving up to a wall
  has freed the floor up to the wall with its GO frames, so the mark lands on the wall's face; a rectangle that is
  free everywhere (the obstacle was only at its edge, or the view was wrong) marks nothing. Cells known free are
  never marked, so the false marks of the band on driven-over floor are gone.

:func:`build_nearest` builds a whole trajectory in two passes (all free evidence first, then each NO GO frame
against it: the result does not depend on frame order); :func:`nearest_cells` serves one frame at a time against
the evidence so far (the replay and `gonogo-map live`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from costmap.grid import GridGeometry, IntArray, LogOddsGrid

FloatArray32 = npt.NDArray[np.float32]

PROJECTIONS = ("nearest", "band")


def nearest_cells(geometry: GridGeometry, log_odds: FloatArray32, x: float, y: float, yaw: float, look_ahead: float,
                  half_width: float, depth: float, start: float = 0.0) -> tuple[IntArray, IntArray]:
    """The cells a NO GO frame at ``(x, y, yaw)`` marks under the ``nearest`` projection (module docstring).

    A cell is known free where ``log_odds`` is below 0 (some free evidence outweighs the obstacle evidence);
    ``start`` is the nearest distance ahead considered.
    """
    rows, cols = geometry.rectangle_cells(x, y, yaw, (start, look_ahead), half_width)
    if rows.size == 0:
        return rows, cols
    keep = log_odds[rows, cols] >= 0
    rows, cols = rows[keep], cols[keep]
    if rows.size == 0:
        return rows, cols
    wx, wy = geometry.cell_to_world(rows, cols)
    u = (wx - x) * math.cos(yaw) + (wy - y) * math.sin(yaw)
    near = u <= float(u.min()) + depth + 1e-9
    return rows[near], cols[near]


def build_nearest(grid: LogOddsGrid, poses: Sequence[tuple[float, float, float]], go: Sequence[bool],
                  look_ahead: float, go_half_width: float, nogo_half_width: float, depth: float,
                  body_radius: float, free_footprint: bool) -> int:
    """Two passes over a trajectory into ``grid``: free evidence, then NO GO evidence; returns the NO GO frames
    that marked nothing (their rectangle was free everywhere)."""
    p = grid.params
    for (x, y, yaw), is_go in zip(poses, go, strict=True):
        if is_go:
            grid.miss(*grid.geometry.rectangle_cells(x, y, yaw, (0.0, look_ahead), go_half_width))
        if free_footprint and body_radius > 0:
            grid.add(*grid.geometry.disc_cells(x, y, body_radius), p.l_body)
    free_pass = grid.log_odds.copy()
    empty = 0
    for (x, y, yaw), is_go in zip(poses, go, strict=True):
        if is_go:
            continue
        rows, cols = nearest_cells(grid.geometry, free_pass, x, y, yaw, look_ahead, nogo_half_width, depth)
        if rows.size == 0:
            empty += 1
        grid.hit(rows, cols)
    return empty
