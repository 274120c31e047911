"""The candidate queues' orders and walks: ranked by a model's score, the seeded order back, a label file walked
along a queue (:func:`import_queue_labels`).

Ranked NO GO candidates: the train split's candidate queue ordered by a model's score, highest first.

The GAN and Gen^-1 learn from positives only, so they can be trained before anyone labels; their anomaly score
A (eq. 5) is high where a frame does not look like the driving they saw, i.e. where a NO GO frame is likely.
`gonogo-train rank --model RUN --dataset DIR --order anomaly` scores every unlabelled frame of the train split
and writes them all to ``sets/train/candidates.parquet`` in descending score (ties in the seeded order), each with
its score; ``--order model`` does the same with an FC variant's P(NO GO); ``--order random`` (also
`gonogo-data sets --order random`) puts the seeded order back.
The scoring model (run, variant, a sha256 of its checkpoints) is recorded in ``split.json`` under ``ranking``
(not part of the split's fingerprint: the split's frames and buildings are unchanged). The validation and test
candidates always keep their seeded random order: a ranked evaluation set would be a biased one.

The scores come from the training side (``training.ranking``, which calls this module); the data layer never
imports it: this module only orders and writes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import pyarrow.compute as pc

from pipeline.curation.queues import CANDIDATE_FACTOR, initial_queue_length, read_queue_ids, write_candidates
from pipeline.curation.sets import extend_candidates, read_queue
from pipeline.curation.split import hand_labelled
from pipeline.curation.split_frames import check_split_current, order_key, queue_part, seeded_order, unflipped_frames
from pipeline.curation.split_info import RankingJson, check_split_present, load_split
from pipeline.errors import SplitError
from pipeline.labels.io import ImportReport, current_labels, resolve_file, write_labels
from pipeline.labels.store import LabelStore, check_annotator
from schemas.io import atomic_write_json
from schemas.layout import DatasetLayout

ORDERS = ("random", "anomaly", "model")
RANKED_SPLIT = "train"


@dataclass(frozen=True)
class CandidatePool:
    """Every unlabelled frame of a split's evaluation part (what a ranking scores), sorted by ``frame_id``."""

    split: str
    frame_ids: tuple[str, ...]
    image_paths: tuple[str, ...]
    buildings: tuple[str, ...]


@dataclass(frozen=True)
class RankReport:
    """What :func:`write_ranking` or :func:`restore_seeded_order` did."""

    split: str
    order: str
    candidates: int
    model: str | None = None
    variant: str | None = None
    fingerprint: str | None = None

    def render(self) -> str:
        if self.order == "random":
            return f"{self.split} candidates: seeded random order, queue of {self.candidates}"
        return (f"{self.split} candidates ranked by {self.order} ({self.variant} of {self.model}, "
                f"{(self.fingerprint or '')[:12]}): all {self.candidates} unlabelled frames, highest score first; "
                "val and test keep their seeded random order")


def candidate_pool(layout: DatasetLayout, split: str = RANKED_SPLIT) -> CandidatePool:
    """The frames a ranking of ``split`` scores.

    Raises:
        SplitError: no split, a split other than train, or the dataset changed since the split.
    """
    if split != RANKED_SPLIT:
        raise SplitError(split, "only the train candidates can be ranked (a ranked evaluation set is biased)",
                         "rank the train split; val and test keep their seeded random order")
    info = load_split(layout)
    frames = unflipped_frames(layout)
    check_split_current(layout, info, frames)
    part = queue_part(frames, info, split)
    part = part.filter(pc.equal(part.column("auto_label"), "unlabeled"))
    return CandidatePool(split, tuple(str(f) for f in part.column("frame_id").to_pylist()),
                         tuple(str(p) for p in part.column("image_path").to_pylist()),
                         tuple(str(b) for b in part.column("building").to_pylist()))


def _update_split_json(layout: DatasetLayout, ranking: RankingJson | None) -> None:
    doc = json.loads(layout.split_json.read_text())
    if ranking is None:
        doc.pop("ranking", None)
    else:
        doc["ranking"] = ranking
    atomic_write_json(layout.split_json, doc)


