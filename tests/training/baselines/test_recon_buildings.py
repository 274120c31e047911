"""The trivial reconstructors per building, and their twins against the building's own GO views."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from training.baselines.recon_buildings import Part, building_rows, scored
from training.baselines.reconstructors import MeanImage
from training.config import FeatureConfig

S = 16


def _views(n: int, rng: np.random.Generator, texture: float, blob: bool = False) -> torch.Tensor:
    """GO views of one building: a textured top half (a wall) over a plain floor; ``blob``: a dark obstacle."""
    x = np.full((n, 3, S, S), 120.0)
    x[:, :, : S // 2] += rng.uniform(-texture, texture, (n, 3, S // 2, S))
    if blob:
        x[:, :, 11:14, 6:10] = 60.0
    return torch.from_numpy(np.clip(x, 0, 255).astype(np.uint8))


def test_each_building_gets_its_figures_and_a_twin_read_against_its_own_views() -> None:
    rng = np.random.default_rng(0)
    cfg = FeatureConfig()
    model = MeanImage().fit(_views(50, rng, 60.0))
    parts = {b: Part(_views(30, rng, 60.0), np.ones(30, bool)) for b in ("a", "b")}
    go = _views(6, rng, 80.0)  # GO views with more wall texture than usual
    no_go = _views(6, rng, 30.0, blob=True)  # a small obstacle on the floor, less texture
    imgs = torch.cat([go, no_go, go, no_go])
    labels = np.array([True] * 6 + [False] * 6 + [True] * 6 + [False] * 6)
    buildings = ["a"] * 12 + ["b"] * 12
    split = scored("test", buildings, labels, imgs, model, cfg)
    rows = building_rows(model, cfg, [split], parts, a_th=1.0, percentile=95.0)
    assert rows is not None
    assert set(rows.per_building) == set(rows.twin_per_building) == {"a", "b"}
    for b in ("a", "b"):
        raw, own = rows.per_building[b], rows.twin_per_building[b]
        assert raw["n"] == own["n"] == 12 and {"p05", "modes"} <= set(own["cut_rules"])
        assert own["auroc"] > raw["auroc"]  # the obstacle stands out where the building's views are plain
    assert rows.twin_thresholds["a"] == pytest.approx(-rows.twin_per_building["a"]["cut_rules"]["p05"]["cut"])
    assert rows.twin_pred.shape == (24,) and rows.twin_score.shape == (24,)
    assert building_rows(model, cfg, [split], {"a": parts["a"]}, 1.0, 95.0) is None  # b has no part: no twin
