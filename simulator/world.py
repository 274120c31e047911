"""Buildings as the simulator sees them, and the GO / NO GO rule (the generation is :mod:`simulator.floorplan`).

A :class:`Building` is a 2.5-D grid at :data:`RESOLUTION` m per cell in the building's map frame (``x`` right,
``y`` up, cell ``[iy, ix]`` covers ``origin + (ix, iy) * resolution``). Each cell has a :data:`KINDS` class, a surface
height (floor 0, obstacles their height, walls and closed doors the ceiling, drop-offs a negative height: the lower
floor or a stair tread) and a material. Materials are textures coloured from one per-building palette: walls,
floors, ceilings and every obstacle draw from the same few colours and patterns, so nothing but geometry separates an
obstacle from a wall or the floor; the one exception is the ``cart``, an obstacle from outside the building's
palette (saturated colours no other surface has). Each building draws its own mix of obstacle kinds
(:data:`OBSTACLE_WEIGHTS`). Palettes are indoor ones (a base hue per building, saturation 0.04-0.30):
buildings differ in tint, brightness and pattern, as real ones do, not in saturated colours of their own.

**The GO / NO GO rule** (:func:`footprint_clearance`, :func:`traversability`): a view is NO GO when any non-floor
cell (wall, door, box, furniture, person, bin, fence, cart or drop) lies inside the robot's swept footprint ahead, the
rectangle from the robot centre to :data:`LOOKAHEAD_M` ahead and :data:`FOOTPRINT_WIDTH_M` wide; the reason is the
kind of the nearest such cell. Everything else is GO.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

RESOLUTION = 0.05  # m per cell
FOOTPRINT_WIDTH_M = 0.40  # Turtlebot 2 base is 0.354 m across; a little margin
LOOKAHEAD_M = 1.0  # look-ahead of the GO / NO GO rule, from the robot centre
ROBOT_RADIUS_M = 0.18
CAMERA_HEIGHT_M = 0.46
TEXTURE_SIZE = 64

FLOOR, WALL, DOOR, BOX, FURNITURE, PERSON, BIN, FENCE, DROP, CART = range(10)
KINDS = ("floor", "wall", "door", "box", "furniture", "person", "bin", "fence", "drop", "cart")
REASON_CLEAR = "clear"

F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]


@dataclass(frozen=True)
class Material:
    """A surface: a palette colour, a pattern, and the texture's tile size in metres."""

    name: str
    pattern: str
    color_bgr: tuple[int, int, int]
    scale_m: float


@dataclass(frozen=True, eq=False)
class Building:
    """One building: the grid, its materials (``atlas[m]`` is material ``m``'s texture) and lighting."""

    name: str
    seed: int
    resolution: float
    origin: tuple[float, float]
    kind: U8  # [ny, nx] one of KINDS
    height: F32  # [ny, nx] surface height in m
    material: U8  # [ny, nx] index into materials
    materials: tuple[Material, ...]
    atlas: U8  # [n_materials, T, T, 3] BGR
    light: F32  # [ny, nx] illumination factor at floor level
    lamps: npt.NDArray[np.bool_]  # [ny, nx] ceiling lamp panels
    ceiling_height: float
    ceiling_material: int
    tint: tuple[float, float, float]  # BGR colour of the light
    key_light: tuple[float, float]  # unit direction used to shade vertical faces
    start_poses: tuple[tuple[float, float, float], ...] = field(default=())
    gains: tuple[float, float, float] = (1.0, 1.0, 0.8)  # light on floors and tops, vertical faces, the ceiling

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.kind.shape[0]), int(self.kind.shape[1])

    @property
    def size_m(self) -> tuple[float, float]:
        ny, nx = self.shape
        return nx * self.resolution, ny * self.resolution

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """``(iy, ix)`` of a map point (not clipped)."""
        return (math.floor((y - self.origin[1]) / self.resolution),
                math.floor((x - self.origin[0]) / self.resolution))

    def kind_at(self, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> U8:
        """Kinds at map points; points outside the grid count as wall."""
        ny, nx = self.shape
        ix = np.floor((x - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((y - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.full(ix.shape, WALL, np.uint8)
        out[inside] = self.kind[iy[inside], ix[inside]]
        return out

    def occupied(self) -> npt.NDArray[np.bool_]:
        """True where the robot cannot be: everything but floor (drops included)."""
        occ: npt.NDArray[np.bool_] = self.kind != FLOOR
        return occ


# ---------------------------------------------------------------------------------------------- the GO / NO GO rule

_FWD_STEP = 0.025
_LAT = np.linspace(-FOOTPRINT_WIDTH_M / 2, FOOTPRINT_WIDTH_M / 2, 9)


def footprint_clearance(
    building: Building, x: float, y: float, yaw: float, max_range: float = 15.0, width: float = FOOTPRINT_WIDTH_M
) -> tuple[float, int]:
    """Free distance ahead of the robot's footprint and what ends it.

    Args:
        building: The world.
        x: Robot centre, map frame (m).
        y: Robot centre, map frame (m).
        yaw: Heading (rad).
        max_range: How far to look (m).
        width: Footprint width (m).

    Returns:
        ``(distance, kind)``: the forward distance of the first non-floor cell inside the ``width``-wide strip
        ahead (``max_range`` and :data:`FLOOR` when the strip is free that far).
    """
    fwd = np.arange(0.0, max_range + 1e-9, _FWD_STEP)
    lat = _LAT * (width / FOOTPRINT_WIDTH_M)
    c, s = math.cos(yaw), math.sin(yaw)
    px = x + fwd[:, None] * c - lat[None, :] * s
    py = y + fwd[:, None] * s + lat[None, :] * c
    kinds = building.kind_at(px, py)
    blocked = kinds != FLOOR
    rows = np.flatnonzero(blocked.any(axis=1))
    if rows.size == 0:
        return max_range, FLOOR
    r = int(rows[0])
    row = kinds[r][blocked[r]]
    return float(fwd[r]), int(row[np.argmin(np.abs(lat[blocked[r]]))])


def traversability(building: Building, x: float, y: float, yaw: float) -> tuple[bool, str]:
    """The true label of a view from ``(x, y, yaw)``: ``(traversable, reason)`` (reason ``clear`` when GO)."""
    dist, kind = footprint_clearance(building, x, y, yaw, max_range=LOOKAHEAD_M)
    if kind == FLOOR or dist >= LOOKAHEAD_M:
        return True, REASON_CLEAR
    return False, KINDS[kind]
