"""What every baseline shares: its inputs, scoring the test set, and writing ``metrics.json`` and the card.

A baseline gets a :class:`BaselineInputs` (the run, its resolved config, the runtime and both labeled sets,
loaded once by :mod:`training.data`), scores the test set through a :class:`~training.classifier.GoNoGoClassifier`,
measures it with :func:`training.throughput.measure_classifier`, and writes
``RUN_DIR/<variant>/metrics.json`` (the evaluation's row format: the TABLE4 columns plus details, and each test
building's figures on its own in ``per_building``, as GONet's rows have them) and the model card
(:func:`training.card.write_model_card`) through :func:`finish_variant`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from schemas.layout import RunLayout
from training.card import write_model_card
from training.classifier import GoNoGoClassifier
from training.config import TrainConfig
from training.data import LabeledSet, flip
from training.holdout import holdout_split
from training.metrics import metrics_row, write_metrics
from training.per_building import building_figures
from training.runtime import Runtime
from training.throughput import TIMING_METHOD, Throughput, measure_classifier
from training.variants import CANONICAL_ROWS, VariantSpec

SPECS: Mapping[str, VariantSpec] = {s.variant: s for s in CANONICAL_ROWS}

RANDOM_INIT_WARNING = (
    "RANDOM INIT: no ImageNet weights were given, so this ResNet's features come from a randomly initialised "
    "network; this row is NOT the paper's ImageNet-feature baseline"
)


@dataclass(frozen=True)
class BaselineInputs:
    """Everything a baseline needs, prepared once by the ablation."""

    run: RunLayout
    config: TrainConfig
    runtime: Runtime
    train: LabeledSet
    test: LabeledSet
    dataset: Path
    seed: int = 0


@dataclass(frozen=True)
class BaselineOutcome:
    """What a baseline wrote."""

    variant: str
    metrics: dict[str, Any]
    metrics_path: Path
    checkpoint: Path | None
    card: Path | None
    warnings: tuple[str, ...]
    seconds: float


def nhwc(images_u8: torch.Tensor) -> npt.NDArray[np.uint8]:
    """uint8 N x 3 x H x W tensor -> N x H x W x 3 array (what users pass to a classifier)."""
    return np.ascontiguousarray(images_u8.permute(0, 2, 3, 1).numpy())


def test_probabilities(clf: GoNoGoClassifier, test: LabeledSet, batch_size: int = 64) -> npt.NDArray[np.float64]:
    """P(GO) of every test image through the classifier's whole pipeline."""
    parts = [clf.prob_from_tensor(test.images[i:i + batch_size]).double().numpy()
             for i in range(0, len(test), batch_size)]
    return np.concatenate(parts) if parts else np.empty(0)


def evaluate_classifier(clf: GoNoGoClassifier, inputs: BaselineInputs) -> tuple[npt.NDArray[np.float64], Throughput]:
    """P(GO) of the test set, and the pipeline's speed and memory (:func:`training.throughput.measure_classifier`)."""
    probs = test_probabilities(clf, inputs.test)
    ev = inputs.config.eval
    return probs, measure_classifier(clf, inputs.test.images, ev.speed_batch, ev.speed_seconds)


def split_summary(s: LabeledSet) -> dict[str, Any]:
    """Counts and fingerprints of a labeled set, for metrics.json."""
    return {"n": len(s), "n_go": s.n_go, "n_no_go": s.n_no_go, "buildings": sorted(set(s.buildings)),
            "split_fingerprint": s.split_fingerprint, "labels_fingerprint": s.labels_fingerprint}


def _clean(value: Any) -> Any:
    if isinstance(value, float) and (math.isnan(value) or math.isinf(value)):
        return None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def finish_variant(inputs: BaselineInputs, variant: str, y_pred_go: npt.ArrayLike, score_go: npt.ArrayLike | None,
                   speed: Throughput | None, notes: list[str], *, test: LabeledSet | None = None,
                   summary: str = "", stages: str = "", extra_metrics: str = "", extra_tags: list[str] | None = None,
                   **extra: Any) -> tuple[Path, dict[str, Any], Path]:
    """Write a baseline's ``metrics.json`` (the evaluation's row format) and its model card.

    Args:
        inputs: the baseline's inputs.
        variant: the variant folder name.
        y_pred_go: predictions on ``test`` (default: the whole test set).
        score_go: a score where higher means GO (for the AUROC), or None.
        speed: the pipeline's throughput and memory, or None.
        notes: caveats for Table IV's notes column.
        test: the images scored when not the whole test set (AnoGAN's subset).
        summary: the card's opening paragraph.
        stages: markdown lines on how the baseline was trained.
        extra_metrics: markdown under the card's metrics table.
        extra_tags: more card tags.
        **extra: more metrics.json keys.

    Returns:
        The metrics path, the row written and the card path.
    """
    spec = SPECS[variant]
    scored = test if test is not None else inputs.test
    row = metrics_row(variant, spec.method, spec.features, scored.go.numpy(), y_pred_go, score_go, speed,
                      "; ".join(n for n in notes if n),
                      hardware=inputs.runtime.description, timing_method=TIMING_METHOD,
                      profile=inputs.config.profile, train_split=split_summary(inputs.train),
                      test_split=split_summary(inputs.test), **extra)
    if score_go is not None:  # each test building on its own, as GONet's rows are (the fold sweep's table)
        row["per_building"] = building_figures(
            "test", scored.buildings, scored.go.numpy().astype(bool), np.asarray(y_pred_go, dtype=bool),
            np.asarray(score_go, dtype=np.float64))
    row = _clean(row)
    path = write_metrics(inputs.run, variant, row)
    card = write_model_card(inputs.run, variant, row, summary=summary, stages=stages, extra_metrics=extra_metrics,
                            extra_tags=["baseline", *(extra_tags or [])])
    return path, row, card


@dataclass(frozen=True)
class HoldoutRows:
    """The train split's labeled set cut into fitting and held-out images (GONet's FC split)."""

    fit_images: torch.Tensor
    fit_go: torch.Tensor
    val_images: torch.Tensor
    val_go: torch.Tensor


def holdout_rows(train: LabeledSet, config: TrainConfig, seed: int) -> HoldoutRows:
    """The same hold-out of whole recordings as the FC layer's (:func:`training.holdout.holdout_split`), with
    each frame's mirrored twin on its side when ``fc.flips`` (as for the FC layer).

    Raises:
        TrainingDataError: no hold-out leaves two frames of each class to fit on.
    """
    split = holdout_split(train, config.fc.val_fraction, seed, config.fc.holdout_guard_s)
    fit_idx, val_idx = split.fit, split.val
    fit_t, val_t = torch.from_numpy(fit_idx).long(), torch.from_numpy(val_idx).long()

    def rows(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        imgs, go = train.images[idx], train.go[idx]
        if config.fc.flips:
            return torch.cat([imgs, flip(imgs)]), torch.cat([go, go])
        return imgs, go

    fi, fg = rows(fit_t)
    vi, vg = rows(val_t)
    return HoldoutRows(fi, fg, vi, vg)
