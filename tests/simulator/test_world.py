"""Buildings and the GO / NO GO rule."""

from __future__ import annotations

import math

import numpy as np

from simulator.floorplan import generate_building
from simulator.world import (
    BIN,
    BOX,
    DOOR,
    DROP,
    FENCE,
    FLOOR,
    FURNITURE,
    KINDS,
    LOOKAHEAD_M,
    PERSON,
    WALL,
    footprint_clearance,
    traversability,
)
from tests.simulator.worlds import flat_room, with_block


def test_generate_building_same_seed_same_building() -> None:
    a, b = generate_building("x", 7), generate_building("x", 7)
    assert np.array_equal(a.kind, b.kind) and np.array_equal(a.height, b.height)
    assert np.array_equal(a.atlas, b.atlas) and a.start_poses == b.start_poses
    c = generate_building("x", 8)
    assert a.kind.shape != c.kind.shape or not np.array_equal(a.kind, c.kind)


def test_generate_building_has_the_paper_situations() -> None:
    b = generate_building("x", 3)
    present = set(np.unique(b.kind).tolist())
    assert {FLOOR, WALL, DOOR, DROP} <= present
    assert len(present & {BOX, FURNITURE, PERSON, BIN, FENCE}) >= 3
    assert (b.height[b.kind == DROP] < 0).all()  # drops are lower than the floor
    assert (b.height[b.kind == FLOOR] == 0).all()
    assert np.allclose(b.height[b.kind == WALL], b.ceiling_height)
    for x, y, _ in b.start_poses:
        assert KINDS[int(b.kind_at(np.array([x]), np.array([y]))[0])] == "floor"


def test_generate_building_obstacles_share_the_palette() -> None:
    b = generate_building("x", 11)
    colours = {m.name: m.color_bgr for m in b.materials}
    structure = {m.color_bgr for m in b.materials if m.name in ("wall", "floor", "ceiling")}
    obstacle = {m.color_bgr for m in b.materials if m.name in ("box", "furniture", "person", "bin", "fence")}
    palette = {m.color_bgr for m in b.materials if m.name != "cart"}
    assert len(palette) <= 7  # one small palette for everything but the carts (test_floorplan)
    assert obstacle & structure or len(palette) < len(b.materials)
    assert "wall" in colours and "box" in colours


def test_buildings_differ_in_layout_and_looks() -> None:
    a, b = generate_building("a", 1), generate_building("b", 2)
    assert a.size_m != b.size_m
    assert {m.color_bgr for m in a.materials} != {m.color_bgr for m in b.materials}


def test_footprint_clearance_finds_a_box_ahead() -> None:
    room = with_block(flat_room(), 7.0, 2.8, 7.4, 3.2, BOX, 0.5)
    dist, kind = footprint_clearance(room, 5.0, 3.0, 0.0)
    assert kind == BOX and abs(dist - 2.0) <= 0.05
    # looking away: the far wall ends the run
    dist, kind = footprint_clearance(room, 5.0, 3.0, math.pi)
    assert kind == WALL and abs(dist - 4.95) <= 0.06


def test_footprint_clearance_sees_within_the_footprint_width_only() -> None:
    room = with_block(flat_room(), 5.6, 3.3, 5.8, 3.5, BOX, 0.5)  # 0.3..0.5 m to the left of the path
    _, kind_narrow = footprint_clearance(room, 5.0, 3.0, 0.0, max_range=2.0)
    assert kind_narrow == FLOOR
    _, kind_wide = footprint_clearance(room, 5.0, 3.0, 0.0, max_range=2.0, width=1.2)
    assert kind_wide == BOX


def test_traversability_is_geometry_within_the_lookahead() -> None:
    room = with_block(flat_room(), 6.0, 2.8, 6.4, 3.2, BOX, 0.5)
    assert traversability(room, 5.1, 3.0, 0.0) == (False, "box")  # 0.9 m ahead
    assert traversability(room, 4.9, 3.0, 0.0) == (True, "clear")  # 1.1 m ahead
    assert traversability(room, 5.5, 3.0, math.pi) == (True, "clear")
    assert traversability(room, 9.5, 3.0, 0.0) == (False, "wall")
    assert LOOKAHEAD_M == 1.0


def test_traversability_drop_ahead_is_no_go() -> None:
    room = with_block(flat_room(), 6.0, 0.05, 9.95, 5.95, DROP, -1.2)
    assert traversability(room, 5.3, 3.0, 0.0) == (False, "drop")
    assert traversability(room, 5.3, 3.0, math.pi) == (True, "clear")
