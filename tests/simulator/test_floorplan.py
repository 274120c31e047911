"""Building generation: each building its own mix of obstacles, and one obstacle kind from outside its palette."""

from __future__ import annotations

import colorsys

from simulator.floorplan import generate_building
from simulator.world import CART, KINDS


def _hue(bgr: tuple[int, int, int]) -> float:
    b, g, r = bgr
    return colorsys.rgb_to_hsv(r / 255, g / 255, b / 255)[0]


def test_carts_come_from_outside_the_buildings_palette() -> None:
    for seed in (3, 11, 29):
        b = generate_building("x", seed)
        assert (b.kind == CART).any(), seed
        carts = [m for m in b.materials if m.name == "cart"]
        own = {m.color_bgr for m in b.materials if m.name != "cart"}
        assert carts and not {m.color_bgr for m in carts} & own
        for m in carts:  # saturated, and far in hue from every colour of the building's own palette
            bl, gr, rd = m.color_bgr
            assert colorsys.rgb_to_hsv(rd / 255, gr / 255, bl / 255)[1] >= 0.6
            assert min(min(abs(_hue(m.color_bgr) - _hue(c)), 1 - abs(_hue(m.color_bgr) - _hue(c))) for c in own) > 0.05


def test_sixteen_buildings_differ_in_layout_palette_and_obstacles() -> None:
    buildings = [generate_building(f"b{i}", 1000 + i) for i in range(16)]
    assert len({b.size_m for b in buildings}) == 16
    assert len({frozenset(m.color_bgr for m in b.materials) for b in buildings}) == 16
    counts = [tuple(int((b.kind == k).sum()) for k in range(len(KINDS))) for b in buildings]
    assert len(set(counts)) == 16
