"""Stage 3: the unsupervised thresholds come from train positives the GAN and Gen^-1 never trained on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_backbone, load_checkpoint
from training.data import load_labeled
from training.errors import CheckpointError
from training.features import anomaly_score, extract_features
from training.metrics import percentile_threshold
from training.runtime import make_runtime
from training.train_fc import unseen_positives


def test_unsup_threshold_is_taken_on_positives_kept_out_of_the_pool(
        tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    gan, inv = load_checkpoint(run.gan_checkpoint, "gan"), load_checkpoint(run.invgen_checkpoint, "invgen")
    unseen = set(gan.extra["threshold_ids"]) & set(inv.extra["threshold_ids"])
    cfg = gan.train_config
    train = load_labeled(gonet_dataset.layout, "train", cfg.model.image_size)
    go = train.go.numpy()
    held = go & np.array([f in unseen for f in train.frame_ids])
    ckpt = load_checkpoint(run.checkpoint("unsup-RD"), "unsup")
    assert 0 < ckpt.extra["n_positives"] == int(held.sum()) < train.n_go  # the cpu profile keeps the pool here
    # a_th is the percentile of A on exactly those frames, computed as the stage computes it
    backbone = load_backbone(run, cfg.features)
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    rt.prepare(backbone.module)
    feats = extract_features(backbone.module, train.images, rt)
    a = anomaly_score(feats.r_s, feats.d_s, cfg.features.lam, "RD")
    assert ckpt.extra["threshold"] == pytest.approx(percentile_threshold(a[held], cfg.eval.unsup_percentile))
    assert ckpt.extra["threshold"] != percentile_threshold(a[go], cfg.eval.unsup_percentile)
    card = run.model_card("unsup-RD").read_text()
    assert f"{int(held.sum())} of the train labeled set's {train.n_go} positives, kept out of the GAN" in card
    assert "held out for a_th" in card  # the GAN's pool line says how many were held out of it


def test_an_older_run_without_held_out_positives_is_refused(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    backbone = load_backbone(run)
    train = load_labeled(gonet_dataset.layout, "train", 32)
    assert unseen_positives(run, backbone, train).any()
    del backbone.gan.extra["threshold_ids"]  # what a GAN trained before the hold-out recorded
    with pytest.raises(CheckpointError, match="kept out of its pool for a_th"):
        unseen_positives(run, backbone, train)
