"""Every evaluated frame's score, written beside a variant's metrics: ``RUN_DIR/<variant>/predictions.parquet``.

A variant's figures are computed from these scores, and so are the figures no single run can give: a seed
ensemble (the mean logit of a fold's seeds, :mod:`training.seed_ensemble`) and a label-free cut rule added later.
Neither needs the models again. The rows are the test and val labeled sets and, for an uncalibrated variant,
every frame of each evaluated building's calibration part with the variant's score there (an FC variant's logit,
an unsupervised variant's -A; unlabelled: ``go`` and ``pred`` are null there, and no label is read for them).
The schema is :data:`schemas.tables.EVAL_PREDICTIONS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.dataset.manifest import read_frames
from schemas.io import read_parquet, write_parquet
from schemas.layout import DatasetLayout, RunLayout
from schemas.tables import EVAL_PREDICTIONS
from training.per_building import CalibrationFeatures


@dataclass(frozen=True)
class ScoredSplit:
    """One labeled split's frames and a variant's scores on them (higher means GO)."""

    split: str
    frame_ids: tuple[str, ...]
    buildings: tuple[str, ...]
    go: npt.NDArray[np.bool_]
    score: npt.NDArray[np.float64]
    pred: npt.NDArray[np.bool_]


def auto_positive_ids(layout: DatasetLayout) -> frozenset[str]:
    """The ids of every frame Algorithm 1 called positive (read once per evaluation)."""
    frames = read_frames(layout, columns=["frame_id", "auto_label"])
    keep = pc.equal(frames.column("auto_label"), "positive")
    return frozenset(str(f) for f in frames.filter(keep).column("frame_id").to_pylist())


def predictions_table(splits: list[ScoredSplit], positives: frozenset[str],
                      calibration: Mapping[str, CalibrationFeatures],
                      calibration_logits: Mapping[str, npt.NDArray[np.float64]] | None) -> pa.Table:
    """The EVAL_PREDICTIONS rows: the labeled splits, then (an uncalibrated variant's ``calibration_logits``
    given: an FC variant's logits, an unsupervised variant's -A) each building's calibration part with them."""
    cols: dict[str, list[object]] = {c: [] for c in EVAL_PREDICTIONS.names}
    for s in splits:
        cols["frame_id"] += list(s.frame_ids)
        cols["split"] += [s.split] * len(s.frame_ids)
        cols["building"] += list(s.buildings)
        cols["go"] += [bool(g) for g in s.go]
        cols["auto_positive"] += [f in positives for f in s.frame_ids]
        cols["score"] += [float(v) for v in s.score]
        cols["pred"] += [bool(p) for p in s.pred]
    for b, logit in sorted((calibration_logits or {}).items()):
        f = calibration[b]
        cols["frame_id"] += list(f.frame_ids)
        cols["split"] += ["calibration"] * len(f.frame_ids)
        cols["building"] += [b] * len(f.frame_ids)
        cols["go"] += [None] * len(f.frame_ids)
        cols["auto_positive"] += [bool(p) for p in f.positive]
        cols["score"] += [float(v) for v in logit]
        cols["pred"] += [None] * len(f.frame_ids)
    return EVAL_PREDICTIONS.from_columns(cols)


def write_predictions(run: RunLayout, variant: str, table: pa.Table) -> None:
    """Write a variant's predictions atomically."""
    write_parquet(EVAL_PREDICTIONS, table, run.predictions(variant))


def read_predictions(run: RunLayout, variant: str) -> pa.Table | None:
    """A variant's predictions, or None where the run has none (evaluated before they were written)."""
    path = run.predictions(variant)
    return read_parquet(EVAL_PREDICTIONS, path) if path.is_file() else None
