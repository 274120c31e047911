"""Procedural buildings: floor plans, obstacles, drop-offs, materials and lighting, and the GO / NO GO rule.

A :class:`Building` is a 2.5-D grid at :data:`RESOLUTION` m per cell in the building's map frame (``x`` right,
``y`` up, cell ``[iy, ix]`` covers ``origin + (ix, iy) * resolution``). Each cell has a :data:`KINDS` class, a surface
height (floor 0, obstacles their height, walls and closed doors the ceiling, drop-offs a negative height: the lower
floor or a stair tread) and a material. Materials are textures coloured from one per-building palette: walls,
floors, ceilings and every obstacle draw from the same few colours and patterns, so nothing but geometry separates an
obstacle from a wall or the floor. Palettes are indoor ones (a base hue per building, saturation 0.04-0.30):
buildings differ in tint, brightness and pattern, as real ones do, not in saturated colours of their own.

**The GO / NO GO rule** (:func:`footprint_clearance`, :func:`traversability`): a view is NO GO when any non-floor
cell (wall, door, box, furniture, person, bin, fence or drop) lies inside the robot's swept footprint ahead, the
rectangle from the robot centre to :data:`LOOKAHEAD_M` ahead and :data:`FOOTPRINT_WIDTH_M` wide; the reason is the
kind of the nearest such cell. Everything else is GO.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

RESOLUTION = 0.05  # m per cell
FOOTPRINT_WIDTH_M = 0.40  # Turtlebot 2 base is 0.354 m across; a little margin
LOOKAHEAD_M = 1.0  # look-ahead of the GO / NO GO rule, from the robot centre
ROBOT_RADIUS_M = 0.18
CAMERA_HEIGHT_M = 0.46
TEXTURE_SIZE = 64

FLOOR, WALL, DOOR, BOX, FURNITURE, PERSON, BIN, FENCE, DROP = range(9)
KINDS = ("floor", "wall", "door", "box", "furniture", "person", "bin", "fence", "drop")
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


# ------------------------------------------------------------------------------------------------------ generation


@dataclass
class _Canvas:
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
class _Rect:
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


_PATTERNS = ("tiles", "planks", "noise", "plain", "panels", "checker", "stripes")


def _palette(rng: np.random.Generator, n: int = 6) -> list[tuple[int, int, int]]:
    base = rng.random()
    out = []
    for i in range(n):
        hue = (base + rng.normal(0, 0.08) + (0.5 if i == n - 1 else 0.0)) % 1.0
        sat = rng.uniform(0.04, 0.30)  # indoor materials: greys, beiges and muted tints, not saturated colours
        val = rng.uniform(0.30, 0.92)
        r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
        out.append((round(b * 255), round(g * 255), round(r * 255)))
    return out


def _value_noise(rng: np.random.Generator, size: int, cells: int) -> F32:
    small = rng.random((cells, cells)).astype(np.float32)
    tiled = np.tile(small, (3, 3))
    big = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    out: F32 = np.asarray(big[size:2 * size, size:2 * size], np.float32)
    return out


def _texture(rng: np.random.Generator, pattern: str, color: tuple[int, int, int], accent: tuple[int, int, int]) -> U8:
    """A seamless ``TEXTURE_SIZE`` square texture (BGR uint8)."""
    t = TEXTURE_SIZE
    yy, xx = np.mgrid[0:t, 0:t]
    base = np.array(color, np.float32)
    acc = np.array(accent, np.float32)
    grain = (_value_noise(rng, t, 8) - 0.5) * 0.18 + (_value_noise(rng, t, 32) - 0.5) * 0.10
    mix = np.zeros((t, t), np.float32)
    shade = np.ones((t, t), np.float32) + grain
    if pattern == "tiles":
        n = int(rng.choice([2, 4]))
        p = t // n
        tile = (yy // p) * n + (xx // p)
        shade += rng.normal(0, 0.05, n * n).astype(np.float32)[tile]
        grout = ((xx % p) < 2) | ((yy % p) < 2)
        mix[grout] = 0.6
    elif pattern == "planks":
        n = int(rng.choice([4, 8]))
        p = t // n
        shade += rng.normal(0, 0.07, n).astype(np.float32)[yy // p]
        shade += (_value_noise(rng, t, 4)[yy % t, (xx * 4) % t] - 0.5) * 0.1
        mix[(yy % p) == 0] = 0.5
    elif pattern == "noise":
        shade += (_value_noise(rng, t, 4) - 0.5) * 0.35
    elif pattern == "panels":
        p = t // 2
        seam = ((xx % p) < 1) | ((yy % t) < 1)
        mix[seam] = 0.7
        shade += np.where((yy % t) < t // 2, 0.04, -0.04).astype(np.float32)
    elif pattern == "checker":
        p = t // 4
        mix[((xx // p) + (yy // p)) % 2 == 1] = 0.35
    elif pattern == "stripes":
        p = t // 8
        mix[(xx % p) < p // 2] = 0.55
    elif pattern == "bars":  # fences: vertical bars with a rail on top
        p = t // 8
        mix[(xx % p) < p // 2] = 0.75
        mix[yy > t - 6] = 0.0
        shade[(xx % p) < p // 2] *= 0.75
    elif pattern == "bands":  # people: legs, torso, head (v over 0..2 m)
        z = (yy.astype(np.float32) + 0.5) / t * 2.0
        mix[z < 0.85] = 1.0
        shade[z > 1.45] += 0.15
        shade += (_value_noise(rng, t, 4) - 0.5) * 0.2
    col = base[None, None, :] * (1 - mix[..., None]) + acc[None, None, :] * mix[..., None]
    col *= shade[..., None]
    out: U8 = np.clip(col, 0, 255).astype(np.uint8)
    return out


def _choose(rng: np.random.Generator, n: int) -> int:
    return int(rng.integers(0, n))


@dataclass
class _Looks:
    materials: list[Material] = field(default_factory=list)
    textures: list[U8] = field(default_factory=list)

    def add(self, rng: np.random.Generator, name: str, palette: list[tuple[int, int, int]], pattern: str | None = None,
            scale: tuple[float, float] = (0.6, 1.6), among: list[int] | None = None) -> int:
        choices = among if among else list(range(len(palette)))
        color = palette[choices[_choose(rng, len(choices))]]
        accent = palette[_choose(rng, len(palette))]
        if accent == color:
            accent = tuple(int(c * 0.7) for c in color)  # type: ignore[assignment]
        pat = pattern or _PATTERNS[_choose(rng, len(_PATTERNS))]
        self.materials.append(Material(name, pat, color, float(rng.uniform(*scale))))
        self.textures.append(_texture(rng, pat, color, accent))
        return len(self.materials) - 1


def generate_building(name: str, seed: int) -> Building:
    """Lay out one building: corridors, rooms, a hall, closed doors, obstacles, stairs down and a ledge.

    Args:
        name: Building name (the output folder name).
        seed: Everything about the building follows from it.

    Returns:
        The building.
    """
    rng = np.random.default_rng(seed)
    ceiling = float(rng.uniform(2.5, 3.0))
    W = float(rng.uniform(30.0, 40.0))
    H = float(rng.uniform(22.0, 28.0))
    cv = _Canvas(round(W / RESOLUTION), round(H / RESOLUTION), ceiling)
    palette = _palette(rng)
    looks = _Looks()
    # floors brighter than walls in one part of the building, darker in another: brightness alone says nothing
    by_lum = [int(i) for i in np.argsort([0.114 * b + 0.587 * g + 0.299 * r for b, g, r in palette])]
    dark, bright = by_lum[:3], by_lum[3:]
    if rng.random() < 0.5:
        dark, bright = bright, dark
    m_wall_corr = looks.add(rng, "wall", palette, among=dark)
    m_wall_room = looks.add(rng, "wall", palette, among=bright)
    m_floor_corr = looks.add(rng, "floor", palette, among=bright)
    m_floor_room = looks.add(rng, "floor", palette, among=dark)
    m_floor_hall = looks.add(rng, "floor", palette)
    m_ceiling = looks.add(rng, "ceiling", palette, pattern=str(rng.choice(["tiles", "plain", "panels"])))
    m_door = looks.add(rng, "door", palette, pattern="panels", scale=(2.0, 2.4))
    m_box = [looks.add(rng, "box", palette, scale=(0.4, 0.8)) for _ in range(2)]
    m_furn = [looks.add(rng, "furniture", palette, scale=(0.5, 1.2)) for _ in range(3)]
    m_person = [looks.add(rng, "person", palette, pattern="bands", scale=(2.0, 2.0)) for _ in range(3)]
    m_bin = looks.add(rng, "bin", palette, scale=(0.3, 0.8))
    m_fence = looks.add(rng, "fence", palette, pattern="bars", scale=(1.0, 1.0))
    cv.material[:] = m_wall_corr

    wall_t = 0.15
    margin = 0.3
    cw = float(rng.uniform(1.8, 2.8))
    yc = float(rng.uniform(0.38, 0.55)) * H
    main = _Rect(margin, yc, W - margin, yc + cw)
    n_vert = int(rng.integers(1, 3))
    xs = np.sort(rng.uniform(0.2, 0.8, n_vert)) * W
    if n_vert == 2 and xs[1] - xs[0] < 8:
        xs[1] = min(xs[0] + 10, W * 0.85)
    cw2 = float(rng.uniform(1.6, 2.4))
    verts = [_Rect(float(x), margin, float(x) + cw2, H - margin) for x in xs]

    # blocks between the corridors: below and above the main corridor, split by the vertical corridors
    edges = [margin, *[c for v in verts for c in (v.x0, v.x1)], W - margin]
    blocks: list[tuple[_Rect, str]] = []
    for i in range(0, len(edges), 2):
        x0, x1 = edges[i] + wall_t, edges[i + 1] - wall_t
        if x1 - x0 < 3.0:
            continue
        blocks.append((_Rect(x0, margin, x1, main.y0 - wall_t), "below"))
        blocks.append((_Rect(x0, main.y1 + wall_t, x1, H - margin), "above"))
    hall_i = int(np.argmax([b.w * b.h for b, _ in blocks]))

    for r in (main, *verts):
        cv.carve(r.x0, r.y0, r.x1, r.y1, m_floor_corr)

    rooms: list[_Rect] = []
    hall = blocks[hall_i][0]
    for i, (b, side) in enumerate(blocks):
        door_y = (b.y1 - 0.01, b.y1 + wall_t + 0.01) if side == "below" else (b.y0 - wall_t - 0.01, b.y0 + 0.01)
        if i == hall_i:
            cv.carve(b.x0, b.y0, b.x1, b.y1, m_floor_hall)
            ow = min(float(rng.uniform(3.0, 5.0)), b.w - 1.0)
            ox = float(rng.uniform(b.x0 + 0.5, b.x1 - ow - 0.5))
            cv.carve(ox, door_y[0], ox + ow, door_y[1], m_floor_hall)
            continue
        x = b.x0
        while x < b.x1 - 2.5:
            rw = float(rng.uniform(3.5, 6.5))
            x1 = min(x + rw, b.x1)
            if b.x1 - x1 < 3.0:
                x1 = b.x1
            room = _Rect(x, b.y0, x1, b.y1)
            cv.carve(room.x0, room.y0, room.x1, room.y1, m_floor_room)
            cv.solid(room.x0, room.y0, room.x1, room.y1, WALL, ceiling, m_wall_room, only_floor=False)
            cv.carve(room.x0 + wall_t / 2, room.y0, room.x1 - wall_t / 2, room.y1, m_floor_room)
            rooms.append(room)
            dw = 1.0
            dx = float(rng.uniform(room.x0 + 0.4, max(room.x0 + 0.5, room.x1 - dw - 0.4)))
            if rng.random() < 0.3:
                cv.solid(dx, door_y[0], dx + dw, door_y[1], DOOR, ceiling, m_door, only_floor=False)
            else:
                cv.carve(dx, door_y[0], dx + dw, door_y[1], m_floor_room)
            x = x1
    # room walls keep the room's wall material on the room side
    for r in rooms:
        s = cv.sl(r.x0 - wall_t, r.y0 - wall_t, r.x1 + wall_t, r.y1 + wall_t)
        sel = cv.kind[s] == WALL
        cv.material[s][sel] = m_wall_room

    # closed doors at corridor ends
    end_left = rng.random() < 0.5
    stairs_at_left = not end_left
    for v in verts:
        if rng.random() < 0.6:
            y_end = v.y1 if rng.random() < 0.5 else v.y0 - wall_t
            cv.solid(v.x0 + 0.2, y_end, v.x1 - 0.2, y_end + wall_t, DOOR, ceiling, m_door, only_floor=False)
    x_end = main.x0 - wall_t if end_left else main.x1
    cv.solid(x_end, main.y0 + 0.2, x_end + wall_t, main.y1 - 0.2, DOOR, ceiling, m_door, only_floor=False)

    # stairs down at the other end of the main corridor
    stair_len = float(rng.uniform(2.5, 3.5))
    tread, riser = 0.28, 0.17
    if stairs_at_left:
        sx0, sx1 = main.x0, main.x0 + stair_len
    else:
        sx0, sx1 = main.x1 - stair_len, main.x1
    s = cv.sl(sx0, main.y0, sx1, main.y1)
    ix = np.arange(s[1].start, s[1].stop)
    from_edge = ((sx1 - (ix + 0.5) * RESOLUTION) if stairs_at_left else ((ix + 0.5) * RESOLUTION - sx0))
    steps = np.minimum(np.floor(np.maximum(from_edge, 0) / tread) + 1, 11)
    cv.kind[s] = DROP
    cv.height[s] = (-riser * steps)[None, :].astype(np.float32)
    cv.material[s] = m_floor_corr

    # a ledge (atrium / loading-dock pit) in the hall
    lw = float(rng.uniform(2.5, min(4.5, hall.w - 3.0)))
    lh = float(rng.uniform(2.0, min(3.5, hall.h - 3.0)))
    lx = float(rng.uniform(hall.x0 + 1.2, hall.x1 - lw - 1.2))
    ly = float(rng.uniform(hall.y0 + 1.2, hall.y1 - lh - 1.2))
    depth = float(rng.uniform(1.0, 2.0))
    cv.solid(lx, ly, lx + lw, ly + lh, DROP, -depth, m_floor_hall)

    def obstacle(area: _Rect, pool: list[str]) -> None:
        kind_name = pool[_choose(rng, len(pool))]
        for _ in range(20):
            cx = float(rng.uniform(area.x0 + 0.4, area.x1 - 0.4))
            cy = float(rng.uniform(area.y0 + 0.4, area.y1 - 0.4))
            if cv.free_fraction(cx - 0.9, cy - 0.9, cx + 0.9, cy + 0.9) > 0.9:
                break
        else:
            return
        if kind_name == "box":
            a, b = rng.uniform(0.35, 0.8, 2)
            cv.solid(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2, BOX, float(rng.uniform(0.3, 0.8)),
                     m_box[_choose(rng, 2)])
        elif kind_name == "furniture":
            a, b = (rng.uniform(1.0, 1.8), rng.uniform(0.5, 0.9))
            if rng.random() < 0.5:
                a, b = b, a
            h = float(rng.choice([0.75, 0.8, 1.2, 1.8]))
            cv.solid(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2, FURNITURE, h, m_furn[_choose(rng, 3)])
        elif kind_name == "person":
            cv.disc(cx, cy, float(rng.uniform(0.18, 0.26)), PERSON, float(rng.uniform(1.55, 1.9)),
                    m_person[_choose(rng, 3)])
        elif kind_name == "bin":
            cv.disc(cx, cy, float(rng.uniform(0.18, 0.3)), BIN, float(rng.uniform(0.55, 0.95)), m_bin)
        elif kind_name == "fence":
            length = float(rng.uniform(1.0, 2.0))
            if rng.random() < 0.5:
                cv.solid(cx - length / 2, cy, cx + length / 2, cy + 0.06, FENCE, 1.0, m_fence)
            else:
                cv.solid(cx, cy - length / 2, cx + 0.06, cy + length / 2, FENCE, 1.0, m_fence)

    def corridor_obstacles(c: _Rect, horizontal: bool) -> None:
        length = c.w if horizontal else c.h
        for _ in range(max(1, int(length / 9))):
            t = float(rng.uniform(0.15, 0.85))
            kind_name = str(rng.choice(["box", "bin", "person", "fence", "furniture"]))
            if kind_name == "fence":  # a barrier across part of the corridor, from one wall
                span = (c.h if horizontal else c.w) * float(rng.uniform(0.45, 0.65))
                if horizontal:
                    x = c.x0 + t * c.w
                    y0 = c.y0 if rng.random() < 0.5 else c.y1 - span
                    cv.solid(x, y0, x + 0.06, y0 + span, FENCE, 1.0, m_fence)
                else:
                    y = c.y0 + t * c.h
                    x0 = c.x0 if rng.random() < 0.5 else c.x1 - span
                    cv.solid(x0, y, x0 + span, y + 0.06, FENCE, 1.0, m_fence)
                continue
            if horizontal:
                sub = _Rect(c.x0 + t * c.w - 1.0, c.y0, c.x0 + t * c.w + 1.0, c.y1)
            else:
                sub = _Rect(c.x0, c.y0 + t * c.h - 1.0, c.x1, c.y0 + t * c.h + 1.0)
            obstacle(sub, [kind_name])

    corridor_obstacles(main, True)
    for v in verts:
        corridor_obstacles(v, False)
    for _ in range(int(rng.integers(5, 9))):
        obstacle(hall, ["furniture", "person", "person", "box", "bin", "fence"])
    for r in rooms:
        for _ in range(int(rng.integers(1, 4))):
            obstacle(r, ["furniture", "furniture", "box", "bin", "person"])

    # lighting: ceiling lamps along corridors and on a grid in rooms and the hall
    lamps_xy: list[tuple[float, float]] = []
    spacing = float(rng.uniform(2.8, 4.0))
    for c in (main, *verts):
        horizontal = c.w > c.h
        n = int((c.w if horizontal else c.h) / spacing)
        for i in range(n):
            f = (i + 0.5) / n
            lamps_xy.append((c.x0 + f * c.w, (c.y0 + c.y1) / 2) if horizontal else ((c.x0 + c.x1) / 2, c.y0 + f * c.h))
    for r in (*rooms, hall):
        nx_l, ny_l = max(1, int(r.w / spacing)), max(1, int(r.h / spacing))
        for i in range(nx_l):
            for j in range(ny_l):
                lamps_xy.append((r.x0 + (i + 0.5) * r.w / nx_l, r.y0 + (j + 0.5) * r.h / ny_l))
    coarse = 4  # light computed every 4 cells, then resized
    gy, gx = np.mgrid[0:cv.ny:coarse, 0:cv.nx:coarse].astype(np.float32) * RESOLUTION
    field_ = np.zeros(gx.shape, np.float32)
    sigma = float(rng.uniform(1.6, 2.6))
    lamp_mask = np.zeros((cv.ny, cv.nx), bool)
    on = rng.random(len(lamps_xy)) > 0.15  # a few lamps are off
    for (lx_, ly_), lit in zip(lamps_xy, on, strict=True):
        if lit:
            field_ += np.exp(-((gx - lx_) ** 2 + (gy - ly_) ** 2) / (2 * sigma * sigma))
            s = cv.sl(lx_ - 0.3, ly_ - 0.3, lx_ + 0.3, ly_ + 0.3)
            lamp_mask[s] = True
    ambient = float(rng.uniform(0.35, 0.6))
    field_ = ambient + (1.2 - ambient) * field_ / max(float(field_.max()), 1e-6)
    light = cv2.resize(field_, (cv.nx, cv.ny), interpolation=cv2.INTER_LINEAR).astype(np.float32)
    light = light * float(rng.uniform(0.7, 1.05))
    # contact shadows: the floor darkens towards the base of every wall and obstacle (ambient occlusion)
    free = (cv.kind == FLOOR).astype(np.uint8)
    gap = cv2.distanceTransform(free, cv2.DIST_L2, 5) * RESOLUTION
    light[free > 0] *= (1.0 - 0.45 * np.exp(-gap[free > 0] / 0.12)).astype(np.float32)
    lower = float(rng.uniform(0.1, 0.4))  # lower levels are usually, not always, darker
    light[cv.kind == DROP] *= np.clip(1.0 + cv.height[cv.kind == DROP] * lower, 0.4, 1.0)

    temp = float(rng.uniform(-1, 1))
    tint = (1.0 - 0.12 * temp, 1.0, 1.0 + 0.12 * temp)  # B, G, R: warm (>0) or cool (<0) light
    ang = float(rng.uniform(0, 2 * math.pi))
    # how much light each kind of surface returns differs per building (glossy floor, matt walls, dark ceiling...)
    gains = (float(rng.uniform(0.7, 1.15)), float(rng.uniform(0.7, 1.15)), float(rng.uniform(0.55, 1.1)))

    # start poses: free cells well away from everything, in corridors and the hall
    occ = (cv.kind != FLOOR).astype(np.uint8)
    dist = cv2.distanceTransform((1 - occ).astype(np.uint8), cv2.DIST_L2, 5) * RESOLUTION
    cand = np.argwhere(dist > 0.7)
    pick = rng.choice(len(cand), size=min(16, len(cand)), replace=False)
    starts = tuple(
        (float((cand[p][1] + 0.5) * RESOLUTION), float((cand[p][0] + 0.5) * RESOLUTION),
         float(rng.uniform(-math.pi, math.pi)))
        for p in pick
    )
    return Building(
        name=name,
        seed=seed,
        resolution=RESOLUTION,
        origin=(0.0, 0.0),
        kind=cv.kind,
        height=cv.height,
        material=cv.material,
        materials=tuple(looks.materials),
        atlas=np.stack(looks.textures),
        light=light,
        lamps=lamp_mask,
        ceiling_height=ceiling,
        ceiling_material=m_ceiling,
        tint=tint,
        key_light=(math.cos(ang), math.sin(ang)),
        start_poses=starts,
        gains=gains,
    )
