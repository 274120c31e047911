"""Building-level cross-validation: `gonogo-train sweep --folds K` rotates the held-out buildings.

The dataset's buildings are put in a fixed order (sha256 of ``<split seed>:<building>``, no label read) and dealt
round-robin into K groups. Fold i holds out group i as its **test** buildings and the first ``val_per_fold``
buildings of group i+1 as its **validation** buildings, on which settings are chosen; every other building is
train. Each building is a test building in exactly one fold.

A fold never sees its test buildings in any stage: each fold has a dataset of its own, ``RUN_DIR/fold-i/dataset``
(hard links to the source's frames and images, a copy of its labels), split anew with that fold's buildings
(:func:`pipeline.split.make_split`: its own queues and calibration parts), its sets materialised from it, and
every stage (GAN, Gen^-1, FC layer, its early stopping, the calibration statistics) trained on that split's
train buildings only. ``labels`` (a truth label file, as the demo uses) labels each split's candidate queue in
order, standing in for a person; without it the copied ``labels.sqlite`` must already label the queues.

Each fold then runs every seed as `gonogo-train all` does (``RUN_DIR/fold-i/seed-K``), and every held-out
building is scored on its own (the ``per_building`` block of each variant's ``metrics.json``):
:mod:`training.fold_table` turns them into Table IV over buildings.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pipeline.curation.ranking import import_queue_labels
from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import make_split
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.manifest import read_frames
from schemas.layout import DatasetLayout
from training.errors import ConfigError

FOLD_ANNOTATOR = "truth"


@dataclass(frozen=True)
class Fold:
    """One fold: its held-out test buildings, its validation buildings and its train buildings."""

    index: int
    test: tuple[str, ...]
    val: tuple[str, ...]
    train: tuple[str, ...]

    def describe(self) -> str:
        return (f"fold {self.index}: test {', '.join(self.test)}; validation {', '.join(self.val) or 'none'}; "
                f"train {len(self.train)} buildings ({', '.join(self.train)})")


def _order_key(seed: int, building: str) -> str:
    return hashlib.sha256(f"{seed}:{building}".encode()).hexdigest()


def plan_folds(buildings: Sequence[str], k: int, *, val_per_fold: int = 1, seed: int = 0) -> list[Fold]:
    """The K folds of ``buildings`` (see the module docstring).

    Raises:
        ConfigError: fewer than 2 folds, more folds than buildings, or a fold left without a train building.
    """
    names = sorted(set(buildings))
    if k < 2:
        raise ConfigError("--folds", f"{k} fold(s)", "give at least 2 (each building is a test building once)")
    if k > len(names):
        raise ConfigError("--folds", f"{k} folds for {len(names)} buildings", f"give at most {len(names)}")
    if val_per_fold < 0:
        raise ConfigError("--val-per-fold", f"{val_per_fold} < 0", "give 0 or more")
    order = sorted(names, key=lambda b: (_order_key(seed, b), b))
    groups = [order[i::k] for i in range(k)]
    folds = []
    for i in range(k):
        test = tuple(sorted(groups[i]))
        val = tuple(sorted(groups[(i + 1) % k][:val_per_fold])) if k > 1 else ()
        train = tuple(b for b in names if b not in test and b not in val)
        if not train:
            raise ConfigError("--folds", f"fold {i} has no train building ({len(names)} buildings, {k} folds, "
                              f"{val_per_fold} validation per fold)", "use more buildings or fewer folds")
        folds.append(Fold(i, test, val, train))
    return folds


def _link_tree(src: Path, dst: Path) -> None:
    """Hard-link every file of ``src`` under ``dst`` (copy where the file system cannot link)."""
    for root, _dirs, files in os.walk(src):
        out = dst / Path(root).relative_to(src)
        out.mkdir(parents=True, exist_ok=True)
        for f in files:
            if f.startswith("."):
                continue
            target = out / f
            if target.exists():
                continue
            try:
                os.link(Path(root) / f, target)
            except OSError:
                shutil.copy2(Path(root) / f, target)


def fold_dataset(source: DatasetLayout, dst: Path) -> DatasetLayout:
    """A fold's own dataset at ``dst``: hard links to the source's ``dataset.json``, recordings, frames and images,
    and a copy of its labels (the fold's imports never touch the source's). Made once; an existing one is kept
    (its split, labels and sets are the fold's, and a re-run resumes)."""
    if (dst / "dataset.json").exists():
        return open_dataset(dst)
    tmp = dst.with_name(dst.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    if source.recordings.exists():
        shutil.copy2(source.recordings, tmp / source.recordings.name)
    _link_tree(source.root / "frames", tmp / "frames")
    _link_tree(source.root / "images", tmp / "images")
    if source.labels_db.exists():
        with sqlite3.connect(source.labels_db) as src_db, sqlite3.connect(tmp / "labels.sqlite") as dst_db:
            src_db.backup(dst_db)
    shutil.copy2(source.root / "dataset.json", tmp / "dataset.json")  # last: its presence means complete
    tmp.rename(dst)
    return open_dataset(dst)


@dataclass(frozen=True)
class FoldData:
    """A fold's dataset, split and labelled, with its sets materialised."""

    fold: Fold
    layout: DatasetLayout
    notes: tuple[str, ...]


def prepare_fold(source: DatasetLayout, fold: Fold, dst: Path, *, labels: Path | None, split_seed: int,
                 positives: int, negatives: int, calibration_recordings: int | None = None) -> FoldData:
    """Make the fold's dataset, split it with the fold's buildings (``calibration_recordings``: whole recordings
    a held-out building gives to its calibration part, as `gonogo-data split --calibration-recordings`), label its
    queues from ``labels`` (when given) and materialise its sets (each step idempotent)."""
    layout = fold_dataset(source, dst)
    make_split(layout, list(fold.test), val_buildings=list(fold.val), seed=split_seed, positives=positives,
               negatives=negatives, calibration_recordings=calibration_recordings)
    notes: list[str] = []
    if labels is not None:
        for split in ("train", "val", "test") if fold.val else ("train", "test"):
            rep = import_queue_labels(layout, labels, annotator=FOLD_ANNOTATOR, queue=split)
            notes.append(f"{split}: {rep.written} labels written from {labels.name}")
    sets = materialise_sets(layout)
    notes += list(sets.warnings)
    return FoldData(fold, layout, tuple(notes))


def dataset_buildings(layout: DatasetLayout) -> list[str]:
    """The buildings of a dataset's frames, sorted."""
    return sorted({str(b) for b in read_frames(layout, columns=["building"]).column("building").to_pylist()})
