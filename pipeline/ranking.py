"""Ranked NO GO candidates: the train split's candidate queue ordered by a model's score, highest first.

The GAN and Gen^-1 learn from positives only, so they can be trained before anyone labels; their anomaly score
A (eq. 5) is high where a frame does not look like the driving they saw, i.e. where a NO GO frame is likely.
`gonogo-data sets --order anomaly --model RUN` scores every unlabelled frame of the train split and writes them
all to ``sets/train/candidates.parquet`` in descending score (ties in the seeded order), each with its score;
``--order model`` does the same with an FC variant's P(NO GO); ``--order random`` puts the seeded order back.
The scoring model (run, variant, a sha256 of its checkpoints) is recorded in ``split.json`` under ``ranking``
(not part of the split's fingerprint: the split's frames and buildings are unchanged). The validation and test
candidates always keep their seeded random order: a ranked evaluation set would be a biased one.

The scores come from :mod:`training.ranking`; this module only orders and writes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime

import pyarrow.compute as pc

from pipeline.errors import SplitError
from pipeline.split import (
    RankingJson,
    candidates_table,
    check_split_current,
    hand_labelled,
    initial_queue_length,
    load_split,
    order_key,
    queue_part,
    read_queue_ids,
    seeded_order,
    unflipped_frames,
)
from schemas.io import atomic_write_json, write_parquet
from schemas.layout import DatasetLayout
from schemas.tables import CANDIDATES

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
    write_parquet(CANDIDATES, candidates_table(ranked, building, [float(scores[f]) for f in ranked]),
                  layout.candidates(pool.split))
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
    write_parquet(CANDIDATES, candidates_table(queue, building), layout.candidates(split))
    _update_split_json(layout, None)
    return RankReport(split, "random", len(queue))
