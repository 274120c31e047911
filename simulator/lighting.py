"""A building's lighting (ceiling lamps, ambient floor, contact shadows, darker lower levels) and start poses."""

from __future__ import annotations

import math
from typing import Protocol

import cv2
import numpy as np
import numpy.typing as npt

from simulator.world import DROP, F32, FLOOR, RESOLUTION, U8

Rect4 = tuple[float, float, float, float]


class Canvas(Protocol):
    """What the lighting reads of a building being laid out."""

    nx: int
    ny: int
    kind: U8
    height: F32

    def sl(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]: ...


def lighting(rng: np.random.Generator, cv: Canvas,
             areas: tuple[list[Rect4], list[Rect4]]) -> tuple[F32, npt.NDArray[np.bool_]]:
    """The illumination at floor level and the lamp panels: ceiling lamps along corridors and on a grid in rooms
    and the hall (a few off), an ambient floor, contact shadows at every wall and obstacle, darker lower levels."""
    lamps_xy: list[tuple[float, float]] = []
    spacing = float(rng.uniform(2.8, 4.0))
    corridors, rooms = areas
    for x0, y0, x1, y1 in corridors:
        w, h = x1 - x0, y1 - y0
        horizontal = w > h
        n = int((w if horizontal else h) / spacing)
        for i in range(n):
            f = (i + 0.5) / n
            lamps_xy.append((x0 + f * w, (y0 + y1) / 2) if horizontal else ((x0 + x1) / 2, y0 + f * h))
    for x0, y0, x1, y1 in rooms:
        w, h = x1 - x0, y1 - y0
        nx_l, ny_l = max(1, int(w / spacing)), max(1, int(h / spacing))
        for i in range(nx_l):
            for j in range(ny_l):
                lamps_xy.append((x0 + (i + 0.5) * w / nx_l, y0 + (j + 0.5) * h / ny_l))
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
    free = (cv.kind == FLOOR).astype(np.uint8)
    gap = cv2.distanceTransform(free, cv2.DIST_L2, 5) * RESOLUTION
    light[free > 0] *= (1.0 - 0.45 * np.exp(-gap[free > 0] / 0.12)).astype(np.float32)
    lower = float(rng.uniform(0.1, 0.4))  # lower levels are usually, not always, darker
    light[cv.kind == DROP] *= np.clip(1.0 + cv.height[cv.kind == DROP] * lower, 0.4, 1.0)
    return light, lamp_mask


def start_poses(rng: np.random.Generator, kind: U8) -> tuple[tuple[float, float, float], ...]:
    """Up to 16 start poses: free cells well away (> 0.7 m) from everything, random headings."""
    occ = (kind != FLOOR).astype(np.uint8)
    dist = cv2.distanceTransform((1 - occ).astype(np.uint8), cv2.DIST_L2, 5) * RESOLUTION
    cand = np.argwhere(dist > 0.7)
    pick = rng.choice(len(cand), size=min(16, len(cand)), replace=False)
    return tuple(
        (float((cand[p][1] + 0.5) * RESOLUTION), float((cand[p][0] + 0.5) * RESOLUTION),
         float(rng.uniform(-math.pi, math.pi)))
        for p in pick
    )
