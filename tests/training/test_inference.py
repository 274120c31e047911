"""`load_classifier(...).predict_go`: the API the costmap uses."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_checkpoint, save_checkpoint
from training.data import load_labeled
from training.errors import CheckpointError
from training.inference import load_classifier
from training.metrics import binary_metrics


def test_predict_go_matches_the_evaluation(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    clf = load_classifier(tiny_run, "fc-RDF", device="cpu")
    test = load_labeled(gonet_dataset.layout, "test", clf.image_size)
    images = test.images.permute(0, 2, 3, 1).numpy()
    p = clf.predict_go(images, batch_size=5)
    assert p.shape == (len(test),) and p.dtype == np.float64
    assert ((p >= 0) & (p <= 1)).all()
    metrics = json.loads(RunLayout(tiny_run).metrics("fc-RDF").read_text())
    m = binary_metrics(test.go.numpy(), p >= 0.5)
    # the pipeline (bf16 where supported) and the feature path of the evaluation agree
    assert abs(m.accuracy - metrics["accuracy"]) <= 2 / len(test)


def test_predict_go_resizes_any_input_size(tiny_run: Path) -> None:
    clf = load_classifier(tiny_run, "fc-R", device="cpu")
    rng = np.random.default_rng(0)
    big = rng.integers(0, 256, (3, 128, 128, 3), dtype=np.uint8)
    small = np.stack([__import__("cv2").resize(im, (32, 32), interpolation=3) for im in big])
    assert np.allclose(clf.predict_go(big), clf.predict_go(small), atol=1e-5)
    assert clf.predict_go(big[0]).shape == (1,)


def test_unsup_score_is_half_at_the_threshold(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    clf = load_classifier(tiny_run, "unsup-RD", device="cpu")
    ckpt = load_checkpoint(RunLayout(tiny_run).checkpoint("unsup-RD"))
    test = load_labeled(gonet_dataset.layout, "test", clf.image_size)
    p = clf.predict_go(test.images.permute(0, 2, 3, 1).numpy())
    metrics = json.loads(RunLayout(tiny_run).metrics("unsup-RD").read_text())
    assert metrics["threshold"] == pytest.approx(ckpt.extra["threshold"])
    # GO iff A < a_th iff score > 0.5
    m = binary_metrics(test.go.numpy(), p > 0.5)
    assert abs(m.accuracy - metrics["accuracy"]) <= 2 / len(test)


def test_load_classifier_errors(run_copy: Path) -> None:
    with pytest.raises(CheckpointError, match="not trained in this run"):
        load_classifier(run_copy, "fc-XYZ")
    # a variant trained against another GAN is refused, not silently paired with new weights
    run = RunLayout(run_copy)
    ckpt = load_checkpoint(run.checkpoint("fc-RDF"))
    ckpt.extra["gan_token"] = "0" * 16
    save_checkpoint(run.checkpoint("fc-RDF"), ckpt)
    with pytest.raises(CheckpointError, match="another GAN"):
        load_classifier(run_copy, "fc-RDF")
