"""Procedural buildings, step by step: materials, corridors and rooms, doors, stairs and a ledge, obstacles of the
building's own mix, lighting and start poses (:func:`generate_building`).

Every step draws from the building's generator in a fixed order, so a seed gives one building. The obstacle mix and
the carts' colours come from a second generator of the same seed, so they change nothing else.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field

import numpy as np

from simulator.lighting import lighting, start_poses
from simulator.textures import Looks, choose, palette
from simulator.world import (
    BIN,
    BOX,
    CART,
    DOOR,
    DROP,
    F32,
    FENCE,
    FLOOR,
    FURNITURE,
    PERSON,
    RESOLUTION,
    U8,
    WALL,
    Building,
)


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


#: The obstacle kinds a building may hold and, for each, its weight range: every building draws its own weights
#: (its own mix of obstacles) from these ranges, fixed before any model is scored (docs/crossval.md states the
#: shares of NO GO views they give). ``cart`` is the kind from outside the building's palette: a trolley, cart or
#: bright equipment brought in, coloured in saturated hues no other surface of the building has.
OBSTACLE_WEIGHTS: dict[str, tuple[float, float]] = {
    "box": (0.5, 1.5), "furniture": (0.5, 1.5), "person": (0.5, 1.5), "bin": (0.3, 1.0), "fence": (0.3, 1.0),
    "cart": (0.3, 0.8),
}
WALL_T = 0.15  # wall thickness (m)
MARGIN = 0.3  # outer wall margin (m)


@dataclass(frozen=True)
class _Mats:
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
class _Plan:
    """Where a building's corridors, rooms and hall are (see :func:`_layout`)."""

    main: _Rect
    verts: tuple[_Rect, ...]
    rooms: tuple[_Rect, ...]
    hall: _Rect

    def lit_areas(self) -> tuple[list[tuple[float, float, float, float]], list[tuple[float, float, float, float]]]:
        """The corridors and the rooms and hall as ``(x0, y0, x1, y1)``: where the lamps go."""
        corridors = [(c.x0, c.y0, c.x1, c.y1) for c in (self.main, *self.verts)]
        rooms = [(r.x0, r.y0, r.x1, r.y1) for r in (*self.rooms, self.hall)]
        return corridors, rooms


def _foreign_colour(rng: np.random.Generator, colours: list[tuple[int, int, int]]) -> tuple[int, int, int]:
    """A saturated colour whose hue is far from every palette colour's (BGR)."""
    hues = [colorsys.rgb_to_hsv(r / 255, g / 255, b / 255)[0] for b, g, r in colours]
    best, best_d = 0.0, -1.0
    for h in rng.random(12):
        d = min(min(abs(h - x), 1 - abs(h - x)) for x in hues)
        if d > best_d:
            best, best_d = float(h), d
    r, g, b = colorsys.hsv_to_rgb(best, float(rng.uniform(0.65, 0.95)), float(rng.uniform(0.55, 0.95)))
    return round(b * 255), round(g * 255), round(r * 255)


def _materials(rng: np.random.Generator, extra: np.random.Generator,
               colours: list[tuple[int, int, int]]) -> tuple[Looks, _Mats]:
    """Every surface's material, from the building's palette (floors brighter than walls in one part of the
    building, darker in another, so brightness alone says nothing), and the carts' from outside it."""
    looks = Looks()
    by_lum = [int(i) for i in np.argsort([0.114 * b + 0.587 * g + 0.299 * r for b, g, r in colours])]
    dark, bright = by_lum[:3], by_lum[3:]
    if rng.random() < 0.5:
        dark, bright = bright, dark
    wall_corr = looks.add(rng, "wall", colours, among=dark)
    wall_room = looks.add(rng, "wall", colours, among=bright)
    floor_corr = looks.add(rng, "floor", colours, among=bright)
    floor_room = looks.add(rng, "floor", colours, among=dark)
    floor_hall = looks.add(rng, "floor", colours)
    ceiling = looks.add(rng, "ceiling", colours, pattern=str(rng.choice(["tiles", "plain", "panels"])))
    door = looks.add(rng, "door", colours, pattern="panels", scale=(2.0, 2.4))
    box = tuple(looks.add(rng, "box", colours, scale=(0.4, 0.8)) for _ in range(2))
    furniture = tuple(looks.add(rng, "furniture", colours, scale=(0.5, 1.2)) for _ in range(3))
    person = tuple(looks.add(rng, "person", colours, pattern="bands", scale=(2.0, 2.0)) for _ in range(3))
    bin_ = looks.add(rng, "bin", colours, scale=(0.3, 0.8))
    fence = looks.add(rng, "fence", colours, pattern="bars", scale=(1.0, 1.0))
    foreign = [_foreign_colour(extra, colours) for _ in range(2)]
    cart = tuple(looks.add(extra, "cart", foreign, pattern=str(extra.choice(["plain", "stripes", "panels"])),
                           scale=(0.5, 1.0), among=[i]) for i in range(2))
    return looks, _Mats(wall_corr, wall_room, floor_corr, floor_room, floor_hall, ceiling, door, box, furniture,
                        person, bin_, fence, cart)


