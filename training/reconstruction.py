"""Does the backbone reconstruct? X' = Gen(Gen^-1(X)) against the plainest prediction, the mean image.

The unsupervised variants (and the R and D features) rest on X' being close to X for frames like the ones the
GAN trained on. A GAN and Gen^-1 trained too briefly (a budget cut on a slow machine, a short schedule) give an
X' that is a noisy average view: its residual R_s then measures how far a frame is from the average view, not
how novel it is, and an obstacle filling the lens in the building's colour can score lower than a corridor.

The check: on the train positives that neither the GAN nor Gen^-1 trained on (the ones a_th comes from), the
mean R_s of X - X' beside the mean R_s of X - M, where M is those positives' own per-pixel mean image, with
the same saliency weights (eq. 7). A ratio of 1 or more means X' carries nothing about a frame beyond the
average view: every run's log says so as a WARNING and the cards of the variants that use R or D say so.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from training.config import FeatureConfig
from training.features import saliency_rows, weighted_rs
from training.model import to_model_input

# R_s / R_s(mean image) at or above this: the reconstruction is no better than the average view
POOR_RATIO = 1.0
MIN_POSITIVES = 2  # one image is its own mean image


def mean_image_residuals(images_u8: Tensor, cfg: FeatureConfig) -> npt.NDArray[np.float64]:
    """Per image, the saliency-weighted mean |X - M| (as R_s is computed), M the images' per-pixel mean."""
    x = to_model_input(images_u8)
    m = x.mean(0, keepdim=True)
    r = weighted_rs(x, m, saliency_rows(x.shape[2], cfg).view(1, 1, -1, 1))
    out: npt.NDArray[np.float64] = r.double().numpy()
    return out


@dataclass(frozen=True)
class ReconstructionCheck:
    """Mean R_s of the reconstructions beside that of the mean image, on ``n`` unseen train positives."""

    r_s: float
    mean_image_r_s: float
    n: int
    # the trivial reconstructors' mean R_s on the same positives (training.baselines.reconstructors), name -> R_s
    baselines: tuple[tuple[str, float], ...] = ()

    def with_baselines(self, residuals: Mapping[str, float]) -> ReconstructionCheck:
        """The same check with the trivial reconstructors' R_s beside it."""
        return ReconstructionCheck(self.r_s, self.mean_image_r_s, self.n, tuple(sorted(residuals.items())))

    def baseline_ratios(self) -> dict[str, float]:
        """R_s of X - X' over each trivial reconstructor's R_s (below 1: X' is closer than it)."""
        return {k: (self.r_s / v if v > 0 else float("inf")) for k, v in self.baselines}

    def baselines_line(self) -> str:
        """'; against ...' for :meth:`line`, empty without baselines."""
        if not self.baselines:
            return ""
        parts = ", ".join(f"{k} R_s {v:.4f} (ratio {self.r_s / v:.2f})" if v > 0 else f"{k} R_s 0"
                          for k, v in self.baselines)
        return f"; against the trivial reconstructors: {parts}"

    @property
    def ratio(self) -> float:
        return self.r_s / self.mean_image_r_s if self.mean_image_r_s > 0 else float("inf")

    @property
    def poor(self) -> bool:
        return self.ratio >= POOR_RATIO

    def line(self) -> str:
        """One sentence for a log line or a card."""
        verdict = ("X' is no closer to X than the mean image is: it carries nothing about a frame beyond the "
                   "average view, so R, D and the anomaly score A measure distance from that view, not novelty "
                   "(train the GAN and Gen^-1 longer, e.g. without the budgets: --set gan.budget_s=0 "
                   "--set invgen.budget_s=0)"
                   if self.poor else "X' is closer to X than the mean image is")
        return (f"reconstruction check: R_s {self.r_s:.4f} on {self.n} unseen train positives against "
                f"{self.mean_image_r_s:.4f} for their mean image (ratio {self.ratio_text}): {verdict}"
                f"{self.baselines_line()}")

    @property
    def ratio_text(self) -> str:
        return f"{self.ratio:.2f}" if math.isfinite(self.ratio) else "inf"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ReconstructionCheck:
        """From a ``metrics.json`` ``reconstruction`` entry (:meth:`to_dict`)."""
        base = d.get("baselines") or {}
        return cls(float(d["r_s"]), float(d["mean_image_r_s"]), int(d["n"]),
                   tuple(sorted((str(k), float(v)) for k, v in base.items())))

    def to_dict(self) -> dict[str, Any]:
        """For metrics.json: an infinite ratio (identical positives, so their mean image is exact) as None."""
        ratio = self.ratio if math.isfinite(self.ratio) else None
        out: dict[str, Any] = {"r_s": self.r_s, "mean_image_r_s": self.mean_image_r_s, "n": self.n,
                               "ratio": ratio, "poor": self.poor}
        if self.baselines:
            out["baselines"] = dict(self.baselines)
            out["baseline_ratios"] = {k: (v if math.isfinite(v) else None) for k, v in self.baseline_ratios().items()}
        return out


def check_reconstruction(images_u8: Tensor, r_s: npt.NDArray[np.float64] | Tensor,
                         cfg: FeatureConfig) -> ReconstructionCheck:
    """The check for positives ``images_u8`` whose reconstruction residuals R_s are ``r_s``.

    Raises:
        ValueError: fewer than 2 images (one image is its own mean), or ``r_s`` not one value per image.
    """
    r = np.asarray(r_s.detach().cpu() if isinstance(r_s, Tensor) else r_s, dtype=np.float64)
    n = int(images_u8.shape[0])
    if n < MIN_POSITIVES or r.shape != (n,):
        raise ValueError(f"need one R_s per image and at least {MIN_POSITIVES} images: {n} image(s), R_s of "
                         f"shape {r.shape}")
    with torch.no_grad():
        base = mean_image_residuals(images_u8, cfg)
    return ReconstructionCheck(float(r.mean()), float(base.mean()), n)


def recorded_check(metrics: Iterable[Mapping[str, Any]]) -> ReconstructionCheck | None:
    """The check recorded in a run's variants' ``metrics.json`` contents (the first that has one; all GONet
    variants of one evaluation record the same), None where none does."""
    for m in metrics:
        rec = m.get("reconstruction")
        if isinstance(rec, Mapping):
            return ReconstructionCheck.from_dict(rec)
    return None
