"""The trivial reconstructors' figures per building, and their twins read against each building's own GO views.

GONet's unsupervised rows are scored per held-out building (:mod:`training.per_building`) and have twins that
read each pixel's residual against the building's own GO views (:mod:`training.own_maps`). A reviewer compares
like with like, so each trivial reconstructor row gets the same: its figures per validation and test building
(at its a_th, with the label-free cut rules from the building's calibration part), and a twin ``recon-<name>-own``
whose A_own divides each pixel's residual by the building's mean residual at that pixel over its calibration
auto-positives, cut at each building's own a_th (the same percentile rule). No label is read for either; no
evaluated frame is in a calibration part.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from torch import Tensor

from training.baselines.reconstructors import Reconstructor
from training.config import FeatureConfig
from training.features import ExtractedFeatures, saliency_rows
from training.metrics import auroc, binary_metrics
from training.own_maps import building_scores, own_a_th, own_maps, own_scores
from training.per_building import building_figures, label_free_cuts


@dataclass(frozen=True, eq=False)
class Part:
    """One building's calibration part as images: every frame, and which are auto-positives."""

    images: Tensor  # uint8 N x 3 x S x S
    positive: npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class Scored:
    """One split scored by a reconstructor: its buildings, labels and residual maps."""

    split: str
    buildings: tuple[str, ...]
    go: npt.NDArray[np.bool_]
    maps: Tensor  # N x 3 x S x S, saliency-weighted


@dataclass(frozen=True)
class BuildingRows:
    """A reconstructor's per-building block, and its own-view twin's per-building block, test predictions, val
    block and each building's own a_th."""

    per_building: dict[str, dict[str, Any]]
    twin_per_building: dict[str, dict[str, Any]]
    twin_pred: npt.NDArray[np.bool_]
    twin_score: npt.NDArray[np.float64]
    twin_val: dict[str, Any] | None
    twin_thresholds: dict[str, float]


def _feats(maps: Tensor) -> ExtractedFeatures:
    zeros = np.zeros(int(maps.shape[0]), np.float64)
    return ExtractedFeatures(feats={"R": maps}, r_s=zeros, d_s=zeros)


def _r_s(maps: Tensor, weight: Tensor) -> npt.NDArray[np.float64]:
    """R_s from weighted maps (eq. 7's normalisation)."""
    w = weight.view(1, 1, -1, 1)
    out: npt.NDArray[np.float64] = (maps.double().flatten(1).sum(1)
                                    / (float(w.sum()) * maps.shape[1] * maps.shape[3])).numpy()
    return out


def building_rows(model: Reconstructor, cfg: FeatureConfig, splits: Sequence[Scored], parts: Mapping[str, Part],
                  a_th: float, percentile: float) -> BuildingRows | None:
    """Per building, a reconstructor at its a_th and at the label-free cuts of each building's part, and its twin
    against the building's own GO views; None where an evaluated building has no part (no twin then)."""
    evaluated = sorted({b for s in splits for b in s.buildings})
    if any(b not in parts for b in evaluated):
        return None
    size = int(splits[0].maps.shape[2])
    weight = saliency_rows(size, cfg).double()
    part_maps = {b: model.residual_maps(parts[b].images, cfg) for b in evaluated}
    own = {b: own_maps(b, _feats(m), parts[b].positive) for b, m in part_maps.items()}
    raw_cuts, own_cuts, own_th = {}, {}, {}
    for b, m in part_maps.items():
        pos = parts[b].positive
        s_raw = -_r_s(m, weight)
        raw_cuts[b] = label_free_cuts(s_raw[pos], s_raw, -a_th, probability=False)
        s_own = -own_scores(_feats(m), own[b], "R", 0.0, weight, weight)
        own_th[b] = own_a_th(-s_own[pos], percentile)
        own_cuts[b] = label_free_cuts(s_own[pos], s_own, -own_th[b], probability=False)
    per_building: dict[str, dict[str, Any]] = {}
    twin: dict[str, dict[str, Any]] = {}
    twin_pred = np.empty(0, bool)
    twin_score = np.empty(0, np.float64)
    twin_val = None
    for s in splits:
        r = _r_s(s.maps, weight)
        per_building |= building_figures(s.split, s.buildings, s.go, r < a_th, -r, raw_cuts)
        a = building_scores(s.buildings, _feats(s.maps), own, "R", 0.0, weight, weight)
        th_row = np.asarray([own_th[b] for b in s.buildings], np.float64)
        pred = a < th_row
        twin |= building_figures(s.split, s.buildings, s.go, pred, -a, own_cuts)
        if s.split == "test":
            twin_pred, twin_score = pred, -a
        elif s.split == "val":
            twin_val = {"split": "val", "buildings": sorted(set(s.buildings)),
                        **binary_metrics(s.go, pred).to_dict(), "auroc": auroc(s.go, -a),
                        "thresholds": {b: own_th[b] for b in sorted(set(s.buildings))}}
    test_buildings = sorted({b for s in splits if s.split == "test" for b in s.buildings})
    return BuildingRows(per_building, twin, twin_pred, twin_score, twin_val,
                        {b: own_th[b] for b in test_buildings})


def scored(split: str, buildings: Sequence[str], go: npt.NDArray[np.bool_], images: Tensor,
           model: Reconstructor, cfg: FeatureConfig) -> Scored:
    """A split's residual maps under ``model``."""
    return Scored(split, tuple(buildings), np.asarray(go, bool), model.residual_maps(images, cfg))