def _layout(rng: np.random.Generator, cv: _Canvas, W: float, H: float, m: _Mats) -> _Plan:
    """Carve the main corridor, one or two vertical corridors, the rooms (some behind closed doors) and the hall
    between them."""
    ceiling = cv.ceiling
    cw = float(rng.uniform(1.8, 2.8))
    yc = float(rng.uniform(0.38, 0.55)) * H
    main = _Rect(MARGIN, yc, W - MARGIN, yc + cw)
    n_vert = int(rng.integers(1, 3))
    xs = np.sort(rng.uniform(0.2, 0.8, n_vert)) * W
    if n_vert == 2 and xs[1] - xs[0] < 8:
        xs[1] = min(xs[0] + 10, W * 0.85)
    cw2 = float(rng.uniform(1.6, 2.4))
    verts = [_Rect(float(x), MARGIN, float(x) + cw2, H - MARGIN) for x in xs]

    # blocks between the corridors: below and above the main corridor, split by the vertical corridors
    edges = [MARGIN, *[c for v in verts for c in (v.x0, v.x1)], W - MARGIN]
    blocks: list[tuple[_Rect, str]] = []
    for i in range(0, len(edges), 2):
        x0, x1 = edges[i] + WALL_T, edges[i + 1] - WALL_T
        if x1 - x0 < 3.0:
            continue
        blocks.append((_Rect(x0, MARGIN, x1, main.y0 - WALL_T), "below"))
        blocks.append((_Rect(x0, main.y1 + WALL_T, x1, H - MARGIN), "above"))
    hall_i = int(np.argmax([b.w * b.h for b, _ in blocks]))

    for r in (main, *verts):
        cv.carve(r.x0, r.y0, r.x1, r.y1, m.floor_corr)

    rooms: list[_Rect] = []
    hall = blocks[hall_i][0]
    for i, (b, side) in enumerate(blocks):
        door_y = (b.y1 - 0.01, b.y1 + WALL_T + 0.01) if side == "below" else (b.y0 - WALL_T - 0.01, b.y0 + 0.01)
        if i == hall_i:
            cv.carve(b.x0, b.y0, b.x1, b.y1, m.floor_hall)
            ow = min(float(rng.uniform(3.0, 5.0)), b.w - 1.0)
            ox = float(rng.uniform(b.x0 + 0.5, b.x1 - ow - 0.5))
            cv.carve(ox, door_y[0], ox + ow, door_y[1], m.floor_hall)
            continue
        x = b.x0
        while x < b.x1 - 2.5:
            rw = float(rng.uniform(3.5, 6.5))
            x1 = min(x + rw, b.x1)
            if b.x1 - x1 < 3.0:
                x1 = b.x1
            room = _Rect(x, b.y0, x1, b.y1)
            cv.carve(room.x0, room.y0, room.x1, room.y1, m.floor_room)
            cv.solid(room.x0, room.y0, room.x1, room.y1, WALL, ceiling, m.wall_room, only_floor=False)
            cv.carve(room.x0 + WALL_T / 2, room.y0, room.x1 - WALL_T / 2, room.y1, m.floor_room)
            rooms.append(room)
            dw = 1.0
            dx = float(rng.uniform(room.x0 + 0.4, max(room.x0 + 0.5, room.x1 - dw - 0.4)))
            if rng.random() < 0.3:
                cv.solid(dx, door_y[0], dx + dw, door_y[1], DOOR, ceiling, m.door, only_floor=False)
            else:
                cv.carve(dx, door_y[0], dx + dw, door_y[1], m.floor_room)
            x = x1
    # room walls keep the room's wall material on the room side
    for r in rooms:
        s = cv.sl(r.x0 - WALL_T, r.y0 - WALL_T, r.x1 + WALL_T, r.y1 + WALL_T)
        sel = cv.kind[s] == WALL
        cv.material[s][sel] = m.wall_room
    return _Plan(main, tuple(verts), tuple(rooms), hall)


