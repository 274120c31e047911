"""Cache keys of the labelling app: the identity of what is on disk (a few stat calls), so a cache is
re-read when its file changes and only then.
"""

from __future__ import annotations

from pathlib import Path

from schemas.layout import DatasetLayout
from schemas.tables import SPLITS


def stat_key(path: Path) -> tuple[str, int, int]:
    try:
        st_ = path.stat()
    except OSError:
        return (path.name, 0, -1)
    return (path.name, st_.st_mtime_ns, st_.st_size)


def manifest_signature(layout: DatasetLayout) -> tuple[tuple[str, int, int], ...]:
    """Changes whenever ``recordings.parquet`` or a frames part is rewritten (e.g. a re-ingest)."""
    parts = sorted(layout.frames_dir.glob("*.parquet")) if layout.frames_dir.exists() else []
    return (stat_key(layout.recordings), *(stat_key(p) for p in parts))


def file_signature(path: Path) -> tuple[str, int, int]:
    return stat_key(path)


def labels_signature(layout: DatasetLayout) -> tuple[tuple[str, int, int], ...]:
    """Changes with every committed label (by any session or process): stat of the database and its WAL."""
    db = layout.labels_db
    return (stat_key(db), stat_key(db.with_name(db.name + "-wal")))


def sets_signature(layout: DatasetLayout) -> tuple[tuple[str, int, int], ...]:
    return (stat_key(layout.split_json), *(stat_key(queue_file(layout, s, k)) for s in SPLITS
                                            for k in ("positives", "candidates")))


def queue_file(layout: DatasetLayout, split: str, kind: str) -> Path:
    return layout.positives(split) if kind == "positives" else layout.candidates(split)
