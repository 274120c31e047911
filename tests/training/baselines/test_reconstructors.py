"""The trivial reconstructors (mean image, PCA-k, nearest GO frame) and their Table IV rows on a tiny run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from schemas.layout import RunLayout
from training.baselines.reconstructors import PCA, MeanImage, NearestFrame, choose_k, weighted_residual
from training.config import FeatureConfig
from training.model import to_model_input
from training.table4 import write_table4

CFG = FeatureConfig()


def _low_rank(n: int, rank: int, size: int = 8, seed: int = 0) -> torch.Tensor:
    """uint8 images on a ``rank``-dimensional affine subspace (up to rounding)."""
    g = torch.Generator().manual_seed(seed)
    basis = torch.randn(rank, 3 * size * size, generator=g)
    coef = torch.randn(n, rank, generator=g) * 20
    x = 128 + coef @ basis
    return x.clamp(0, 255).round().to(torch.uint8).view(n, 3, size, size)


def test_weighted_residual_is_r_s() -> None:
    x = torch.zeros(1, 3, 8, 8)
    rec = torch.zeros(1, 3, 8, 8)
    rec[..., -1, :] = 0.5  # only the bottom row, which counts twice
    assert float(weighted_residual(x, rec, CFG)) == pytest.approx(2 * 0.5 / 9)


def test_mean_image_reconstructs_the_mean() -> None:
    imgs = _low_rank(20, 3)
    m = MeanImage().fit(imgs)
    assert torch.allclose(m.reconstruct(imgs[:2])[0], to_model_input(imgs).mean(0))
    with pytest.raises(RuntimeError, match="fit first"):
        MeanImage().reconstruct(imgs)


def test_pca_recovers_a_low_rank_set_and_k_orders_the_residuals() -> None:
    imgs = _low_rank(40, 3)
    pca = PCA(50)
    pca.fit_basis(imgs, 50)
    r = {k: float(pca.with_k(k).residuals(imgs, CFG).mean()) for k in (1, 2, 3, 5)}
    assert r[1] > r[2] > r[3]
    assert r[3] < 0.01 and r[5] <= r[3] + 1e-6  # three components hold the set (rounding aside)
    assert float(MeanImage().fit(imgs).residuals(imgs, CFG).mean()) > r[1]
    assert pca.with_k(3).reconstruct(imgs).shape == imgs.shape
    with pytest.raises(ValueError, match="at least 2"):
        PCA(2).fit(imgs[:1])


def test_nearest_frame_returns_the_frame_itself_and_the_nearest_otherwise() -> None:
    imgs = _low_rank(10, 4)
    nn = NearestFrame().fit(imgs)
    assert torch.equal(nn.nearest(imgs), torch.arange(10))
    assert nn.residuals(imgs, CFG) == pytest.approx(np.zeros(10))
    probe = imgs[3:4].clone()
    probe[..., 0, 0] = 255 - probe[..., 0, 0]  # one pixel changed: still nearest to frame 3
    assert int(nn.nearest(probe)[0]) == 3


def test_choose_k_picks_the_validation_best() -> None:
    go_imgs = _low_rank(30, 2, seed=1)
    fitted = PCA(20)
    fitted.fit_basis(go_imgs, 20)
    no_go = _low_rank(10, 6, seed=2)  # off the GO subspace
    val = torch.cat([_low_rank(10, 2, seed=1)[:10], no_go])
    go = np.array([True] * 10 + [False] * 10)
    choice = choose_k(fitted, val, go, CFG, ks=(1, 2, 5, 100))
    assert 100 not in choice.val_auroc  # more than the fitted components: not tried
    best = max(a for a in choice.val_auroc.values() if a is not None)
    assert choice.val_auroc[choice.k] == best and choice.k == min(k for k, a in choice.val_auroc.items() if a == best)
    assert "chosen on the validation buildings" in choice.line()


def test_evaluate_writes_the_reconstructor_rows_and_table4_shows_them(tiny_run: Path) -> None:
    run = RunLayout(tiny_run)
    rows = {v: json.loads(run.metrics(v).read_text()) for v in ("recon-mean", "recon-pca", "recon-nn")}
    for row in rows.values():
        assert row["method"] == "trivial reconstructor" and row["n_test"] > 0
        assert row["threshold_rule"]["rule"] in ("percentile", "paper")
        assert row["auroc"] is None or 0.0 <= row["auroc"] <= 1.0
        assert "a_th" in row["notes"]
    assert rows["recon-pca"]["pca_k"] >= 1
    rec = json.loads(run.metrics("unsup-RD").read_text())["reconstruction"]
    assert set(rec["baselines"]) >= {"recon-mean", "recon-nn", "recon-pca (k=10)"}
    md = write_table4(run).markdown.read_text()
    assert "`recon-pca`" in md and "`recon-nn`" in md and "`recon-mean`" in md
