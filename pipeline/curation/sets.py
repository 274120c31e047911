"""Queues, the materialised training / evaluation sets (`gonogo-data sets`) and the calibration frames.

Per split of the dataset's split (``train``, ``val`` with validation buildings, ``test``), ``labeled.parquet``
holds

- the first ``target_positives`` frames of the seeded positive order that the primary annotator did not reject
  (a ``no_go`` or ``unsure`` on an auto-positive rejects it; the next one in the order takes its place), with
  label ``go`` and role ``positive``;
- ``target_negatives`` frames the primary annotator labelled ``no_go`` among the split's unlabelled frames, in the
  candidate queue's seeded order, with label ``no_go`` and role ``negative``. A hand ``go`` on a candidate is not
  a negative (and not a positive either: positives are auto-positives).

``sets/train/gan_pool.parquet`` holds every train auto-positive frame, flipped twins included. Both tables carry
the split fingerprint; ``labeled`` also carries the fingerprint of the label snapshot used (sha256 of the
canonical JSON of the primary annotator's current labels on the split's frames). ``sets/sets.json`` records
the same per split. Trainers read only these files and record their fingerprints.

Only a split's evaluation part feeds its queues and sets: the calibration part of a validation or test building
(:mod:`pipeline.curation.calibration`) is read by :func:`calibration_frames` alone, which returns its auto-positive
frames from the split and the frame manifest and never opens ``labels.sqlite``.
"""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from typing import TypedDict

import pyarrow as pa
import pyarrow.compute as pc

from pipeline import __version__
from pipeline.curation.queues import read_queue_ids, write_candidates
from pipeline.curation.split_frames import (
    check_split_current,
    frame_roles,
    order_key,
    queue_part,
    seeded_order,
    split_part,
    unflipped_frames,
)
from pipeline.curation.split_info import SplitInfo, check_split_present, load_split
from pipeline.dataset.manifest import read_frames
from pipeline.dataset.near_duplicates import representatives
from pipeline.errors import SplitError
from pipeline.labels.store import LabelEvent, LabelStore
from schemas.digest import canonical_sha256
from schemas.io import atomic_write_json, write_parquet
from schemas.layout import DatasetLayout
from schemas.tables import GAN_POOL, LABELED, SPLITS

SETS_FORMAT_VERSION = 1
REJECTING = ("no_go", "unsure")  # a primary label that removes an auto-positive from the set


class SetsJsonPart(TypedDict):
    """One split's entry in ``sets/sets.json``."""

    annotator: str | None  # primary annotator whose labels were used
    positives: int  # rows with role positive
    negatives: int  # rows with role negative
    target_positives: int
    target_negatives: int
    rejected_positives: int  # auto-positives rejected (no_go / unsure) by the primary annotator
    reviewed_positives: int  # selected positives the primary annotator confirmed as go
    labels_fingerprint: str


class SetsJson(TypedDict):
    """``sets/sets.json``: what `gonogo-data sets` materialised."""

    format_version: int
    tool_version: str
    split_fingerprint: str
    splits: dict[str, SetsJsonPart]
    gan_pool_frames: int  # rows of gan_pool.parquet (flipped twins included)


@dataclass(frozen=True)
class SetSummary:
    """One split of a :class:`SetsReport`."""

    split: str
    annotator: str | None
    positives: int
    negatives: int
    target_positives: int
    target_negatives: int
    rejected_positives: int
    reviewed_positives: int
    labels_fingerprint: str


@dataclass(frozen=True)
class SetsReport:
    """What :func:`materialise_sets` wrote."""

    split_fingerprint: str
    splits: tuple[SetSummary, ...]
    gan_pool_frames: int
    warnings: tuple[str, ...]

    def render(self) -> str:
        """Human-readable summary."""
        lines = [f"sets of split {self.split_fingerprint[:12]}"]
        for s in self.splits:
            lines.append(f"  {s.split:5s} {s.positives}/{s.target_positives} positives ({s.rejected_positives} "
                         f"rejected, {s.reviewed_positives} reviewed), {s.negatives}/{s.target_negatives} NO GO, "
                         f"annotator {s.annotator or '-'}, labels {s.labels_fingerprint[:12]}")
        lines.append(f"  gan_pool: {self.gan_pool_frames} frames (flipped twins included)")
        return "\n".join(lines)


