"""A split's progress toward its targets, recomputed on every key press with the rule ``gonogo-data status``
uses (:mod:`pipeline.curation.progress`) on frame sets built once per dataset version.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import streamlit as st

from labeling_app.data.manifest import Manifest
from labeling_app.data.queues import SplitView
from pipeline.labels.store import LabelEvent


@dataclass(frozen=True)
class SplitIndex:
    """Which frames belong to each split, and which of them Algorithm 1 left unlabelled (NO GO candidates).

    A validation or test split holds only its evaluation part: its buildings' calibration parts and guards are in
    no split here, as in ``gonogo-data status``.
    """

    frames: Mapping[str, frozenset[str]]
    unlabeled: Mapping[str, frozenset[str]]


@st.cache_resource(show_spinner=False, max_entries=4)
def split_index(root: str, manifest_sig: tuple[tuple[str, int, int], ...], split_sig: tuple[str, int, int],
                _m: Manifest, _split: SplitView) -> SplitIndex:
    """Per split frame sets of one manifest and split version (the underscored arguments are not hashed)."""
    del root, manifest_sig, split_sig
    frames: dict[str, set[str]] = {s: set() for s in _split.splits}
    unl: dict[str, set[str]] = {s: set() for s in _split.splits}
    roles = _split.calibration.roles([str(r) for r in _m.columns["recording_id"]],
                                     [int(t) for t in _m.columns["stamp_ns"]]) \
        if _split.calibration is not None else ["evaluation"] * len(_m)
    for fid, building, auto, role in zip(_m.frame_ids, _m.columns["building"], _m.columns["auto_label"], roles,
                                         strict=True):
        if role != "evaluation":
            continue
        split = _split.of_building(str(building))
        frames[split].add(str(fid))
        if auto == "unlabeled":
            unl[split].add(str(fid))
    return SplitIndex(MappingProxyType({k: frozenset(v) for k, v in frames.items()}),
                      MappingProxyType({k: frozenset(v) for k, v in unl.items()}))


@dataclass(frozen=True)
class SplitProgress:
    """A split's progress toward its targets, counted like ``gonogo-data status`` (the primary annotator's labels).

    ``negatives`` counts the primary annotator's NO GO on Algorithm 1's unlabelled frames (what the NO GO target
    needs; ``hand_no_go`` also counts rejected auto-positives).
    """

    primary: str | None
    hand_go: int
    hand_no_go: int
    unsure: int
    negatives: int
    positives_selected: int
    rejected_positives: int
    candidates_remaining: int
    target_positives: int
    target_negatives: int
    kappa: float | None
    kappa_with: str | None
    overlap: int


@functools.lru_cache(maxsize=32)
def frozen(order: tuple[str, ...], within: frozenset[str] | None = None) -> frozenset[str]:
    """The ids of a queue as a set (restricted to ``within``), computed once per queue version: queues come from
    :func:`load_queue` as cached tuples, so the per-key work is a hash of the tuple, not a set of it."""
    return frozenset(order) if within is None else frozenset(f for f in order if f in within)


def split_progress(index: SplitIndex, split: SplitView, split_name: str, events: Sequence[LabelEvent],
                   current: Sequence[LabelEvent], positives_order: Sequence[str],
                   candidates: Sequence[str]) -> SplitProgress:
    """Progress of one split from the label log, fast enough to recompute on every key press: the rule of
    ``gonogo-data status`` (:mod:`pipeline.curation.progress`) on the app's cached sets.

    The work grows with the labels, not with the dataset: the split's frame set and the queues' sets are built
    once per version (:func:`frozen`), and only the labels are walked.
    """
    from pipeline.curation.progress import labels_by_annotator, rejected_positives, tally
    from pipeline.curation.sets import primary_from_events

    ids = index.frames[split_name]
    who = primary_from_events(list(events), ids)
    by = labels_by_annotator(current, ids)
    labels = by.get(who, {}) if who else {}
    positives = frozen(tuple(positives_order), ids)
    rejected = rejected_positives(labels, positives)
    counts = tally(who, labels, by, frozen(tuple(candidates)))
    unl = index.unlabeled[split_name]
    return SplitProgress(
        who, counts.hand_go, counts.hand_no_go, counts.unsure,
        sum(1 for f, lab in labels.items() if lab == "no_go" and f in unl),
        min(split.target_positives, len(positives) - rejected), rejected, counts.candidates_remaining,
        split.target_positives, split.target_negatives, counts.kappa, counts.kappa_with, counts.overlap)
