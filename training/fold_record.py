"""``RUN_DIR/sweep.json`` of a building-level cross-validation: its typed record, read and written under a lock.

`gonogo-train sweep --folds K --jobs N` runs several fold and seed runs at once, each in a process of its own;
each writes its state (running, done) here. Every update reads the file again under an exclusive ``flock`` on
``RUN_DIR/.sweep.lock`` and rewrites it atomically, so that runs finishing at once each keep their entry.
"""

from __future__ import annotations

import fcntl
import json
from collections.abc import Iterator
from contextlib import contextmanager
from typing import NotRequired, TypedDict, cast

from schemas.io import atomic_write_json
from schemas.layout import RunLayout
from training.errors import RunError
from training.folds import Fold

FOLD_SWEEP_FORMAT = 1


class FoldJson(TypedDict):
    """One fold in ``sweep.json``."""

    index: int
    test: list[str]
    val: list[str]
    train: list[str]


class FoldRunJson(TypedDict, total=False):
    """One fold and seed's run in ``sweep.json``."""

    status: str  # "running" or "done"
    config: str  # fingerprint of the resolved config
    sets: str  # fingerprint of the fold's sets
    seconds: float
    finished_at: str
    backbone: str  # a calibration run: the finished_at of the fold and seed's run whose GAN and Gen^-1 it reuses


class FoldSweepJson(TypedDict):
    """``RUN_DIR/sweep.json`` of a building-level cross-validation."""

    format_version: int
    kind: str  # "folds"
    dataset: str
    profile: str
    overrides: list[str]
    seeds: list[int]
    split_seed: int
    positives: int
    negatives: int
    val_per_fold: int
    labels: str | None  # the truth label file that labelled the queues, if any
    calibrations: list[str]  # the calibrations refitted on each fold's backbones beside the config's own
    calibration_recordings: NotRequired[int]  # whole recordings a held-out building gave to calibration, if asked
    folds: list[FoldJson]
    runs: dict[str, FoldRunJson]  # "fold-I/seed-K" -> its run


def fold_json(f: Fold) -> FoldJson:
    return FoldJson(index=f.index, test=list(f.test), val=list(f.val), train=list(f.train))


def read_record(layout: RunLayout, hint: str = "give the fold sweep another --out") -> FoldSweepJson | None:
    """``RUN_DIR/sweep.json`` of a fold sweep (None where there is none yet).

    Raises:
        RunError: the file is unreadable, or the record of a seed sweep (``hint`` says what to do then).
    """
    if not layout.sweep_json.is_file():
        return None
    try:
        doc = json.loads(layout.sweep_json.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise RunError(layout.sweep_json, f"unreadable sweep record ({err})", "delete it; finished runs resume") \
            from err
    if not isinstance(doc, dict) or doc.get("kind") != "folds":
        raise RunError(layout.sweep_json, "not a fold sweep's record (a seed sweep's?)", hint)
    return cast(FoldSweepJson, doc)


def read_runs(layout: RunLayout) -> dict[str, FoldRunJson]:
    record = read_record(layout)
    runs = record.get("runs", {}) if record is not None else {}
    return runs if isinstance(runs, dict) else {}


@contextmanager
def _locked(layout: RunLayout) -> Iterator[None]:
    """Hold ``RUN_DIR/.sweep.lock`` (an exclusive ``flock``): one process at a time reads and rewrites
    ``sweep.json``, so that runs finishing at once in ``--jobs N`` processes each keep their entry."""
    with open(layout.sweep_lock, "a+b") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def write_record(layout: RunLayout, record: FoldSweepJson) -> None:
    """Write the sweep's settings and folds, keeping every run entry already on disk (under the lock)."""
    with _locked(layout):
        record["runs"] = {**record["runs"], **read_runs(layout)}
        atomic_write_json(layout.sweep_json, record)


def set_run(layout: RunLayout, key: str, entry: FoldRunJson) -> None:
    """Record one run's state in ``sweep.json`` (read again under the lock: other processes may have written)."""
    with _locked(layout):
        doc = json.loads(layout.sweep_json.read_text(encoding="utf-8"))
        doc["runs"][key] = entry
        atomic_write_json(layout.sweep_json, doc)
