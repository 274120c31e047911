"""The trivial baseline and the linear probe: fit, metrics, checkpoint, card, reload."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from tests.training.baselines.fixtures import baseline_inputs
from training.baselines import load_baseline_classifier
from training.baselines.errors import BaselineError
from training.baselines.probe import ProbeConfig, fit_probe
from training.baselines.trivial import THUMB, thumbnails, train_trivial
from training.card import read_front_matter
from training.checkpoint import load_checkpoint, new_checkpoint
from training.config import resolve_config
from training.errors import CheckpointError
from training.inference import load_classifier
from training.model import to_model_input
from training.runtime import make_runtime


def test_fit_probe_separates_separable_data_and_early_stops() -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(200, 5, generator=g) * 3 + 10  # raw scale far from standardised
    y = x[:, 0] > 10
    probe, fit = fit_probe(x[:160], y[:160], x[160:], y[160:], ProbeConfig(epochs=300, patience=50), 0)
    with torch.no_grad():
        acc = float(((probe(x[160:]) > 0) == y[160:]).float().mean())
    assert acc >= 0.95 and fit.val_accuracy == pytest.approx(acc)
    assert fit.n_fit == 160 and fit.n_val == 40
    # more dimensions than fitting rows and noisy labels: the held-out loss turns up, training stops early
    xn = torch.randn(60, 200, generator=g)
    yn = (xn[:, 0] + 1.5 * torch.randn(60, generator=g)) > 0
    _, fit = fit_probe(xn[:40], yn[:40], xn[40:], yn[40:], ProbeConfig(epochs=3000, patience=50), 0)
    assert fit.best_step < fit.steps < 3000 and fit.steps - fit.best_step == 50


def test_fit_probe_needs_both_classes() -> None:
    x = torch.randn(10, 3)
    with pytest.raises(BaselineError, match="1 GO and 9 NO GO"):
        fit_probe(x, torch.arange(10) == 0, x, torch.arange(10) == 0, ProbeConfig(), 0)


def test_thumbnails_are_area_averages_of_the_image() -> None:
    img = torch.zeros(1, 3, 128, 128, dtype=torch.uint8)
    img[:, :, :64] = 255  # top half white
    t = thumbnails(to_model_input(img)).view(1, 3, THUMB, THUMB)
    assert t.shape == (1, 3, 16, 16)
    assert torch.allclose(t[0, :, :8], torch.ones(3, 8, 16)) and torch.allclose(t[0, :, 8:], torch.zeros(3, 8, 16))


def test_train_trivial_writes_metrics_checkpoint_and_card(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    inputs = baseline_inputs(gonet_dataset, tmp_path / "run")
    out = train_trivial(inputs)
    metrics = json.loads(out.metrics_path.read_text())
    assert metrics["variant"] == "trivial" and metrics["method"] == "trivial"
    assert metrics["n_test"] == len(inputs.test) == inputs.test.n_go + inputs.test.n_no_go
    # the factory's NO GO frames show a block across the view: 16x16 thumbnails mostly see it
    assert metrics["accuracy"] >= 0.7
    assert metrics["hz_batch1"] > 0 and metrics["hz_batched"] > 0 and metrics["hardware"]
    assert metrics["train_split"]["n"] == len(inputs.train) and metrics["test_split"]["buildings"] == ["gamma"]
    ckpt = load_checkpoint(inputs.run.checkpoint("trivial"), "trivial")
    assert ckpt.done and ckpt.extra["dim"] == 3 * THUMB * THUMB
    front = read_front_matter(inputs.run.model_card("trivial"))
    results = front["model-index"][0]["results"][0]["metrics"]
    assert {m["type"]: m["value"] for m in results}["accuracy"] == pytest.approx(metrics["accuracy"])
    assert "baseline" in front["tags"]
    # the checkpoint alone rebuilds the classifier, with the same predictions
    clf = load_classifier(inputs.run.root, "trivial", device="cpu")
    probs = clf.predict_go(inputs.test.images.permute(0, 2, 3, 1).numpy())
    acc = float(np.mean((probs >= 0.5) == inputs.test.go.numpy()))
    assert acc == pytest.approx(metrics["accuracy"])


def test_load_baseline_classifier_refuses_other_kinds(tmp_path: Path) -> None:
    ckpt = new_checkpoint("gan", resolve_config("cpu"))
    with pytest.raises(CheckpointError, match="kind 'gan' is not a baseline"):
        load_baseline_classifier(RunLayout(tmp_path), "gan", ckpt, make_runtime("cpu", "fp32"))
