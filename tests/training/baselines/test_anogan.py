"""AnoGAN: the z search (eq. 2), batching that changes nothing, subsets, thresholds and the written rows."""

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
from training.card import read_front_matter
from training.checkpoint import build_module, load_checkpoint
from training.inference import load_classifier
from training.model import Discriminator, Generator
from training.runtime import make_runtime


def _gan(run: Path) -> tuple[Generator, Discriminator]:
    gan = load_checkpoint(run / "gan" / "checkpoint.pt", "gan")
    return cast(Generator, build_module(gan, "generator")), cast(Discriminator, build_module(gan, "discriminator"))


def test_search_lowers_the_residual_and_batching_changes_nothing(tiny_run: Path) -> None:
    gen, dis = _gan(tiny_run)
    rt = make_runtime("cpu", "fp32")
    images = torch.from_numpy(np.stack([np.full((3, 32, 32), v, np.uint8) for v in (40, 200)]))
    feat = load_checkpoint(tiny_run / "gan" / "checkpoint.pt").train_config.features
    cfg = AnoGANConfig(steps=0, lr=0.1, batch_size=2)
    start = search_images(gen, dis, images, rt, cfg, feat, seed=5)
    cfg20 = replace(cfg, steps=8)
    together = search_images(gen, dis, images, rt, cfg20, feat, seed=5)
    alone = search_images(gen, dis, images, rt, replace(cfg20, batch_size=1), feat, seed=5)
    # steps=0 reports no loss: compare the residual R_s of the starting z with the searched one
    assert np.all(together.r_s < start.r_s)
    np.testing.assert_allclose(together.r_s, alone.r_s, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(together.d_s, alone.d_s, rtol=1e-4, atol=1e-6)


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
