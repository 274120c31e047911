"""The unsupervised score against a new building's own GO views: the ``unsup-<subset>-own`` variants.

GONet's anomaly score A (eq. 5) averages the residual maps |X - X'| and |f(X) - f(X')| over the image. On a
building the backbone never saw, some pixels reconstruct badly in *every* view (a textured wall, a bright window,
a floor pattern), and they weigh in A as much as an obstacle does. The building's calibration part holds its own
GO views without a label (Algorithm 1's auto-positives; contracts.md's calibration rules: no label read, no
evaluated frame in the part). So each pixel's residual is read against that building's mean residual at that
pixel over those views::

    A_own = (1 - lam) * wmean(R / mean_b(R)) + lam * wmean(D / mean_b(D))

with ``wmean`` the saliency-weighted mean of eq. 5 and ``mean_b`` the per-pixel mean over the building's
calibration auto-positives (floored at :data:`FLOOR` of its own average, so that a pixel the GO views reconstruct
perfectly does not divide by zero). A GO view of the building scores about 1; an obstacle raises the residual
where the building's GO views are reconstructed well. The ranking within the building changes, not only its
offset: that is what a per-building cut (:mod:`training.per_building`) cannot do.

The variant's cut is the same rule as a_th's (the ``eval.unsup_percentile`` of A over GO views), applied to the
building's own auto-positives: each building has its own a_th, and a building without a calibration part cannot
be scored (its evaluation says so). The form (the ratio to the mean, against a z-score with the mean and sd or
with the median and MAD, clamped or not) was chosen on the 12 validation buildings of the 36-building world
(docs/unsupervised.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from training.features import ExtractedFeatures

OWN_SUFFIX = "-own"
FLOOR = 1e-3  # the per-pixel mean is floored at this share of its own average over the image
OWN_SCALE = 0.1  # the classifier's score is sigmoid((a_th - A_own) / OWN_SCALE): A_own of a GO view is about 1


def is_own(name: str) -> bool:
    """Whether a variant (``unsup-R-own``) or subset (``R-own``) is scored against the building's own GO views."""
    return name.endswith(OWN_SUFFIX)


def own_variant(variant: str) -> str:
    """``unsup-R`` -> ``unsup-R-own``."""
    return variant + OWN_SUFFIX


def base_variant(variant: str) -> str:
    """``unsup-R-own`` -> ``unsup-R`` (the checkpoint it is scored from); other names unchanged."""
    return variant.removesuffix(OWN_SUFFIX)


@dataclass(frozen=True, eq=False)
class OwnMaps:
    """One building's mean residual maps (saliency-weighted, as the features hold them) over its calibration
    auto-positives."""

    building: str
    mean: dict[str, Tensor]  # "R": 3 x S x S, "D": C x s x s
    n_positives: int


def own_maps(building: str, part: ExtractedFeatures, positive: npt.NDArray[np.bool_]) -> OwnMaps:
    """The mean R and D maps (those ``part`` holds: a trivial reconstructor has R alone) over the rows of
    ``part`` that are auto-positives.

    Raises:
        ValueError: no positive row, or the part has neither R nor D maps.
    """
    idx = torch.as_tensor(np.flatnonzero(np.asarray(positive, bool)), dtype=torch.long)
    if idx.numel() == 0:
        raise ValueError(f"{building}: no calibration auto-positive to read its own GO views from")
    mean: dict[str, Tensor] = {k: part.feats[k][idx].double().mean(0) for k in ("R", "D") if k in part.feats}
    if not mean:
        raise ValueError(f"{building}: the calibration part has no R or D maps")
    return OwnMaps(building, mean, int(idx.numel()))


def _ratio_mean(maps: Tensor, mean: Tensor, weight: Tensor) -> Tensor:
    """Saliency-weighted mean over each row of ``maps / mean`` (both already weighted: the ratio is not)."""
    floor = FLOOR * float(mean.mean()) + 1e-12
    ratio = maps.double() / (mean.double() + floor)
    w = weight.double().view(1, 1, -1, 1)
    return (ratio * w).flatten(1).sum(1) / (float(w.sum()) * ratio.shape[1] * ratio.shape[3])


def own_scores_maps(r: Tensor | None, d: Tensor | None, maps: OwnMaps, subset: str, lam: float,
                    w_img: Tensor, w_feat: Tensor) -> Tensor:
    """A_own (module docstring) of a batch of R and D maps (N x C x H x W) against a building's mean maps;
    ``subset`` is the base one (``R``, ``D`` or ``RD``); ``w_img`` / ``w_feat`` the saliency rows (H values)."""
    r_s = _ratio_mean(r, maps.mean["R"], w_img) if "R" in subset and r is not None else None
    d_s = _ratio_mean(d, maps.mean["D"], w_feat) if "D" in subset and d is not None else None
    if subset == "R" and r_s is not None:
        return r_s
    if subset == "D" and d_s is not None:
        return d_s
    if subset == "RD" and r_s is not None and d_s is not None:
        return (1.0 - lam) * r_s + lam * d_s
    raise ValueError(f"own-view score of subset {subset!r} needs its maps")


def own_scores(feats: ExtractedFeatures, maps: OwnMaps, subset: str, lam: float, w_img: Tensor,
               w_feat: Tensor) -> npt.NDArray[np.float64]:
    """A_own of every row of ``feats`` (all of one building) against that building's ``maps``."""
    a = own_scores_maps(feats.feats.get("R"), feats.feats.get("D"), maps, subset, lam, w_img, w_feat)
    return np.asarray(a.numpy(), np.float64)


def own_a_th(part_positive_a: npt.NDArray[np.float64], percentile: float) -> float:
    """A building's own a_th: the ``percentile`` of A_own over its calibration auto-positives (our a_th rule)."""
    return float(np.percentile(np.asarray(part_positive_a, np.float64), percentile))


def building_scores(buildings: Sequence[str], feats: ExtractedFeatures,
                    maps: Mapping[str, OwnMaps], subset: str, lam: float, w_img: Tensor,
                    w_feat: Tensor) -> npt.NDArray[np.float64]:
    """A_own of each row of ``feats``, each against its own building's maps (``buildings``, one per row).

    Raises:
        KeyError: a row's building has no maps.
    """
    names = np.asarray(buildings, dtype=object)
    out = np.empty(len(names), np.float64)
    for b in sorted(set(names.tolist())):
        if b not in maps:
            raise KeyError(b)
        idx = np.flatnonzero(names == b)
        t = torch.as_tensor(idx, dtype=torch.long)
        sub = ExtractedFeatures(feats={k: v[t] for k, v in feats.feats.items() if k in ("R", "D")},
                                r_s=feats.r_s[idx], d_s=feats.d_s[idx])
        out[idx] = own_scores(sub, maps[b], subset, lam, w_img, w_feat)
    return out
