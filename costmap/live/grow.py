"""A costmap that grows with the robot: :class:`~costmap.build.CostmapBuilder` on a grid enlarged as it drives.

A live run does not know its trajectory's extent in advance. The grid starts around the first pose and, whenever a
frame's evidence (:attr:`CostmapParams.margin_m` around the pose) would leave it, is enlarged by ``pad_m`` beyond
what is needed. Grids are aligned to whole cells of the world frame (cell ``i`` spans ``[i, i + 1) x resolution``),
as :meth:`GridGeometry.around` aligns them, so enlarging copies the log-odds and observation counts cell for cell:
the evidence is exactly what one batch build over the same frames would hold on the same cells.
"""

from __future__ import annotations

import math

from costmap.build import Costmap, CostmapBuilder, CostmapParams
from costmap.errors import CostmapError
from costmap.grid import GridGeometry

MAX_CELLS = 25_000_000


class GrowingCostmap:
    """Evidence frame by frame on a grid that grows (see the module docstring).

    Args:
        params: the costmap parameters.
        pad_m: room added beyond the needed extent when the grid is created or enlarged.
    """

    def __init__(self, params: CostmapParams, pad_m: float = 5.0) -> None:
        self.params = params
        self.pad_m = float(pad_m)
        self.builder: CostmapBuilder | None = None
        self.grown = 0

    @property
    def geometry(self) -> GridGeometry | None:
        return self.builder.geometry if self.builder is not None else None

    def _cells(self, lo: float, hi: float) -> tuple[int, int]:
        res = self.params.resolution
        i0 = math.floor(lo / res + 1e-9)
        return i0, max(1, math.ceil(hi / res - 1e-9) - i0)

    def _grid(self, x0: float, x1: float, y0: float, y1: float) -> GridGeometry:
        res = self.params.resolution
        c0, w = self._cells(x0, x1)
        r0, h = self._cells(y0, y1)
        if w * h > MAX_CELLS:
            raise CostmapError("grid", f"{w}x{h} cells at {res} m exceed {MAX_CELLS} cells (the robot drove "
                               f"{max(x1 - x0, y1 - y0):.0f} m)", "use a coarser --resolution")
        return GridGeometry(resolution=res, origin_x=round(c0 * res, 9), origin_y=round(r0 * res, 9), width=w,
                            height=h)

    def _ensure(self, x: float, y: float) -> None:
        m = self.params.margin_m
        if self.builder is None:
            r = m + self.pad_m
            self.builder = CostmapBuilder(self._grid(x - r, x + r, y - r, y + r), self.params)
            return
        g = self.builder.geometry
        gx1, gy1 = g.origin_x + g.width * g.resolution, g.origin_y + g.height * g.resolution
        if g.origin_x <= x - m and x + m <= gx1 and g.origin_y <= y - m and y + m <= gy1:
            return
        r = m + self.pad_m
        new = self._grid(min(g.origin_x, x - r), max(gx1, x + r), min(g.origin_y, y - r), max(gy1, y + r))
        old = self.builder
        builder = CostmapBuilder(new, self.params)
        dc = round((g.origin_x - new.origin_x) / g.resolution)
        dr = round((g.origin_y - new.origin_y) / g.resolution)
        builder.grid.log_odds[dr:dr + g.height, dc:dc + g.width] = old.grid.log_odds
        builder.grid.observations[dr:dr + g.height, dc:dc + g.width] = old.grid.observations
        builder.frames, builder.no_go = old.frames, old.no_go
        self.builder = builder
        self.grown += 1

    def update(self, x: float, y: float, yaw: float, p_go: float) -> bool:
        """Add one frame (a NaN pose or score adds nothing); returns whether it counts as GO."""
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw) and math.isfinite(p_go):
            self._ensure(x, y)
        if self.builder is None:
            return bool(p_go >= self.params.decision_threshold)
        return self.builder.update(x, y, yaw, p_go)

    def costmap(self) -> Costmap | None:
        """The costmap so far (None before the first frame with a pose)."""
        return self.builder.costmap() if self.builder is not None else None
