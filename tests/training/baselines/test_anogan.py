"""AnoGAN: the z search (eq. 2), its unweighted residuals (eq. 3-4), batching that changes nothing, subsets,
thresholds and the written rows."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import cast

import numpy as np
import pytest
import torch

from tests.factories import FactoryDataset
from tests.training.baselines.fixtures import baseline_inputs
from training.baselines.anogan import AnoGANConfig, balanced_subset, search_images, train_anogan
from training.baselines.errors import BaselineError
from training.card import read_front_matter
from training.checkpoint import build_module, load_checkpoint, save_checkpoint
from training.config import FeatureConfig, ModelConfig
from training.features import saliency_rows
from training.inference import load_classifier
from training.model import Discriminator, Generator, to_model_input
from training.runtime import make_runtime


def _gan(run: Path) -> tuple[Generator, Discriminator]:
    gan = load_checkpoint(run / "gan" / "checkpoint.pt", "gan")
    return cast(Generator, build_module(gan, "generator")), cast(Discriminator, build_module(gan, "discriminator"))


def test_search_lowers_the_residual_and_batching_changes_nothing(tiny_run: Path) -> None:
    gen, dis = _gan(tiny_run)
    rt = make_runtime("cpu", "fp32")
    images = torch.from_numpy(np.stack([np.full((3, 32, 32), v, np.uint8) for v in (40, 200)]))
    cfg = AnoGANConfig(steps=0, lr=0.1, batch_size=2)
    start = search_images(gen, dis, images, rt, cfg, seed=5)
    cfg20 = replace(cfg, steps=8)
    together = search_images(gen, dis, images, rt, cfg20, seed=5)
    alone = search_images(gen, dis, images, rt, replace(cfg20, batch_size=1), seed=5)
    # steps=0 reports no loss: compare the residual R_s of the starting z with the searched one
    assert np.all(together.r_s < start.r_s)
    np.testing.assert_allclose(together.r_s, alone.r_s, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(together.d_s, alone.d_s, rtol=1e-4, atol=1e-6)


def _floor_image() -> torch.Tensor:
    """One uint8 image whose bottom eighth (the floor GONet weights) is mid-grey and the rest black, so its
    residual differs between the bottom rows and the others."""
    img = torch.zeros(1, 3, 32, 32, dtype=torch.uint8)
    img[:, :, 28:] = 128
    return img


def test_search_scores_are_the_unweighted_eq3_4_residuals() -> None:
    torch.manual_seed(0)
    mcfg = ModelConfig(image_size=32, width=8, nz=16)
    gen, dis = Generator(mcfg).eval(), Discriminator(mcfg).eval()
    rt = make_runtime("cpu", "fp32")
    images = _floor_image()
    lam = 0.1
    # steps=1: the loss is eq. 2 at the starting z, z0 ~ N(0, 1) seeded by the image's index; steps=0 keeps z0
    one = search_images(gen, dis, images, rt, AnoGANConfig(steps=1, lam=lam, batch_size=1), seed=3)
    kept = search_images(gen, dis, images, rt, AnoGANConfig(steps=0, lam=lam, batch_size=1), seed=3)
    z0 = torch.randn(16, generator=torch.Generator().manual_seed(3))[None]
    x = to_model_input(images)
    with torch.no_grad():
        x_rec = gen(z0)
        f_x, f_rec = dis.features(x), dis.features(x_rec)
    r_abs, d_abs = (x - x_rec).abs(), (f_x - f_rec).abs()
    r_plain, d_plain = float(r_abs.mean()), float(d_abs.mean())
    assert one.final_loss[0] == pytest.approx((1 - lam) * r_plain + lam * d_plain, rel=1e-5)
    assert kept.r_s[0] == pytest.approx(r_plain, rel=1e-5) and kept.d_s[0] == pytest.approx(d_plain, rel=1e-5)
    # GONet's saliency weighting (eq. 7-8) would give another R_s on this image: the baseline does not use it
    w = saliency_rows(32, FeatureConfig(saliency_weight=2.0)).view(1, 1, -1, 1)
    r_weighted = float((r_abs * w).sum() / (w.sum() * 3 * 32))
    assert abs(r_weighted - r_plain) > 0.02
    assert kept.r_s[0] != pytest.approx(r_weighted, rel=1e-3)


def test_anogan_checkpoint_with_weighted_residuals_is_refused(gonet_dataset: FactoryDataset, run_copy: Path) -> None:
    inputs = baseline_inputs(gonet_dataset, run_copy)
    train_anogan(inputs, AnoGANConfig(steps=1, batch_size=4, test_images=4, threshold_images=3), ("RD",))
    path = inputs.run.checkpoint("anogan-RD")
    ckpt = load_checkpoint(path, "anogan")
    assert ckpt.extra["residuals"] == "unweighted eq. 3-4"
    del ckpt.extra["residuals"]  # what an earlier version wrote (its a_th came from weighted residuals)
    save_checkpoint(path, ckpt)
    with pytest.raises(BaselineError, match="saliency-weighted residuals"):
        load_classifier(inputs.run.root, "anogan-RD", device="cpu")


def test_balanced_subset_is_seeded_and_balanced() -> None:
    go = torch.tensor([True] * 30 + [False] * 10)
    a = balanced_subset(go, 12, seed=3)
    assert a == balanced_subset(go, 12, seed=3) and a != balanced_subset(go, 12, seed=4)
    assert len(a) == 12 and int(go[a].sum()) == 6
    b = balanced_subset(go, 30, seed=0)  # only 10 NO GO: the rest are GO
    assert len(b) == 30 and int((~go[b]).sum()) == 10
    assert balanced_subset(go, 0, seed=0) == list(range(40))


def test_train_anogan_writes_three_variants(gonet_dataset: FactoryDataset, run_copy: Path) -> None:
    inputs = baseline_inputs(gonet_dataset, run_copy)
    cfg = AnoGANConfig(steps=4, batch_size=4, test_images=6, threshold_images=5)
    outcomes = train_anogan(inputs, cfg)
    assert [o.variant for o in outcomes] == ["anogan-R", "anogan-D", "anogan-RD"]
    rows = {o.variant: json.loads(o.metrics_path.read_text()) for o in outcomes}
    for variant, row in rows.items():
        assert row["method"] == "AnoGAN" and row["n_test"] == 6 and row["n_go"] == 3
        assert "4 Adam steps" in row["notes"] and "6 test images" in row["notes"]
        assert f"subset of the {len(inputs.test)} test images" in row["notes"]
        assert row["n_threshold_positives"] == 5 and row["paper_threshold"]["a_th"] == 0.17
        assert row["hz_batched"] > 0 and row["peak_mem_mb"] is None
        a_go, a_no_go = row["mean_A_go"], row["mean_A_no_go"]
        assert a_go is not None and a_no_go is not None
        ckpt = load_checkpoint(inputs.run.checkpoint(variant), "anogan")
        assert ckpt.extra["threshold"] == pytest.approx(row["threshold"]) and ckpt.extra["subset"] == variant[7:]
        assert "anogan" in read_front_matter(inputs.run.model_card(variant))["tags"]
    # the three scores come from one search: R and D thresholds differ, the test images are the same
    assert rows["anogan-R"]["test_frame_ids"] == rows["anogan-D"]["test_frame_ids"]
    assert rows["anogan-R"]["threshold"] != rows["anogan-D"]["threshold"]
    # the checkpoint rebuilds a (slow) classifier: 0.5 exactly at a_th, GO below it
    clf = load_classifier(inputs.run.root, "anogan-RD", device="cpu")
    p = clf.predict_go(inputs.test.images[:2].permute(0, 2, 3, 1).numpy())
    assert p.shape == (2,) and np.all((p >= 0) & (p <= 1))
