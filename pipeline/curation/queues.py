"""Every read and write of a split's queue files, ``sets/<split>/positives.parquet`` and ``candidates.parquet``.

The orders themselves are made elsewhere in :mod:`pipeline.curation` (the seeded orders by
:func:`pipeline.curation.split.make_split`, a longer queue by :func:`pipeline.curation.sets.extend_candidates`,
a ranked one by :mod:`pipeline.curation.ranking`); they all read and write the files here, so the tables' shape
and the queue length rule live in one place. This module imports no other curation module.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pyarrow as pa

from pipeline.errors import SplitError
from schemas.io import read_parquet, write_parquet
from schemas.layout import DatasetLayout
from schemas.tables import CANDIDATES, POSITIVES, SPLITS

CANDIDATE_FACTOR = 3  # initial candidate queue length, in multiples of the NO GO target


def check_split_name(split: str) -> str:
    """Refuse anything but ``train``, ``val`` and ``test``."""
    if split not in SPLITS:
        raise SplitError(repr(split), f"not a split (one of {', '.join(SPLITS)})", "use train, val or test")
    return split


def positives_table(schema_rows: Sequence[str], building_of: Mapping[str, str]) -> pa.Table:
    """A ``positives`` table of the ids in that order."""
    return POSITIVES.from_columns({
        "rank": pa.array(range(len(schema_rows)), pa.int32()),
        "frame_id": pa.array(list(schema_rows), pa.string()),
        "building": pa.array([building_of[f] for f in schema_rows], pa.string()),
    })


def candidates_table(ids: Sequence[str], building_of: Mapping[str, str],
                     scores: Sequence[float] | None = None) -> pa.Table:
    """A ``candidates`` table of ``ids`` in that order, with their ranking scores (null in the seeded order)."""
    return CANDIDATES.from_columns({
        "rank": pa.array(range(len(ids)), pa.int32()), "frame_id": pa.array(list(ids), pa.string()),
        "building": pa.array([building_of[f] for f in ids], pa.string()),
        "score": pa.array(list(scores) if scores is not None else [None] * len(ids), pa.float64()),
    })


def initial_queue_length(order: Sequence[str], target_negatives: int, labelled: set[str]) -> int:
    """Queue length: ``CANDIDATE_FACTOR`` x target, and long enough to hold every hand-labelled candidate."""
    n = CANDIDATE_FACTOR * target_negatives
    for rank, fid in enumerate(order):
        if fid in labelled:
            n = max(n, rank + 1)
    return min(n, len(order))


def write_positives(layout: DatasetLayout, split: str, ids: Sequence[str], building_of: Mapping[str, str]) -> None:
    """Write ``split``'s positive order (atomically)."""
    write_parquet(POSITIVES, positives_table(ids, building_of), layout.positives(split))


def write_candidates(layout: DatasetLayout, split: str, ids: Sequence[str], building_of: Mapping[str, str],
                     scores: Sequence[float] | None = None) -> None:
    """Write ``split``'s candidate queue (atomically), with its ranking scores when ranked."""
    write_parquet(CANDIDATES, candidates_table(ids, building_of, scores), layout.candidates(split))


def read_queue_ids(layout: DatasetLayout, split: str, kind: str) -> list[str]:
    """Frame ids of ``sets/<split>/<kind>.parquet`` in rank order (empty when the file does not exist)."""
    check_split_name(split)
    if kind not in ("positives", "candidates"):
        raise SplitError(repr(kind), "not a queue (positives or candidates)", "use positives or candidates")
    schema, path = (POSITIVES, layout.positives(split)) if kind == "positives" else \
        (CANDIDATES, layout.candidates(split))
    if not path.exists():
        return []
    table = read_parquet(schema, path, columns=["rank", "frame_id"]).sort_by("rank")
    return [str(f) for f in table.column("frame_id").to_pylist()]


def read_candidate_scores(layout: DatasetLayout, split: str) -> dict[str, float]:
    """``frame_id -> score`` of a ranked candidate queue (empty in the seeded order, for a version-1 file, which
    has no scores, or without a queue)."""
    check_split_name(split)
    path = layout.candidates(split)
    if not path.exists():
        return {}
    table = read_parquet(CANDIDATES, path, columns=["frame_id", "score"])  # a missing column is left out
    if "score" not in table.column_names:
        return {}
    return {str(f): float(v) for f, v in zip(table.column("frame_id").to_pylist(), table.column("score").to_pylist(),
                                             strict=True) if v is not None}
