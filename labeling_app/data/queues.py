"""The split, its queues and the label store as the app reads them (cached; re-read when their file changes),
through the curation layer (:mod:`pipeline.curation`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import streamlit as st

from pipeline.curation.calibration import CalibrationPlan
from pipeline.curation.split_info import RankingInfo
from pipeline.errors import SplitError
from pipeline.labels.store import LabelEvent, LabelStore
from schemas.layout import DatasetLayout
from schemas.tables import SPLITS


@dataclass(frozen=True)
class SplitView:
    """The split as the app needs it."""

    test_buildings: frozenset[str]
    train_buildings: frozenset[str]
    target_positives: int
    target_negatives: int
    seed: int
    val_buildings: frozenset[str] = frozenset()
    calibration: CalibrationPlan | None = None  # the held-out buildings' calibration parts (in no queue)
    ranking: RankingInfo | None = None  # the model that ranked the train candidates (None: seeded order)

    @property
    def splits(self) -> tuple[str, ...]:
        """The dataset's splits in order: train, val (with validation buildings), test."""
        return tuple(s for s in SPLITS if s != "val" or self.val_buildings)

    def of_building(self, building: str) -> str:
        if building in self.test_buildings:
            return "test"
        return "val" if building in self.val_buildings else "train"


@st.cache_resource(show_spinner=False, max_entries=8)
def load_split_view(root: str, signature: tuple[str, int, int]) -> SplitView:
    """The dataset's split (re-read when ``split.json`` changes).

    Raises:
        SplitError: no split yet (the message says which command makes one).
    """
    del signature
    from pipeline.curation.split_info import load_split

    layout = DatasetLayout(Path(root))
    if not layout.split_json.exists():
        raise SplitError(layout.split_json, "no split yet",
                         "run `gonogo-data split --dataset DIR --test-buildings A,B` first")
    info = load_split(layout)
    return SplitView(frozenset(info.test_buildings), frozenset(info.train_buildings), int(info.target_positives),
                     int(info.target_negatives), int(info.seed), frozenset(info.val_buildings), info.calibration,
                     info.ranking)


@st.cache_resource(show_spinner=False, max_entries=32)
def load_queue(root: str, split: str, kind: str, signature: tuple[str, int, int]) -> tuple[str, ...]:
    """A split's ``positives`` or ``candidates`` order (re-read when its file changes)."""
    del signature
    from pipeline.curation.sets import read_queue

    return tuple(read_queue(DatasetLayout(Path(root)), split, kind))


@st.cache_resource(show_spinner=False, max_entries=8)
def load_scores(root: str, split: str, signature: tuple[str, int, int]) -> Mapping[str, float]:
    """A ranked candidate queue's scores (re-read when its file changes; empty in the seeded order)."""
    del signature
    from pipeline.curation.queues import read_candidate_scores

    return MappingProxyType(read_candidate_scores(DatasetLayout(Path(root)), split))


def positives_review_queue(order: Sequence[str], target: int, mine: Mapping[str, LabelEvent]) -> list[str]:
    """The auto-positives an annotator reviews: the seeded order up to ``target`` not rejected by them.

    A rejected positive (a label in :data:`pipeline.curation.sets.REJECTING`) leaves the set and the next one of the
    order takes its place, so the queue grows by one for every rejection.
    """
    from pipeline.curation.sets import REJECTING

    out: list[str] = []
    kept = 0
    for fid in order:
        if kept >= target:
            break
        out.append(fid)
        ev = mine.get(fid)
        if ev is None or ev.label not in REJECTING:
            kept += 1
    return out


def overlap_ids(layout: DatasetLayout, split: str, annotator: str, size: int, seed: int) -> list[str]:
    """The frames of a split's seeded double-annotation subset that ``annotator`` has not labelled yet."""
    from pipeline.curation.sets import overlap_queue

    return list(overlap_queue(layout, split, annotator, size=size, seed=seed))


def primary_of(layout: DatasetLayout, split: str) -> str | None:
    from pipeline.curation.sets import primary_annotator

    return primary_annotator(layout, split)


def extend_queue(layout: DatasetLayout, split: str, n: int) -> int:
    """Append ``n`` more negative candidates to a split's queue; returns how many were added."""
    from pipeline.curation.sets import extend_candidates

    return int(extend_candidates(layout, split, n))


@st.cache_resource(show_spinner=False, max_entries=8)
def get_store(root: str) -> LabelStore:
    """The dataset's label store (one per dataset; every call opens its own SQLite connection)."""
    return LabelStore(DatasetLayout(Path(root)).labels_db)


@st.cache_data(show_spinner=False, max_entries=16, ttl=600)
def dataset_status_cached(root: str, labels_sig: tuple[tuple[str, int, int], ...],
                          sets_sig: tuple[tuple[str, int, int], ...]) -> dict[str, Any]:
    """``gonogo-data status --json`` of the dataset, recomputed only when labels or sets change."""
    del labels_sig, sets_sig
    from pipeline.curation.status import dataset_status

    return dict(dataset_status(DatasetLayout(Path(root))))
