"""The drawing surface of a procedural building (:class:`Canvas`: kinds, heights and materials per cell), the
rectangles of its plan, and the material indices of its surfaces."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from simulator.world import F32, FLOOR, RESOLUTION, U8, WALL


@dataclass
class Canvas:
    """Mutable grids while a building is laid out."""

    nx: int
    ny: int
    ceiling: float
    kind: U8 = field(init=False)
    height: F32 = field(init=False)
    material: U8 = field(init=False)

    def __post_init__(self) -> None:
        self.kind = np.full((self.ny, self.nx), WALL, np.uint8)
        self.height = np.full((self.ny, self.nx), self.ceiling, np.float32)
        self.material = np.zeros((self.ny, self.nx), np.uint8)

    def sl(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
        ix0, ix1 = sorted((round(x0 / RESOLUTION), round(x1 / RESOLUTION)))
        iy0, iy1 = sorted((round(y0 / RESOLUTION), round(y1 / RESOLUTION)))
        return slice(max(iy0, 0), min(iy1, self.ny)), slice(max(ix0, 0), min(ix1, self.nx))

    def carve(self, x0: float, y0: float, x1: float, y1: float, floor_mat: int) -> None:
        s = self.sl(x0, y0, x1, y1)
        self.kind[s] = FLOOR
        self.height[s] = 0.0
        self.material[s] = floor_mat

    def solid(self, x0: float, y0: float, x1: float, y1: float, kind: int, h: float, mat: int,
              only_floor: bool = True) -> None:
        s = self.sl(x0, y0, x1, y1)
        sel = self.kind[s] == FLOOR if only_floor else np.ones_like(self.kind[s], bool)
        self.kind[s][sel] = kind
        self.height[s][sel] = h
        self.material[s][sel] = mat

    def disc(self, cx: float, cy: float, r: float, kind: int, h: float, mat: int) -> None:
        s = self.sl(cx - r, cy - r, cx + r, cy + r)
        yy, xx = np.mgrid[s[0], s[1]]
        inside = ((xx + 0.5) * RESOLUTION - cx) ** 2 + ((yy + 0.5) * RESOLUTION - cy) ** 2 <= r * r
        sel = inside & (self.kind[s] == FLOOR)
        self.kind[s][sel] = kind
        self.height[s][sel] = h
        self.material[s][sel] = mat

    def free_fraction(self, x0: float, y0: float, x1: float, y1: float) -> float:
        s = self.sl(x0, y0, x1, y1)
        k = self.kind[s]
        return float((k == FLOOR).mean()) if k.size else 0.0


@dataclass(frozen=True)
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0


WALL_T = 0.15  # wall thickness (m)
MARGIN = 0.3  # outer wall margin (m)


@dataclass(frozen=True)
class Mats:
    """The material index of each surface of a building (see :func:`_materials`)."""

    wall_corr: int
    wall_room: int
    floor_corr: int
    floor_room: int
    floor_hall: int
    ceiling: int
    door: int
    box: tuple[int, ...]
    furniture: tuple[int, ...]
    person: tuple[int, ...]
    bin: int
    fence: int
    cart: tuple[int, ...]


@dataclass(frozen=True)
class Plan:
    """Where a building's corridors, rooms and hall are (see :func:`_layout`)."""

    main: Rect
    verts: tuple[Rect, ...]
    rooms: tuple[Rect, ...]
    hall: Rect

    def lit_areas(self) -> tuple[list[tuple[float, float, float, float]], list[tuple[float, float, float, float]]]:
        """The corridors and the rooms and hall as ``(x0, y0, x1, y1)``: where the lamps go."""
        corridors = [(c.x0, c.y0, c.x1, c.y1) for c in (self.main, *self.verts)]
        rooms = [(r.x0, r.y0, r.x1, r.y1) for r in (*self.rooms, self.hall)]
        return corridors, rooms