def _doors_stairs_ledge(rng: np.random.Generator, cv: _Canvas, plan: _Plan, m: _Mats) -> None:
    """Closed doors at corridor ends, stairs down at the other end of the main corridor, and a ledge (atrium or
    loading-dock pit) in the hall."""
    ceiling, main, hall = cv.ceiling, plan.main, plan.hall
    end_left = rng.random() < 0.5
    stairs_at_left = not end_left
    for v in plan.verts:
        if rng.random() < 0.6:
            y_end = v.y1 if rng.random() < 0.5 else v.y0 - WALL_T
            cv.solid(v.x0 + 0.2, y_end, v.x1 - 0.2, y_end + WALL_T, DOOR, ceiling, m.door, only_floor=False)
    x_end = main.x0 - WALL_T if end_left else main.x1
    cv.solid(x_end, main.y0 + 0.2, x_end + WALL_T, main.y1 - 0.2, DOOR, ceiling, m.door, only_floor=False)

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
    cv.material[s] = m.floor_corr

    lw = float(rng.uniform(2.5, min(4.5, hall.w - 3.0)))
    lh = float(rng.uniform(2.0, min(3.5, hall.h - 3.0)))
    lx = float(rng.uniform(hall.x0 + 1.2, hall.x1 - lw - 1.2))
    ly = float(rng.uniform(hall.y0 + 1.2, hall.y1 - lh - 1.2))
    depth = float(rng.uniform(1.0, 2.0))
    cv.solid(lx, ly, lx + lw, ly + lh, DROP, -depth, m.floor_hall)


class _Placer:
    """Puts one obstacle of a kind drawn from the building's own mix into a free spot of an area."""

    def __init__(self, rng: np.random.Generator, cv: _Canvas, m: _Mats, weights: dict[str, float]) -> None:
        self.rng, self.cv, self.m, self.weights = rng, cv, m, weights

    def pick(self, pool: list[str]) -> str:
        """A kind of ``pool`` (repeats weigh more), weighted by the building's mix."""
        w = np.array([self.weights.get(k, 1.0) for k in pool], np.float64)
        return pool[int(self.rng.choice(len(pool), p=w / w.sum()))]

    def place(self, area: _Rect, kind_name: str) -> None:
        rng, cv, m = self.rng, self.cv, self.m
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
                     m.box[choose(rng, len(m.box))])
        elif kind_name == "furniture":
            a, b = (rng.uniform(1.0, 1.8), rng.uniform(0.5, 0.9))
            if rng.random() < 0.5:
                a, b = b, a
            h = float(rng.choice([0.75, 0.8, 1.2, 1.8]))
            cv.solid(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2, FURNITURE, h,
                     m.furniture[choose(rng, len(m.furniture))])
        elif kind_name == "person":
            cv.disc(cx, cy, float(rng.uniform(0.18, 0.26)), PERSON, float(rng.uniform(1.55, 1.9)),
                    m.person[choose(rng, len(m.person))])
        elif kind_name == "bin":
            cv.disc(cx, cy, float(rng.uniform(0.18, 0.3)), BIN, float(rng.uniform(0.55, 0.95)), m.bin)
        elif kind_name == "fence":
            length = float(rng.uniform(1.0, 2.0))
            if rng.random() < 0.5:
                cv.solid(cx - length / 2, cy, cx + length / 2, cy + 0.06, FENCE, 1.0, m.fence)
            else:
                cv.solid(cx, cy - length / 2, cx + 0.06, cy + length / 2, FENCE, 1.0, m.fence)
        elif kind_name == "cart":
            a, b = rng.uniform(0.45, 0.7), rng.uniform(0.7, 1.1)
            if rng.random() < 0.5:
                a, b = b, a
            cv.solid(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2, CART, float(rng.uniform(0.85, 1.15)),
                     m.cart[choose(rng, len(m.cart))])

    def corridor(self, c: _Rect, horizontal: bool) -> None:
        """About one obstacle per 9 m of corridor; a fence is a barrier across part of it, from one wall."""
        rng = self.rng
        length = c.w if horizontal else c.h
        for _ in range(max(1, int(length / 9))):
            t = float(rng.uniform(0.15, 0.85))
            kind_name = self.pick(["box", "bin", "person", "fence", "furniture", "cart"])
            if kind_name == "fence":
                self.fence_across(c, horizontal, t)
                continue
            self.place(self.stretch(c, horizontal, t, 1.0), kind_name)

    @staticmethod
    def stretch(c: _Rect, horizontal: bool, t: float, half: float) -> _Rect:
        """The part of corridor ``c`` within ``half`` metres of the point at fraction ``t`` of its length."""
        if horizontal:
            return _Rect(c.x0 + t * c.w - half, c.y0, c.x0 + t * c.w + half, c.y1)
        return _Rect(c.x0, c.y0 + t * c.h - half, c.x1, c.y0 + t * c.h + half)

    def fence_across(self, c: _Rect, horizontal: bool, t: float) -> None:
        """A barrier across 45-65 % of corridor ``c`` from one wall, at fraction ``t`` of its length."""
        rng, cv = self.rng, self.cv
        span = (c.h if horizontal else c.w) * float(rng.uniform(0.45, 0.65))
        if horizontal:
            x = c.x0 + t * c.w
            y0 = c.y0 if rng.random() < 0.5 else c.y1 - span
            cv.solid(x, y0, x + 0.06, y0 + span, FENCE, 1.0, self.m.fence)
        else:
            y = c.y0 + t * c.h
            x0 = c.x0 if rng.random() < 0.5 else c.x1 - span
            cv.solid(x0, y, x0 + span, y + 0.06, FENCE, 1.0, self.m.fence)


