"""The reconstruction check: R_s of X - X' beside R_s of X less the mean image, on unseen train positives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_backbone, load_checkpoint
from training.config import FeatureConfig
from training.data import load_labeled
from training.features import extract_features
from training.reconstruction import (
    POOR_RATIO,
    ReconstructionCheck,
    check_reconstruction,
    mean_image_residuals,
    recorded_check,
)
from training.runtime import make_runtime
from training.sweep import schedule_lines
from training.table4 import write_table4
from training.train_fc import unseen_positives


def _images(bottom_a: int, bottom_b: int, size: int = 8) -> torch.Tensor:
    """Two grey images at 128 (0 in model units) whose bottom row is ``bottom_a`` / ``bottom_b``."""
    x = torch.full((2, 3, size, size), 128, dtype=torch.uint8)
    x[0, :, -1, :] = bottom_a
    x[1, :, -1, :] = bottom_b
    return x


def test_mean_image_residual_uses_the_saliency_weights_of_r_s() -> None:
    # the mean image is 0 everywhere; only the bottom row differs from it, by 0.5 (64 / 128)
    x = _images(192, 64)
    weighted = mean_image_residuals(x, FeatureConfig(saliency_weight=2.0, saliency_fraction=0.125))
    # 8 rows, the bottom one counts twice: (2 x 0.5) / (7 + 2)
    assert weighted == pytest.approx([1 / 9, 1 / 9])
    plain = mean_image_residuals(x, FeatureConfig(saliency_weight=1.0, saliency_fraction=0.0))
    assert plain == pytest.approx([0.5 / 8, 0.5 / 8])
    assert mean_image_residuals(_images(128, 128), FeatureConfig()) == pytest.approx([0.0, 0.0])


def test_the_verdict_turns_at_the_mean_image() -> None:
    x = _images(192, 64)
    base = float(mean_image_residuals(x, FeatureConfig()).mean())
    good = check_reconstruction(x, np.array([base / 2, base / 2]), FeatureConfig())
    assert good.ratio == pytest.approx(0.5) and not good.poor and "closer to X than the mean image" in good.line()
    same = check_reconstruction(x, torch.tensor([base, base]), FeatureConfig())
    assert same.ratio == pytest.approx(POOR_RATIO) and same.poor
    assert "no closer to X than the mean image" in same.line() and "gan.budget_s=0" in same.line()
    assert same.to_dict() == {"r_s": same.r_s, "mean_image_r_s": base, "n": 2, "ratio": same.ratio, "poor": True}
    assert ReconstructionCheck.from_dict(same.to_dict()) == same  # what Table IV and a sweep read back
    assert recorded_check([{}, {"reconstruction": good.to_dict()}, {"reconstruction": same.to_dict()}]) == good
    assert recorded_check([{"accuracy": 0.5}]) is None
    same_images = ReconstructionCheck(0.1, 0.0, 3)  # identical positives: any residual is worse than their mean
    assert same_images.poor and same_images.to_dict()["ratio"] is None  # metrics.json stays valid JSON
    assert same_images.ratio_text == "inf"
    with pytest.raises(ValueError, match="one R_s per image"):
        check_reconstruction(x, np.array([0.1]), FeatureConfig())
    with pytest.raises(ValueError, match="at least 2 images"):
        check_reconstruction(x[:1], np.array([0.1]), FeatureConfig())


def test_evaluate_records_the_check_on_the_unseen_positives(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    cfg = load_checkpoint(run.gan_checkpoint, "gan").train_config
    backbone = load_backbone(run, cfg.features)
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    rt.prepare(backbone.module)
    train = load_labeled(gonet_dataset.layout, "train", cfg.model.image_size)
    pos = unseen_positives(run, backbone, train)
    images = train.images[torch.as_tensor(np.flatnonzero(pos))]
    r_s = extract_features(backbone.module, images, rt, keep="").r_s
    rec = json.loads(run.metrics("unsup-RD").read_text())["reconstruction"]
    assert rec["n"] == int(pos.sum()) > 0
    assert rec["r_s"] == pytest.approx(float(r_s.mean()), rel=1e-5)
    assert rec["mean_image_r_s"] == pytest.approx(float(mean_image_residuals(images, cfg.features).mean()), rel=1e-5)
    assert rec["poor"] == (rec["ratio"] >= POOR_RATIO)
    # every GONet variant's metrics carry it; the cards of those that use R or D say it, F alone does not
    assert json.loads(run.metrics("fc-F").read_text())["reconstruction"] == rec
    assert "reconstruction check" in run.model_card("unsup-RD").read_text()
    assert "reconstruction check" in run.model_card("fc-RDF").read_text()
    assert "reconstruction check" not in run.model_card("fc-F").read_text()
    # a sweep's schedule bullet carries the ratio
    (line,) = schedule_lines([(0, run)])
    assert f"reconstruction ratio {rec['ratio']:.2f}" in line


def test_table4_warns_when_the_backbone_does_not_reconstruct(run_copy: Path) -> None:
    run = RunLayout(run_copy)
    for poor in (True, False):
        for path in sorted(run.root.glob("*/metrics.json")):
            raw = json.loads(path.read_text())
            if "reconstruction" not in raw:
                continue
            raw["reconstruction"] = {"r_s": 0.25, "mean_image_r_s": 0.125 if poor else 0.5, "n": 100,
                                     "ratio": 2.0 if poor else 0.5, "poor": poor}
            path.write_text(json.dumps(raw))
        md = write_table4(run).markdown.read_text()
        said = "WARNING: the GAN and Gen^-1 do not reconstruct:** R_s of X - X' is 0.2500 on 100"
        assert (said in md) == poor
        if poor:
            assert "(ratio 2.00)" in md
