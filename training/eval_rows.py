"""Table IV's metrics rows of a GONet variant (``metrics.json``'s top level) and the card text beside them."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from training.checkpoint import Backbone, Checkpoint
from training.eval_sets import EvalSet, Scores
from training.features import anomaly_score
from training.inference import is_calibrated
from training.metrics import binary_metrics, features_label, metrics_row
from training.throughput import Throughput


def fmt(v: float | None) -> str:
    """A figure to 3 decimals, or ``n/a``."""
    return "n/a" if v is None else f"{v:.3f}"


def fc_row(variant: str, ckpt: Checkpoint, go: npt.NDArray[np.bool_], scores: Scores, speed: Throughput,
            backbone: Backbone, common: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """An FC variant's row and the card's extra text (none)."""
    calibrated = is_calibrated(ckpt)
    notes = (f"{common['profile']} profile, {common['image_size']}px; GAN {backbone.gan.step} steps; "
             f"FC best epoch {ckpt.extra.get('best_epoch')}"
             f"{'; features calibrated per building' if calibrated else ''}")
    row = metrics_row(variant, "near-unsupervised", features_label(str(ckpt.extra["subset"])), go, scores.pred,
                      scores.score, speed, notes, threshold=float(ckpt.extra.get("threshold", 0.5)),
                      val_accuracy=float(ckpt.extra.get("val_accuracy", float("nan"))), **common)
    return row, ""


def unsup_row(variant: str, ckpt: Checkpoint, test: EvalSet, scores: Scores, speed: Throughput,
               common: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """An unsupervised variant's row (with its figures at the paper's fixed a_th) and the card's extra text."""
    e = ckpt.extra
    subset, lam, th = str(e["subset"]), float(e["lam"]), float(e["threshold"])
    go = test.go
    a = anomaly_score(test.feats.r_s, test.feats.d_s, lam, subset)
    paper_th = float(e.get("paper_threshold", 0.17))
    pm = binary_metrics(go, a < paper_th)
    pct = float(e.get("percentile", 0))
    calibrated = is_calibrated(ckpt)
    per_building = ", ".join(f"{b} {t:.4f}" for b, t in scores.thresholds.items())
    cut = (f"a_th per building = {pct:g}th pct of A on its calibration auto-positives ({per_building}); train a_th "
           f"{th:.4f}" if calibrated else f"a_th {th:.4f} = {pct:g}th pct of A")
    notes = (f"{common['profile']} profile, {common['image_size']}px; {cut} "
             f"on {e.get('n_positives')} train positives kept out of the GAN pool (no negatives); at the paper's "
             f"{paper_th}: "
             f"accuracy {pm.accuracy:.3f}")
    row = metrics_row(variant, "unsupervised", features_label(subset), go, scores.pred, scores.score, speed, notes,
                      threshold=th, percentile=e.get("percentile"), paper_threshold=paper_th,
                      paper_threshold_metrics=pm.to_dict(), building_thresholds=scores.thresholds, **common)
    extra = (f"At the paper's fixed threshold a_th = {paper_th}: accuracy {pm.accuracy:.4f}, recall GO "
             f"{pm.recall_go:.4f}, recall NO GO {pm.recall_no_go:.4f}, F1 {pm.f1:.4f}. The AUROC is that of -A"
             f"{' less the building a_th, in units of its spread' if calibrated else ''}.")
    if calibrated:
        extra += (f" Calibrated per building (a cut): A is compared with each test building's own a_th "
                  f"({per_building}), the percentile of A on the auto-positives of its calibration part.")
    return row, extra
