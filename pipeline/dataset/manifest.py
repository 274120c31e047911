"""Reading and writing the Parquet manifests: ``recordings.parquet`` and ``frames/*.parquet``."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.dataset as ds

from schemas.io import read_parquet, write_parquet
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES, RECORDINGS


def read_recordings(layout: DatasetLayout) -> pa.Table:
    """All recordings (an empty table when none was ingested yet)."""
    if not layout.recordings.exists():
        return RECORDINGS.empty()
    return read_parquet(RECORDINGS, layout.recordings)


def write_recordings(layout: DatasetLayout, table: pa.Table) -> None:
    write_parquet(RECORDINGS, table.sort_by("recording_id"), layout.recordings)


def read_frames(layout: DatasetLayout, columns: list[str] | None = None,
                filter_expr: ds.Expression | None = None) -> pa.Table:
    """Every frame of every recording (hidden temp files are ignored), optionally filtered."""
    parts = sorted(layout.frames_dir.glob("*.parquet")) if layout.frames_dir.exists() else []
    if not parts:
        empty = FRAMES.empty()
        return empty.select(columns) if columns else empty
    dataset = ds.dataset([str(p) for p in parts], format="parquet", schema=FRAMES.arrow_schema())
    return dataset.to_table(columns=columns, filter=filter_expr)


def write_frames_part(layout: DatasetLayout, recording_id: str, table: pa.Table) -> None:
    """Write one recording's frames atomically (replacing any older part)."""
    write_parquet(FRAMES, table, layout.frames_part(recording_id))