def split_frame_ids(layout: DatasetLayout, split: str) -> set[str]:
    """Unflipped frame ids of ``split``'s evaluation part (every frame of ``train``; a validation or test
    building's frames less its calibration part and guard).

    Raises:
        SplitError: there is no split yet, or it has no such split.
    """
    info = load_split(layout)
    return {str(f) for f in split_part(unflipped_frames(layout), info, check_split_present(info, split))
            .column("frame_id").to_pylist()}


def read_queue(layout: DatasetLayout, split: str, kind: str) -> list[str]:
    """The ordered unflipped frame ids of a split's ``positives`` or ``candidates`` queue.

    Raises:
        SplitError: no split yet, bad split or kind.
    """
    check_split_present(load_split(layout), split)
    path = layout.positives(split) if kind == "positives" else layout.candidates(split)
    ids = read_queue_ids(layout, split, kind)
    if not path.exists():
        raise SplitError(path, f"{kind} queue missing", "re-run `gonogo-data split`")
    return ids


def extend_candidates(layout: DatasetLayout, split: str, n: int) -> int:
    """Grow ``split``'s candidate queue by up to ``n`` frames (the next ones of the seeded order).

    Returns:
        the number of frames added (fewer than ``n`` when the unlabelled pool is exhausted).

    Raises:
        SplitError: no split, or the dataset changed since the split (the queue would not be a prefix of the
            seeded order any more).
    """
    info = load_split(layout)
    if info.ranking is not None and info.ranking.split == split:
        return 0  # a ranked queue holds every unlabelled frame of the split already
    frames = unflipped_frames(layout)
    check_split_current(layout, info, frames)
    part = queue_part(frames, info, check_split_present(info, split))
    unl = part.filter(pc.equal(part.column("auto_label"), "unlabeled")).column("frame_id").to_pylist()
    order = seeded_order(unl, info.seed, "candidates")
    queue = read_queue(layout, split, "candidates")
    if queue != order[: len(queue)]:
        raise SplitError(layout.candidates(split), "candidate queue does not follow the split's seeded order",
                         "re-run `gonogo-data split` (labels are kept)")
    new = order[: len(queue) + max(0, n)]
    if len(new) == len(queue):
        return 0
    building = dict(zip(part.column("frame_id").to_pylist(), part.column("building").to_pylist(), strict=True))
    write_candidates(layout, split, new, building)
    return len(new) - len(queue)


def _store(layout: DatasetLayout) -> LabelStore | None:
    return LabelStore(layout.labels_db) if layout.labels_db.exists() else None


def primary_from_events(events: list[LabelEvent], frame_ids: AbstractSet[str]) -> str | None:
    """The annotator of the earliest (non-retract) event on one of ``frame_ids``."""
    for e in events:
        if e.label != "retract" and e.frame_id in frame_ids:
            return e.annotator
    return None


def primary_annotator(layout: DatasetLayout, split: str) -> str | None:
    """The first annotator to label a frame of ``split`` (None before any label)."""
    store = _store(layout)
    if store is None:
        return None
    return primary_from_events(store.events(), split_frame_ids(layout, split))


def overlap_queue(layout: DatasetLayout, split: str, annotator: str, *, size: int = 100, seed: int = 0) -> list[str]:
    """The double-annotation queue of ``annotator`` in ``split``.

    A seeded subset (up to ``size``) of the split's frames that other annotators labelled, minus those
    ``annotator`` already labelled, in the seeded order. The subset is drawn first and then shrinks as
    ``annotator`` works through it; as others label more frames it may take in new ones.
    """
    store = _store(layout)
    if store is None:
        return []
    ids = split_frame_ids(layout, split)
    mine: set[str] = set()
    others: set[str] = set()
    for e in store.current():
        if e.frame_id in ids:
            (mine if e.annotator == annotator else others).add(e.frame_id)
    subset = seeded_order(others, seed, "overlap")[: max(0, size)]
    return [f for f in subset if f not in mine]


def labels_fingerprint(annotator: str | None, labels: Mapping[str, str]) -> str:
    """Fingerprint of a label snapshot: an annotator's current labels (``frame_id -> label``)."""
    return canonical_sha256({"annotator": annotator, "labels": sorted(labels.items())})


@dataclass(frozen=True)
class _Selection:
    positives: list[str]
    negatives: list[str]
    rejected: int
    reviewed: int
    annotator: str | None
    labels: dict[str, str]


