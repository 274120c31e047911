"""The ingest engine: one source log -> one recording of a dataset.

Per source: choose the topics by type, decide the time base, stream the camera messages through the grid
sampler (only the chosen frame of each slot is decoded, on ``workers`` threads fed through a bounded queue, with
libjpeg's reduced-size decoding where the crop allows), crop/mask/rotate/resize, write one PNG per sampled frame,
interpolate speed and pose at the frame times, run Algorithm 1, then write the frames part (atomically) and the
recording's row in ``recordings.parquet`` (atomically, under the dataset's lock file).

Idempotent and resumable: a source whose recording id and parameters match its row in ``recordings.parquet``
(and whose part and images are present) is *up to date* and nothing is rewritten. Changed parameters, or a
changed file at the same path (a new recording id), replace that recording: images first, the frames part
next, ``recordings.parquet`` last; files of an older recording id at that path are removed only after the new
part is in place. Frame ids depend only on (recording id, stamp, lens), so hand labels survive.

This module is the entry point (:func:`ingest_paths`, :func:`ingest_source`); the work is split by job:

- :mod:`pipeline.ingest.params`: the options (:class:`IngestParams`) and the result (:class:`SourceResult`);
- :mod:`pipeline.ingest.recording`: the steps of one recording's ingest, in order;
- :mod:`pipeline.ingest.stream`: the camera stream (sampling, decode threads, one PNG per sampled frame);
- :mod:`pipeline.ingest.frames`: the frames table (speed, pose and Algorithm 1 at the frame times);
- :mod:`pipeline.ingest.store`: the recording's state in the dataset (up to date, relabel, re-attach, commit).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.progress import Progress

from clikit import make_progress
from pipeline.dataset import open_dataset
from pipeline.ingest.params import IngestParams, Report, SourceResult, default_building
from pipeline.ingest.recording import RecordingIngest
from pipeline.ingest.stream import write_image
from pipeline.readers.odometry_csv import parse_columns
from pipeline.readers.sources import discover_sources
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout

__all__ = ["IngestParams", "SourceResult", "default_building", "ingest_paths", "ingest_source", "write_image"]


def ingest_source(spec: Any, layout: DatasetLayout, params: IngestParams, *, progress: Progress | None = None,
                  warn: Report | None = None) -> SourceResult:
    """Ingest one source (a spec from :func:`pipeline.readers.discover_sources`) into a dataset.

    Raises:
        SourceError: the source cannot be read or lacks a camera or motion topic.
        IngestError: an option does not fit the source (e.g. a camera profile of another size).
    """
    params.validate()
    own = progress is None
    prog = progress or make_progress()
    try:
        if own:
            prog.start()
        return RecordingIngest(spec, layout, params, prog, warn or (lambda _m: None)).run()
    finally:
        if own:
            prog.stop()


def ingest_paths(
    sources: Sequence[Path], dataset: Path, params: IngestParams, *, odometry: Path | None = None,
    odometry_columns: str | None = None, time_offset_s: float | None = None,
    on_error: Report | None = None, on_warning: Report | None = None,
) -> list[SourceResult]:
    """Ingest every log found in ``sources`` into the dataset at ``dataset`` (created if missing).

    A source that fails is reported through ``on_error`` (one line ``<file>: <problem>; <what to do>``) and
    every other source is still ingested.

    Raises:
        IngestError: bad options (before any source is read).
    """
    params.validate()
    report_error = on_error or (lambda _m: None)
    columns = parse_columns(odometry_columns) if odometry_columns else None
    specs, errors = discover_sources(list(sources), odometry=odometry, odometry_columns=columns,
                                     time_offset_s=time_offset_s)
    results: list[SourceResult] = []
    for err in errors:
        report_error(str(err))
        results.append(SourceResult(Path(getattr(err, "thing", "?")), "failed", error=str(err)))
    if not specs and not errors:
        msg = f"{', '.join(map(str, sources))}: no logs found; pass .bag, .mcap, .db3, ROS2 bag folders or videos"
        report_error(msg)
        return [SourceResult(Path(str(sources[0]) if sources else "."), "failed", error=msg)]
    if not specs:
        return results
    layout = DatasetLayout(Path(dataset)) if params.dry_run else open_dataset(dataset, create=True, warn=on_warning)
    with make_progress() as progress:
        for spec in specs:
            try:
                results.append(ingest_source(spec, layout, params, progress=progress, warn=on_warning))
            except GoNoGoError as err:
                report_error(str(err))
                results.append(SourceResult(Path(spec.path), "failed", error=str(err)))
            except Exception as err:  # a reader bug or an unforeseen library error: isolate it to this source
                if os.environ.get("GONOGO_DEBUG", "") not in ("", "0"):
                    raise
                msg = (f"{spec.path}: unreadable ({type(err).__name__}: {err}); check the file, or re-run with "
                       "--debug and report the traceback")
                report_error(msg)
                results.append(SourceResult(Path(spec.path), "failed", error=msg))
    return results
