"""Materials of a building: its indoor palette and seamless procedural textures (tiles, planks, bars, ...)."""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, field

import cv2
import numpy as np

from simulator.world import F32, TEXTURE_SIZE, U8, Material

_PATTERNS = ("tiles", "planks", "noise", "plain", "panels", "checker", "stripes")


def palette(rng: np.random.Generator, n: int = 6) -> list[tuple[int, int, int]]:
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


def texture(rng: np.random.Generator, pattern: str, color: tuple[int, int, int], accent: tuple[int, int, int]) -> U8:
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


def choose(rng: np.random.Generator, n: int) -> int:
    return int(rng.integers(0, n))


@dataclass
class Looks:
    """The materials of a building as they are added, with their textures."""

    materials: list[Material] = field(default_factory=list)
    textures: list[U8] = field(default_factory=list)

    def add(self, rng: np.random.Generator, name: str, palette: list[tuple[int, int, int]], pattern: str | None = None,
            scale: tuple[float, float] = (0.6, 1.6), among: list[int] | None = None) -> int:
        choices = among if among else list(range(len(palette)))
        color = palette[choices[choose(rng, len(choices))]]
        accent = palette[choose(rng, len(palette))]
        if accent == color:
            accent = tuple(int(c * 0.7) for c in color)  # type: ignore[assignment]
        pat = pattern or _PATTERNS[choose(rng, len(_PATTERNS))]
        self.materials.append(Material(name, pat, color, float(rng.uniform(*scale))))
        self.textures.append(texture(rng, pat, color, accent))
        return len(self.materials) - 1