def select_set(info: SplitInfo, part: pa.Table, positives_order: list[str], events: list[LabelEvent],
               current: list[LabelEvent], annotator: str | None) -> _Selection:
    """Pick a split's positives and negatives from its frames, its positive order and the labels."""
    ids = {str(f) for f in part.column("frame_id").to_pylist()}
    who = annotator if annotator is not None else primary_from_events(events, ids)
    labels = {e.frame_id: e.label for e in current if e.annotator == who and e.frame_id in ids}
    rejected = [f for f in positives_order if labels.get(f) in REJECTING]
    rejected_set = set(rejected)
    chosen = [f for f in positives_order if f not in rejected_set][: info.target_positives]
    unl = set(part.filter(pc.equal(part.column("auto_label"), "unlabeled")).column("frame_id").to_pylist())
    nogo = [f for f, lab in labels.items() if lab == "no_go" and f in unl]
    negatives = sorted(nogo, key=lambda f: (order_key(info.seed, "candidates", f), f))[: info.target_negatives]
    reviewed = sum(labels.get(f) == "go" for f in chosen)
    return _Selection(chosen, negatives, len(rejected), reviewed, who, labels)


def near_duplicates_out(part: pa.Table, current: list[LabelEvent], annotator: str | None) -> tuple[pa.Table, int]:
    """A split's frames less the near-duplicates of another frame's view (:mod:`pipeline.dataset.near_duplicates`),
    and how many of those dropped carry a current label (of ``annotator``, or of anyone when None)."""
    keep, _ = representatives(part)
    kept = set(keep.column("frame_id").to_pylist())
    gone = set(part.column("frame_id").to_pylist()) - kept
    labelled = {e.frame_id for e in current if annotator is None or e.annotator == annotator}
    return keep, len(gone & labelled)


def materialise_sets(layout: DatasetLayout, *, annotator: str | None = None) -> SetsReport:
    """Write ``labeled.parquet`` per split, ``train/gan_pool.parquet`` and ``sets/sets.json``.

    Args:
        layout: the dataset.
        annotator: whose labels to use (default: each split's primary annotator, the first to label it).

    Raises:
        SplitError: no split yet, or the dataset changed since the split.
    """
    info = load_split(layout)
    frames = unflipped_frames(layout)
    check_split_current(layout, info, frames)
    store = _store(layout)
    events = store.events() if store else []
    current = store.current() if store else []
    if annotator is not None and annotator not in {e.annotator for e in events}:
        raise SplitError(annotator, "annotator has no labels in this dataset",
                         f"pick one of: {', '.join(sorted({e.annotator for e in events})) or '(none yet)'}")
    warnings: list[str] = []
    summaries: list[SetSummary] = []
    parts: dict[str, SetsJsonPart] = {}
    for split in SPLITS:  # the labeled set of a split this one does not have is an old split's
        if split not in info.splits:
            layout.labeled(split).unlink(missing_ok=True)
    for split in info.splits:
        part, dropped = near_duplicates_out(split_part(frames, info, split), current, annotator)
        if dropped:
            warnings.append(f"{split}: {dropped} hand-labelled frame(s) repeat another frame's view (robot still, "
                            "image unchanged: pipeline.dataset.near_duplicates) and are in no set; their "
                            "representative is")
        sel = select_set(info, part, read_queue(layout, split, "positives"), events, current, annotator)
        lab_fp = labels_fingerprint(sel.annotator, sel.labels)
        rows = part.select(["frame_id", "recording_id", "building", "stamp_ns", "image_path"])
        index = {f: i for i, f in enumerate(rows.column("frame_id").to_pylist())}
        order = sel.positives + sel.negatives
        picked = rows.take(pa.array([index[f] for f in order], pa.int64()))
        n_pos, n_neg = len(sel.positives), len(sel.negatives)
        table = LABELED.from_columns({
            **{c: picked.column(c) for c in picked.column_names},
            "label": ["go"] * n_pos + ["no_go"] * n_neg,
            "role": ["positive"] * n_pos + ["negative"] * n_neg,
            "annotator": [sel.annotator if sel.labels.get(f) == "go" else None for f in sel.positives]
            + [sel.annotator] * n_neg,
            "split_fingerprint": [info.fingerprint] * len(order),
            "labels_fingerprint": [lab_fp] * len(order),
        })
        write_parquet(LABELED, table, layout.labeled(split))
        if n_pos < info.target_positives:
            warnings.append(f"{split}: {n_pos} positives for a target of {info.target_positives} "
                            f"({sel.rejected} auto-positives rejected by {sel.annotator or '-'})")
        if n_neg < info.target_negatives:
            warnings.append(f"{split}: {n_neg} hand NO GO for a target of {info.target_negatives} "
                            f"(annotator {sel.annotator or 'none yet'}); label more candidates")
        summaries.append(SetSummary(split, sel.annotator, n_pos, n_neg, info.target_positives,
                                    info.target_negatives, sel.rejected, sel.reviewed, lab_fp))
        parts[split] = SetsJsonPart(annotator=sel.annotator, positives=n_pos, negatives=n_neg,
                                    target_positives=info.target_positives, target_negatives=info.target_negatives,
                                    rejected_positives=sel.rejected, reviewed_positives=sel.reviewed,
                                    labels_fingerprint=lab_fp)

    pool = read_frames(layout, columns=["frame_id", "recording_id", "building", "image_path", "flipped",
                                        "auto_label"])
    pool = pool.filter(pc.and_(pc.is_in(pool.column("building"), pa.array(info.train_buildings, pa.string())),
                               pc.equal(pool.column("auto_label"), "positive"))).sort_by("frame_id")
    gan = GAN_POOL.from_columns({
        **{c: pool.column(c) for c in ("frame_id", "recording_id", "building", "image_path", "flipped")},
        "split_fingerprint": [info.fingerprint] * pool.num_rows,
    })
    write_parquet(GAN_POOL, gan, layout.gan_pool)
    atomic_write_json(layout.sets_json, SetsJson(format_version=SETS_FORMAT_VERSION, tool_version=__version__,
                                                 split_fingerprint=info.fingerprint, splits=parts,
                                                 gan_pool_frames=gan.num_rows))
    return SetsReport(info.fingerprint, tuple(summaries), gan.num_rows, tuple(warnings))


