"""A variant's metrics as in the paper's Table IV (GO is the positive class), and its ``metrics.json``.

:func:`binary_metrics` and :func:`auroc` score predictions; :func:`metrics_row` assembles the row every
trainer and baseline writes to ``RUN_DIR/<variant>/metrics.json`` (:func:`write_metrics`): the TABLE4 columns
of :mod:`schemas.tables` except ``paper_accuracy``, then the variant's extras.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from schemas.io import atomic_write_json
from schemas.layout import RunLayout

if TYPE_CHECKING:
    from training.throughput import Throughput

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BinaryMetrics:
    """Accuracy, precision/recall/F1 of GO, both per-class recalls and counts."""

    accuracy: float
    precision: float
    recall: float
    f1: float
    recall_go: float
    recall_no_go: float
    n: int
    n_go: int
    n_no_go: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def _safe_div(a: float, b: float) -> float:
    return float(a / b) if b else 0.0


def binary_metrics(y_true_go: npt.ArrayLike, y_pred_go: npt.ArrayLike) -> BinaryMetrics:
    """Metrics of boolean predictions ``y_pred_go`` against truth ``y_true_go`` (True = GO)."""
    t = np.asarray(y_true_go, dtype=bool)
    p = np.asarray(y_pred_go, dtype=bool)
    if t.shape != p.shape:
        raise ValueError(f"shape mismatch {t.shape} vs {p.shape}")
    tp = float(np.sum(t & p))
    tn = float(np.sum(~t & ~p))
    fp = float(np.sum(~t & p))
    fn = float(np.sum(t & ~p))
    precision = _safe_div(tp, tp + fp)
    recall = _safe_div(tp, tp + fn)
    return BinaryMetrics(
        accuracy=_safe_div(tp + tn, t.size),
        precision=precision,
        recall=recall,
        f1=_safe_div(2 * precision * recall, precision + recall),
        recall_go=recall,
        recall_no_go=_safe_div(tn, tn + fp),
        n=int(t.size),
        n_go=int(t.sum()),
        n_no_go=int((~t).sum()),
    )


def auroc(y_true_go: npt.ArrayLike, score_go: npt.ArrayLike) -> float | None:
    """Area under the ROC curve of a score where higher means more GO (ties count half); None if one class."""
    t = np.asarray(y_true_go, dtype=bool)
    s = np.asarray(score_go, dtype=np.float64)
    n_pos, n_neg = int(t.sum()), int((~t).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(s.size, dtype=np.float64)
    sorted_s = s[order]
    # average ranks over ties
    _, first, counts = np.unique(sorted_s, return_index=True, return_counts=True)
    avg = first + (counts - 1) / 2.0 + 1.0
    ranks[order] = np.repeat(avg, counts)
    return float((ranks[t].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def percentile_threshold(scores_of_positives: npt.ArrayLike, percentile: float = 95.0) -> float:
    """Anomaly threshold without negatives: the given percentile of the score on training positives."""
    return float(np.percentile(np.asarray(scores_of_positives, dtype=np.float64), percentile))


def features_label(subset: str) -> str:
    """``RDF`` -> ``R+D+F``."""
    return "+".join(subset)


def metrics_row(variant: str, method: str, features: str, y_true_go: npt.ArrayLike, y_pred_go: npt.ArrayLike,
                score_go: npt.ArrayLike | None, speed: Throughput | None, notes: str = "",
                **extra: Any) -> dict[str, Any]:
    """A metrics.json dict: the TABLE4 columns (except paper_accuracy) followed by ``extra``.

    ``score_go`` is any score where higher means GO (for the AUROC); None leaves ``auroc`` null.
    """
    m = binary_metrics(y_true_go, y_pred_go)
    row: dict[str, Any] = {
        "variant": variant, "method": method, "features": features, "accuracy": m.accuracy,
        "precision": m.precision, "recall": m.recall, "f1": m.f1, "recall_go": m.recall_go,
        "recall_no_go": m.recall_no_go, "auroc": auroc(y_true_go, score_go) if score_go is not None else None,
        "hz_batch1": speed.hz_batch1 if speed else None, "hz_batched": speed.hz_batched if speed else None,
        "peak_mem_mb": speed.peak_mem_mb if speed else None, "n_test": m.n, "notes": notes or None,
    }
    row.update({"n_go": m.n_go, "n_no_go": m.n_no_go})
    if speed is not None:
        row.update({"peak_mem_mb_batched": speed.peak_mem_mb_batched, "param_mb": speed.param_mb})
    row.update(extra)
    return row


def write_metrics(run: RunLayout, variant: str, row: dict[str, Any]) -> Path:
    """Write ``RUN_DIR/<variant>/metrics.json`` atomically."""
    path = run.metrics(variant)
    atomic_write_json(path, row)
    return path
