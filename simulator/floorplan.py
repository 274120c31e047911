"""Procedural buildings, step by step: materials, corridors and rooms, doors, stairs and a ledge, obstacles of the
building's own mix, lighting and start poses (:func:`generate_building`).

Every step draws from the building's generator in a fixed order, so a seed gives one building. The obstacle mix and
the carts' colours come from a second generator of the same seed, so they change nothing else.
"""

from __future__ import annotations

import colorsys
import math

import numpy as np

from simulator.canvas import MARGIN, WALL_T, Canvas, Mats, Plan, Rect
from simulator.lighting import lighting, start_poses
from simulator.obstacles import obstacle_mix, place_obstacles
from simulator.textures import Looks, palette
from simulator.world import (
    DOOR,
    DROP,
    RESOLUTION,
    WALL,
    Building,
)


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
               colours: list[tuple[int, int, int]]) -> tuple[Looks, Mats]:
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
    return looks, Mats(wall_corr, wall_room, floor_corr, floor_room, floor_hall, ceiling, door, box, furniture,
                        person, bin_, fence, cart)


def _layout(rng: np.random.Generator, cv: Canvas, W: float, H: float, m: Mats) -> Plan:
    """Carve the main corridor, one or two vertical corridors, the rooms (some behind closed doors) and the hall
    between them."""
    ceiling = cv.ceiling
    cw = float(rng.uniform(1.8, 2.8))
    yc = float(rng.uniform(0.38, 0.55)) * H
    main = Rect(MARGIN, yc, W - MARGIN, yc + cw)
    n_vert = int(rng.integers(1, 3))
    xs = np.sort(rng.uniform(0.2, 0.8, n_vert)) * W
    if n_vert == 2 and xs[1] - xs[0] < 8:
        xs[1] = min(xs[0] + 10, W * 0.85)
    cw2 = float(rng.uniform(1.6, 2.4))
    verts = [Rect(float(x), MARGIN, float(x) + cw2, H - MARGIN) for x in xs]

    # blocks between the corridors: below and above the main corridor, split by the vertical corridors
    edges = [MARGIN, *[c for v in verts for c in (v.x0, v.x1)], W - MARGIN]
    blocks: list[tuple[Rect, str]] = []
    for i in range(0, len(edges), 2):
        x0, x1 = edges[i] + WALL_T, edges[i + 1] - WALL_T
        if x1 - x0 < 3.0:
            continue
        blocks.append((Rect(x0, MARGIN, x1, main.y0 - WALL_T), "below"))
        blocks.append((Rect(x0, main.y1 + WALL_T, x1, H - MARGIN), "above"))
    hall_i = int(np.argmax([b.w * b.h for b, _ in blocks]))

    for r in (main, *verts):
        cv.carve(r.x0, r.y0, r.x1, r.y1, m.floor_corr)

    rooms: list[Rect] = []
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
            room = Rect(x, b.y0, x1, b.y1)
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
    return Plan(main, tuple(verts), tuple(rooms), hall)


def _doors_stairs_ledge(rng: np.random.Generator, cv: Canvas, plan: Plan, m: Mats) -> None:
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
    cv = Canvas(round(W / RESOLUTION), round(H / RESOLUTION), ceiling)
    looks, mats = _materials(rng, extra, palette(rng))
    cv.material[:] = mats.wall_corr
    plan = _layout(rng, cv, W, H, mats)
    _doors_stairs_ledge(rng, cv, plan, mats)
    place_obstacles(rng, extra, cv, plan, mats, obstacle_mix(extra))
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