def calibration_frames(layout: DatasetLayout, building: str, *, flipped_twins: bool = False,
                       auto_positives_only: bool = True) -> pa.Table:
    """The auto-positive frames of ``building``'s calibration part, fixed by the split (``split.json``); with
    ``auto_positives_only=False`` every frame of the part (GO and NO GO alike, still without a label).

    Reads the split and the frame manifest only, never ``labels.sqlite``: a hand label cannot change the result.
    Columns ``frame_id``, ``recording_id``, ``building``, ``stamp_ns``, ``image_path``, ``flipped``, sorted by
    recording, time and twin.

    Args:
        layout: the dataset.
        building: a validation or test building of the split.
        flipped_twins: also return each frame's flipped twin (same image, mirrored when loaded).
        auto_positives_only: only Algorithm 1's positives (the default); False gives every frame of the part,
            with its ``auto_label`` column kept.

    Raises:
        SplitError: no split, a split without calibration parts, a building that is not a validation or test
            building, or frames changed since the split.
    """
    info = load_split(layout)
    if info.calibration is None:
        raise SplitError(layout.split_json, "this split has no calibration parts",
                         "re-run `gonogo-data split` with --val-buildings B (or --calibration)")
    part = info.calibration.building(building)
    if part is None:
        held = ", ".join(b.building for b in info.calibration.buildings)
        raise SplitError(building, f"not a validation or test building of the split (those are: {held})",
                         "pass one of them")
    check_split_current(layout, info)
    frames = read_frames(layout, columns=["frame_id", "recording_id", "building", "stamp_ns", "image_path",
                                          "flipped", "auto_label"])
    frames = frames.filter(pc.equal(frames.column("building"), building))
    if auto_positives_only:
        frames = frames.filter(pc.equal(frames.column("auto_label"), "positive"))
    if not flipped_twins:
        frames = frames.filter(pc.invert(frames.column("flipped")))
    keep = [r == "calibration" for r in frame_roles(frames, info)]
    frames = frames.filter(pa.array(keep, pa.bool_()))
    if auto_positives_only:
        frames = frames.drop_columns(["auto_label"])
    return frames.sort_by([("recording_id", "ascending"), ("stamp_ns", "ascending"), ("flipped", "ascending")])
