"""Obstacles of a procedural building, of its own mix of kinds: in its corridors, hall and rooms, and the ones every
building holds (carts from outside its palette, a fence across a corridor, a bin in the main corridor)."""

from __future__ import annotations

import numpy as np

from simulator.canvas import Canvas, Mats, Plan, Rect
from simulator.textures import choose
from simulator.world import BIN, BOX, CART, FENCE, FURNITURE, PERSON

#: The obstacle kinds a building may hold and, for each, its weight range: every building draws its own weights
#: (its own mix of obstacles) from these ranges, fixed before any model is scored (docs/crossval.md states the
#: shares of NO GO views they give). ``cart`` is the kind from outside the building's palette: a trolley, cart or
#: bright equipment brought in, coloured in saturated hues no other surface of the building has.
OBSTACLE_WEIGHTS: dict[str, tuple[float, float]] = {
    "box": (0.5, 1.5), "furniture": (0.5, 1.5), "person": (0.5, 1.5), "bin": (0.3, 1.0), "fence": (0.3, 1.0),
    "cart": (0.3, 0.8),
}


class Placer:
    """Puts one obstacle of a kind drawn from the building's own mix into a free spot of an area."""

    def __init__(self, rng: np.random.Generator, cv: Canvas, m: Mats, weights: dict[str, float]) -> None:
        self.rng, self.cv, self.m, self.weights = rng, cv, m, weights

    def pick(self, pool: list[str]) -> str:
        """A kind of ``pool`` (repeats weigh more), weighted by the building's mix."""
        w = np.array([self.weights.get(k, 1.0) for k in pool], np.float64)
        return pool[int(self.rng.choice(len(pool), p=w / w.sum()))]

    def place(self, area: Rect, kind_name: str) -> None:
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

    def corridor(self, c: Rect, horizontal: bool) -> None:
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
    def stretch(c: Rect, horizontal: bool, t: float, half: float) -> Rect:
        """The part of corridor ``c`` within ``half`` metres of the point at fraction ``t`` of its length."""
        if horizontal:
            return Rect(c.x0 + t * c.w - half, c.y0, c.x0 + t * c.w + half, c.y1)
        return Rect(c.x0, c.y0 + t * c.h - half, c.x1, c.y0 + t * c.h + half)

    def fence_across(self, c: Rect, horizontal: bool, t: float) -> None:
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


def place_obstacles(rng: np.random.Generator, extra: np.random.Generator, cv: Canvas, plan: Plan, m: Mats,
               weights: dict[str, float]) -> None:
    """Obstacles in the corridors, the hall (5-8) and every room (1-3), of the building's own mix of kinds; and in
    every building at least one cart (the kind from outside its palette) in the hall and one in the main corridor,
    one fence across a corridor and one bin in the main corridor."""
    placer = Placer(rng, cv, m, weights)
    placer.place(plan.hall, "cart")
    t = float(rng.uniform(0.2, 0.8))
    c = plan.main
    placer.place(Placer.stretch(c, True, t, 1.5), "cart")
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
    last = Placer(extra, cv, m, weights)
    corridors = [(plan.main, True)] + [(v, False) for v in plan.verts]
    fc, fh = corridors[int(extra.integers(len(corridors)))]
    last.fence_across(fc, fh, float(extra.uniform(0.25, 0.75)))
    last.place(Placer.stretch(c, True, float(extra.uniform(0.15, 0.85)), 1.0), "bin")
