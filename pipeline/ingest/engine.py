"""The ingest engine: one source log -> one recording of a dataset.

Per source: choose the topics by type, decide the time base, stream the camera messages through the grid
sampler (only the chosen frame of each slot is decoded, on ``workers`` threads fed through a bounded queue, with
libjpeg's reduced-size decoding where the crop allows), crop/mask/rotate/resize, write one PNG per sampled frame,
interpolate speed and pose at the frame times, run Algorithm 1, then write the frames part (atomically); the
driver of the ingest then writes the recording's row in ``recordings.parquet`` (atomically, under the dataset's
lock file). Many sources run one after another, or ``jobs`` at once in worker processes, or as tasks on a dask
cluster (:mod:`pipeline.ingest.jobs`): the same single-source path everywhere, and the driver alone commits.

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
- :mod:`pipeline.ingest.store`: the recording's state in the dataset (up to date, relabel, re-attach, commit);
- :mod:`pipeline.ingest.jobs`: many sources at once (the executors and the driver that commits their rows).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from pipeline.dataset.directory import open_dataset
from pipeline.ingest.jobs import SEQUENTIAL_WORKERS, check_executor, drive, open_executor, plan_jobs
from pipeline.ingest.params import IngestParams, ProgressBoard, Report, SourceResult, default_building
from pipeline.ingest.recording import RecordingIngest
from pipeline.ingest.store import commit_rows
from pipeline.ingest.stream import write_image
from pipeline.readers.odometry_columns import parse_columns
from pipeline.readers.sources import discover_sources
from schemas.layout import DatasetLayout
from schemas.progress import report_progress

__all__ = ["IngestParams", "SourceResult", "default_building", "ingest_paths", "ingest_source", "write_image"]


def ingest_source(spec: Any, layout: DatasetLayout, params: IngestParams, *, progress: ProgressBoard | None = None,
                  warn: Report | None = None) -> SourceResult:
    """Ingest one source (a spec from :func:`pipeline.readers.discover_sources`) into a dataset, commit included.

    Raises:
        SourceError: the source cannot be read or lacks a camera or motion topic.
        IngestError: an option does not fit the source (e.g. a camera profile of another size).
    """
    params.validate()
    if params.workers == 0:
        params = replace(params, workers=SEQUENTIAL_WORKERS)
    report = warn or (lambda _m: None)
    if progress is not None:
        result, commit = RecordingIngest(spec, layout, params, progress, report).run()
    else:
        with report_progress() as own:
            result, commit = RecordingIngest(spec, layout, params, own, report).run()
    if commit is None:
        return result
    notes = commit_rows(layout, [commit])
    for note in notes:
        report(note)
    return replace(result, warnings=result.warnings + tuple(notes))


def ingest_paths(
    sources: Sequence[Path], dataset: Path, params: IngestParams, *, odometry: Path | None = None,
    odometry_columns: str | None = None, time_offset_s: float | None = None,
    on_error: Report | None = None, on_warning: Report | None = None,
    jobs: int = 1, executor: str = "local", scheduler: str | None = None,
) -> list[SourceResult]:
    """Ingest every log found in ``sources`` into the dataset at ``dataset`` (created if missing).

    A source that fails is reported through ``on_error`` (one line ``<file>: <problem>; <what to do>``) and
    every other source is still ingested. ``jobs`` sources run at once (0: as many as cores are free; see
    :func:`pipeline.ingest.jobs.plan_jobs`), in worker processes (``executor`` ``local``) or as tasks on a dask
    cluster (``dask``: the one at ``scheduler``, else a local one of ``jobs`` workers); the dataset that comes
    out is the same.

    Raises:
        IngestError: bad options (before any source is read), or an executor that cannot start.
    """
    params.validate()
    check_executor(executor, scheduler)
    report_error = on_error or (lambda _m: None)
    report_warning = on_warning or (lambda _m: None)
    columns = parse_columns(odometry_columns) if odometry_columns else None
    specs, errors = discover_sources(list(sources), odometry=odometry, odometry_columns=columns,
                                     time_offset_s=time_offset_s)
    n_jobs, params = plan_jobs(jobs, params, len(specs))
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
    with open_executor(executor, n_jobs, scheduler) as runner:
        results += drive(runner, specs, layout, params, on_error=report_error, on_warning=report_warning)
    return results