def write_ranking(layout: DatasetLayout, pool: CandidatePool, scores: Mapping[str, float], *, order: str,
                  model: str, variant: str, fingerprint: str) -> RankReport:
    """Write ``pool``'s frames as the split's candidate queue, highest score first, and record the scorer.

    Raises:
        SplitError: a bad order, a score missing or not finite, or the split changed since ``pool`` was read.
    """
    if order not in ORDERS or order == "random":
        raise SplitError(order, "not a ranking order", "use anomaly or model (random: restore_seeded_order)")
    missing = [f for f in pool.frame_ids if f not in scores]
    bad = [f for f in pool.frame_ids if f in scores and scores[f] != scores[f]]  # NaN
    if missing or bad:
        raise SplitError(f"{len(missing)} unscored, {len(bad)} NaN candidate(s)",
                         f"every candidate needs a score (first: {(missing or bad)[0]})", "re-run the ranking")
    info = load_split(layout)
    again = candidate_pool(layout, pool.split)
    if again.frame_ids != pool.frame_ids:
        raise SplitError(layout.split_json, "the split's frames changed while the candidates were scored",
                         "run the ranking again")
    ranked = sorted(pool.frame_ids, key=lambda f: (-scores[f], order_key(info.seed, "candidates", f), f))
    building = dict(zip(pool.frame_ids, pool.buildings, strict=True))
    write_candidates(layout, pool.split, ranked, building, [float(scores[f]) for f in ranked])
    _update_split_json(layout, RankingJson(
        split=pool.split, order=order, model=model, variant=variant, fingerprint=fingerprint, scored=len(ranked),
        ranked_at=datetime.now(UTC).isoformat(timespec="seconds")))
    return RankReport(pool.split, order, len(ranked), model, variant, fingerprint)


def restore_seeded_order(layout: DatasetLayout, split: str = RANKED_SPLIT) -> RankReport:
    """Put a ranked candidate queue back in the seeded order (as `gonogo-data split` writes it: ``3 x`` the NO GO
    target, long enough to hold every frame already labelled) and drop the ranking from ``split.json``; a queue
    in the seeded order already is left as it is.

    Raises:
        SplitError: as :func:`candidate_pool`.
    """
    pool = candidate_pool(layout, split)
    info = load_split(layout)
    if info.ranking is None or info.ranking.split != split:  # already in the seeded order (perhaps extended)
        return RankReport(split, "random", len(read_queue_ids(layout, split, "candidates")))
    order = seeded_order(pool.frame_ids, info.seed, "candidates")
    queue = order[: initial_queue_length(order, info.target_negatives, hand_labelled(layout))]
    building = dict(zip(pool.frame_ids, pool.buildings, strict=True))
    write_candidates(layout, split, queue, building)
    _update_split_json(layout, None)
    return RankReport(split, "random", len(queue))


def import_queue_labels(layout: DatasetLayout, file: Path, *, annotator: str | None, queue: str,
                        strict: bool = False) -> ImportReport:
    """``labels import --queue``: label only ``queue``'s (``train``, ``val`` or ``test``) candidate queue from a
    label file, in order, until the split's NO GO target is met, extending the queue as needed (see
    :mod:`pipeline.labels.io`).

    Raises:
        LabelError: see :func:`pipeline.labels.io.resolve_file`; no annotator.
        SplitError: no split yet, or ``queue`` is not a split of it (``val`` without validation buildings).
    """
    res = resolve_file(layout, file, annotator, strict=strict, one_annotator=True)
    who, split = check_annotator(annotator or ""), queue  # resolve_file refused no annotator
    store = LabelStore(layout.labels_db)
    current = current_labels(store)
    warnings: list[str] = []
    info = load_split(layout)
    check_split_present(info, split)
    target = info.target_negatives
    file_labels = {fid: lab for (_, fid), lab in res.labels.items()}
    todo: dict[tuple[str, str], str] = {}
    walked = not_in_file = extended = negatives = unchanged = 0
    used: set[str] = set()
    pos = 0
    ids = read_queue(layout, split, "candidates")
    while negatives < target:
        if pos == len(ids):
            added = extend_candidates(layout, split, CANDIDATE_FACTOR * max(1, target - negatives))
            if added == 0:
                break
            extended += added
            ids = read_queue(layout, split, "candidates")
        fid = ids[pos]
        pos += 1
        walked += 1
        have = current.get((who, fid))
        new = file_labels.get(fid)
        if new is not None:
            used.add(fid)
            if new == have or (new == "retract" and have is None):
                unchanged += 1
            else:
                todo[(who, fid)] = new
                have = None if new == "retract" else new
        elif have is None:
            not_in_file += 1
        negatives += have == "no_go"
    written = write_labels(store, todo, "import", f"{split}/candidates")
    if negatives < target:
        warnings.append(f"{split}: the whole candidate pool was walked and {negatives} NO GO found for a target of "
                        f"{target}")
    return ImportReport(file, res.rows, res.matched, len(res.labels), written, unchanged, res.superseded,
                        res.problems, split, walked, not_in_file, extended, negatives, target,
                        len(set(file_labels) - used), tuple(warnings), res.prelabels_unchanged,
                        res.conflicts)
