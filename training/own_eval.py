"""Evaluating an ``unsup-<subset>-own`` variant (:mod:`training.own_maps`) inside ``gonogo-train evaluate``.

The twin has no checkpoint of its own: it is its base unsupervised variant's (``unsup-R`` for ``unsup-R-own``,
the same backbone, subset and lambda), scored against each building's own GO views. Every validation and test
building needs calibration auto-positives for it; :func:`training.evaluate.evaluate_run` skips the twin, with a
line in the log, where one has none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from training.checkpoint import Checkpoint
from training.features import ExtractedFeatures, GONetBackbone
from training.metrics import features_label, metrics_row
from training.own_maps import OwnMaps, building_scores, own_a_th, own_scores
from training.per_building import CalibrationFeatures, label_free_cuts
from training.throughput import Throughput

Weights = tuple[Any, Any]


def own_twin(ckpt: Checkpoint) -> Checkpoint:
    """An unsupervised checkpoint as its ``-own`` twin (extra ``maps`` = ``own``)."""
    return replace(ckpt, extra={**ckpt.extra, "maps": "own"})


def _weights(backbone: GONetBackbone) -> Weights:
    return backbone.w_img.cpu(), backbone.w_feat.cpu()  # type: ignore[operator]


def _params(ckpt: Checkpoint) -> tuple[str, float, float]:
    e = ckpt.extra
    return str(e["subset"]), float(e["lam"]), float(e.get("percentile", 95.0))


def own_part_scores(ckpt: Checkpoint, cal_feats: Mapping[str, CalibrationFeatures], own: Mapping[str, OwnMaps],
                    backbone: GONetBackbone) -> tuple[dict[str, npt.NDArray[np.float64]], dict[str, float],
                                                      dict[str, dict[str, float]]]:
    """The twin over each building's calibration part: -A_own of every frame, the building's own a_th (the a_th
    rule's percentile of A_own over its auto-positives) and the label-free cuts on -A_own
    (:func:`training.per_building.label_free_cuts`, the own a_th as the variant's own cut)."""
    subset, lam, pct = _params(ckpt)
    w_img, w_feat = _weights(backbone)
    scores = {b: -own_scores(f.part, own[b], subset, lam, w_img, w_feat) for b, f in cal_feats.items()}
    a_th = {b: own_a_th(-scores[b][f.positive], pct) for b, f in cal_feats.items()}
    cuts = {b: label_free_cuts(scores[b][f.positive], scores[b], -a_th[b], probability=False)
            for b, f in cal_feats.items()}
    return scores, a_th, cuts


def own_predictions(ckpt: Checkpoint, buildings: Sequence[str], feats: ExtractedFeatures,
                    own: Mapping[str, OwnMaps], a_th: Mapping[str, float], backbone: GONetBackbone
                    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64], dict[str, float]]:
    """The twin on one split: GO (A_own below the row's building's own a_th), the score -A_own, and the cuts
    used, per building."""
    subset, lam, _ = _params(ckpt)
    w_img, w_feat = _weights(backbone)
    a = building_scores(buildings, feats, own, subset, lam, w_img, w_feat)
    names = np.asarray(buildings, dtype=object)
    th_row = np.empty_like(a)
    used = {}
    for b in sorted(set(buildings)):
        th_row[names == b] = used[b] = float(a_th[b])
    return a < th_row, -a, used


def own_row(variant: str, ckpt: Checkpoint, go: npt.NDArray[np.bool_], buildings: Sequence[str],
            pred: npt.NDArray[np.bool_], score: npt.NDArray[np.float64], thresholds: Mapping[str, float],
            speed: Throughput, common: dict[str, Any], own: Mapping[str, OwnMaps]) -> tuple[dict[str, Any], str]:
    """The twin's metrics row on the test split and the card's paragraph on it."""
    subset, lam, pct = _params(ckpt)
    per_building = ", ".join(f"{b} {t:.4f}" for b, t in thresholds.items())
    positives = ", ".join(f"{b} {own[b].n_positives}" for b in buildings)
    notes = (f"{common['profile']} profile, {common['image_size']}px; A_own: each pixel's residual over the "
             f"building's mean residual on its calibration auto-positives ({positives}); a_th per building = "
             f"{pct:g}th pct of A_own on them ({per_building})")
    row = metrics_row(variant, "unsupervised", f"{features_label(subset)}, own GO views", go, pred, score, speed,
                      notes, threshold=float(np.mean(list(thresholds.values()))), percentile=pct, maps="own",
                      building_thresholds=dict(thresholds), **common)
    extra = (f"Scored against each building's own GO views (`training.own_maps`): A_own divides each pixel's "
             f"residual by the building's mean residual at that pixel over its calibration auto-positives (no label "
             f"read), with lambda = {lam:g}. The AUROC is that of -A_own; the cut is each test building's own a_th "
             f"({per_building}), the {pct:g}th percentile of A_own over those views. The paper's fixed a_th does "
             f"not apply: A_own of a GO view is about 1 on every building.")
    return row, extra