def obstacle_mix(extra: np.random.Generator) -> dict[str, float]:
    """A building's own weights of the obstacle kinds (:data:`OBSTACLE_WEIGHTS`)."""
    return {k: float(extra.uniform(lo, hi)) for k, (lo, hi) in OBSTACLE_WEIGHTS.items()}


def _obstacles(rng: np.random.Generator, extra: np.random.Generator, cv: _Canvas, plan: _Plan, m: _Mats,
               weights: dict[str, float]) -> None:
    """Obstacles in the corridors, the hall (5-8) and every room (1-3), of the building's own mix of kinds; and in
    every building at least one cart (the kind from outside its palette) in the hall and one in the main corridor,
    one fence across a corridor and one bin in the main corridor."""
    placer = _Placer(rng, cv, m, weights)
    placer.place(plan.hall, "cart")
    t = float(rng.uniform(0.2, 0.8))
    c = plan.main
    placer.place(_Placer.stretch(c, True, t, 1.5), "cart")
    placer.corridor(plan.main, True)
    for v in plan.verts:
        placer.corridor(v, False)
    for _ in range(int(rng.integers(5, 9))):
        placer.place(plan.hall, placer.pick(["furniture", "person", "person", "box", "bin", "fence", "cart"]))
    for r in plan.rooms:
        for _ in range(int(rng.integers(1, 4))):
            placer.place(r, placer.pick(["furniture", "furniture", "box", "bin", "person"]))
    # Every building also has what a robot meets in its corridors even where its mix is light: one barrier
    # across a corridor (works, a queue, a closed-off stretch) and one bin standing in the main corridor. They
    # draw from ``extra`` last, so that everything else is where it was before they were added.
    last = _Placer(extra, cv, m, weights)
    corridors = [(plan.main, True)] + [(v, False) for v in plan.verts]
    fc, fh = corridors[int(extra.integers(len(corridors)))]
    last.fence_across(fc, fh, float(extra.uniform(0.25, 0.75)))
    last.place(_Placer.stretch(c, True, float(extra.uniform(0.15, 0.85)), 1.0), "bin")


def generate_building(name: str, seed: int) -> Building:
    """Lay out one building: corridors, rooms, a hall, closed doors, obstacles of its own mix, stairs down and a
    ledge, its lighting and start poses (each step a function of its own).

    Args:
        name: Building name (the output folder name).
        seed: Everything about the building follows from it.

    Returns:
        The building.
    """
    rng = np.random.default_rng(seed)
    extra = np.random.default_rng([seed, 1])  # the obstacle mix and the carts' colours
    ceiling = float(rng.uniform(2.5, 3.0))
    W = float(rng.uniform(30.0, 40.0))
    H = float(rng.uniform(22.0, 28.0))
    cv = _Canvas(round(W / RESOLUTION), round(H / RESOLUTION), ceiling)
    looks, mats = _materials(rng, extra, palette(rng))
    cv.material[:] = mats.wall_corr
    plan = _layout(rng, cv, W, H, mats)
    _doors_stairs_ledge(rng, cv, plan, mats)
    _obstacles(rng, extra, cv, plan, mats, obstacle_mix(extra))
    light, lamp_mask = lighting(rng, cv, plan.lit_areas())
    temp = float(rng.uniform(-1, 1))
    tint = (1.0 - 0.12 * temp, 1.0, 1.0 + 0.12 * temp)  # B, G, R: warm (>0) or cool (<0) light
    ang = float(rng.uniform(0, 2 * math.pi))
    # how much light each kind of surface returns differs per building (glossy floor, matt walls, dark ceiling...)
    gains = (float(rng.uniform(0.7, 1.15)), float(rng.uniform(0.7, 1.15)), float(rng.uniform(0.55, 1.1)))
    return Building(
        name=name, seed=seed, resolution=RESOLUTION, origin=(0.0, 0.0), kind=cv.kind, height=cv.height,
        material=cv.material, materials=tuple(looks.materials), atlas=np.stack(looks.textures), light=light,
        lamps=lamp_mask, ceiling_height=ceiling, ceiling_material=mats.ceiling, tint=tint,
        key_light=(math.cos(ang), math.sin(ang)), start_poses=start_poses(rng, cv.kind), gains=gains,
    )
