"""The unsupervised score against a building's own GO views (training.own_maps)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from training.features import ExtractedFeatures
from training.own_maps import base_variant, building_scores, is_own, own_a_th, own_maps, own_scores, own_variant

S = 8  # an 8 x 8 image, 1 channel of R and of D, uniform saliency


def _feats(r: torch.Tensor) -> ExtractedFeatures:
    """Features whose R and D maps are both ``r`` (N x 1 x S x S)."""
    return ExtractedFeatures(feats={"R": r, "D": r.clone()}, r_s=r.flatten(1).mean(1).double().numpy(),
                             d_s=r.flatten(1).mean(1).double().numpy())


def _building(n: int, wall: float, rng: np.random.Generator) -> torch.Tensor:
    """GO views of a building whose top half (a textured wall) always reconstructs badly."""
    r = np.full((n, 1, S, S), 0.01) + rng.uniform(0, 0.002, (n, 1, S, S))
    r[:, :, : S // 2, :] = wall + rng.uniform(-0.02, 0.02, (n, 1, S // 2, S))
    return torch.from_numpy(r).float()


W = torch.ones(S)


def test_names() -> None:
    assert own_variant("unsup-R") == "unsup-R-own" and base_variant("unsup-R-own") == "unsup-R"
    assert is_own("unsup-RD-own") and not is_own("unsup-RD") and base_variant("fc-RDF") == "fc-RDF"


def test_a_go_view_scores_about_one_and_an_obstacle_where_the_building_reconstructs_well_ranks_first() -> None:
    rng = np.random.default_rng(0)
    part = _feats(_building(40, 0.5, rng))
    maps = own_maps("b", part, np.ones(40, bool))
    assert maps.n_positives == 40 and maps.mean["R"].shape == (1, S, S)
    a_part = own_scores(part, maps, "R", 0.0, W, W)
    assert a_part.mean() == pytest.approx(1.0, abs=0.02)  # about 1 by construction (less the floor on each pixel)
    go = _building(1, 0.6, rng)  # a GO view with a little more wall texture
    no_go = _building(1, 0.4, rng)
    no_go[:, :, 5:7, 2:6] = 0.1  # a small obstacle on the floor: 10x the floor's usual residual
    test = _feats(torch.cat([go, no_go]))
    raw = test.r_s
    assert raw[1] < raw[0]  # the plain residual calls the obstacle the more normal view
    a = own_scores(test, maps, "R", 0.0, W, W)
    assert a[1] > a[0]  # read against the building's own views, the obstacle stands out
    rd = own_scores(test, maps, "RD", 0.25, W, W)
    assert rd == pytest.approx(0.75 * a + 0.25 * own_scores(test, maps, "D", 0.0, W, W))
    th = own_a_th(a_part, 95.0)
    assert th == pytest.approx(float(np.percentile(a_part, 95.0))) and a[1] > th


def test_each_row_is_read_against_its_own_building_and_a_building_without_views_is_refused() -> None:
    rng = np.random.default_rng(1)
    pa_, pb = _feats(_building(20, 0.5, rng)), _feats(_building(20, 0.05, rng))
    maps = {"a": own_maps("a", pa_, np.ones(20, bool)), "b": own_maps("b", pb, np.ones(20, bool))}
    rows = _feats(torch.cat([_building(3, 0.5, rng), _building(3, 0.05, rng)]))
    a = building_scores(["a"] * 3 + ["b"] * 3, rows, maps, "R", 0.0, W, W)
    assert np.allclose(a, 1.0, atol=0.1)  # each building's GO views about 1, however far apart their raw residuals
    assert rows.r_s[:3].mean() > 5 * rows.r_s[3:].mean()
    with pytest.raises(KeyError):
        building_scores(["c"], _feats(_building(1, 0.5, rng)), maps, "R", 0.0, W, W)
    with pytest.raises(ValueError, match="no calibration auto-positive"):
        own_maps("a", pa_, np.zeros(20, bool))
