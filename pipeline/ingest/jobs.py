"""Many sources at once: the executors that run the sources' ingests, and the driver that commits their rows.

One source's ingest is always :func:`pipeline.ingest.tasks.run_task` (the steps of
:mod:`pipeline.ingest.recording`, its errors kept to that source), wherever it runs. An *executor* decides where; it is
small (:class:`Executor`): ``run(tasks, on_progress)`` yields each task's :class:`SourceOutcome` as it finishes
and passes on the :class:`ProgressEvent` its workers send. There are three:

- :class:`InProcess`: one source after another in this process (``--jobs 1``);
- :class:`pipeline.ingest.local_jobs.LocalProcesses`: ``--jobs N`` sources at once, one worker process each;
- :class:`pipeline.ingest.dask_jobs.DaskExecutor`: one dask task per source on a cluster (``--executor dask``).

The driver (:func:`drive`) is the same for all three and runs in the calling process. It alone writes
``recordings.parquet`` (:func:`pipeline.ingest.store.commit_rows`, one commit per finished source, under the
dataset's lock file); the workers write their recording's images and part only. It shows one progress display
(a line per source being read and one for all sources), reports each source's warnings and error in the order
the sources were given, whatever order they finish in, and returns one result per source in that order. Sources
with the same content (one log under two names) never run at the same time: the later copies wait for a second
round, and so find the first one ingested, as they would one after another.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from dataclasses import replace
from typing import Any, Protocol

from pipeline.errors import IngestError
from pipeline.ingest.params import IngestParams, Report, SourceResult
from pipeline.ingest.store import commit_rows
from pipeline.ingest.tasks import EventBoard, OnProgress, ProgressEvent, SourceOutcome, SourceTask, run_task
from pipeline.readers.identity import recording_identity
from pipeline.readers.sources import SourceSpec
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout
from schemas.progress import ProgressSink, TaskID, report_progress

#: The executors ``--executor`` names.
EXECUTORS = ("local", "dask")
#: Decode threads per source when one source is ingested at a time.
SEQUENTIAL_WORKERS = 2


class Executor(Protocol):
    """Runs tasks somewhere and yields their outcomes as they finish (in any order).

    ``concurrent`` is False when tasks run one after another (then copies of one log need no second round).
    """

    concurrent: bool

    def run(self, tasks: Sequence[SourceTask], on_progress: OnProgress) -> Iterator[SourceOutcome]: ...


class ProgressRelay:
    """Shows the :class:`ProgressEvent` of every source on one display (the command line's, see
    :mod:`schemas.progress`)."""

    def __init__(self, progress: ProgressSink) -> None:
        self.progress = progress
        self._ids: dict[tuple[int, int], TaskID] = {}

    def __call__(self, ev: ProgressEvent) -> None:
        key = (ev.source, ev.task)
        if key not in self._ids:
            self._ids[key] = self.progress.add_task(ev.description or "", total=ev.total, info=ev.info or "")
        fields: dict[str, Any] = {} if ev.info is None else {"info": ev.info}
        self.progress.update(self._ids[key], total=ev.total, completed=ev.completed, **fields)


class InProcess:
    """One source after another, in this process."""

    concurrent = False

    def run(self, tasks: Sequence[SourceTask], on_progress: OnProgress) -> Iterator[SourceOutcome]:
        for task in tasks:
            yield run_task(task, EventBoard(task.index, on_progress))


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def free_cores() -> int:
    """The cores not busy now: this process's cores less the last minute's load average (at least 1)."""
    n = cores()
    try:
        busy = os.getloadavg()[0]
    except OSError:
        busy = 0.0
    return max(1, min(n, int(n - busy + 0.5)))


def plan_jobs(jobs: int, params: IngestParams, n_sources: int) -> tuple[int, IngestParams]:
    """How many sources run at once and each one's decode threads.

    ``jobs`` 0 takes the free cores (:func:`free_cores`); never more jobs than sources. ``params.workers`` 0
    (auto) gives :data:`SEQUENTIAL_WORKERS` threads to a lone job, else the cores divided among the jobs (at least
    one each): a job's reading, sampling and PNG encoding run beside its decode threads, so ``jobs x workers``
    at about the core count keeps every core busy without oversubscribing them.
    """
    if jobs < 0:
        raise IngestError("--jobs", f"{jobs} is negative", "pass a number of sources at once, or 0 for the free cores")
    n = max(1, min(jobs or free_cores(), max(1, n_sources)))
    if params.workers == 0:
        params = replace(params, workers=SEQUENTIAL_WORKERS if n == 1 else max(1, cores() // n))
    return n, params


def check_executor(kind: str, scheduler: str | None = None) -> None:
    """Raise :class:`IngestError` for an unknown executor, or ``--scheduler`` without ``--executor dask``."""
    if kind not in EXECUTORS:
        raise IngestError("--executor", f"unknown executor {kind!r}", f"use one of {', '.join(EXECUTORS)}")
    if scheduler and kind != "dask":
        raise IngestError("--scheduler", "a scheduler address is for --executor dask", "add --executor dask")


@contextlib.contextmanager
def open_executor(kind: str, jobs: int, scheduler: str | None = None) -> Iterator[Executor]:
    """The executor ``--executor`` names, for ``jobs`` sources at once (closed on exit).

    Raises:
        IngestError: see :func:`check_executor`; a cluster that cannot be reached.
    """
    check_executor(kind, scheduler)
    if kind == "dask":
        from pipeline.ingest.dask_jobs import DaskExecutor

        with DaskExecutor(jobs, scheduler) as dask_executor:
            yield dask_executor
    elif jobs > 1:
        from pipeline.ingest.local_jobs import LocalProcesses

        yield LocalProcesses(jobs)
    else:
        yield InProcess()


def rounds(tasks: Sequence[SourceTask], concurrent: bool) -> list[list[SourceTask]]:
    """The tasks in rounds: a copy of a log already in an earlier task (same recording id) waits a round."""
    if not concurrent:
        return [list(tasks)]
    seen: dict[str, int] = {}
    out: list[list[SourceTask]] = []
    for t in tasks:
        try:
            rid = recording_identity(t.spec).recording_id
        except (GoNoGoError, OSError):
            rid = f"unreadable:{t.index}"  # its task reports why
        k = seen.get(rid, 0)
        seen[rid] = k + 1
        while len(out) <= k:
            out.append([])
        out[k].append(t)
    return out


def drive(executor: Executor, specs: Sequence[SourceSpec], layout: DatasetLayout, params: IngestParams, *,
          on_error: Report, on_warning: Report) -> list[SourceResult]:
    """Ingest ``specs`` with ``executor`` into ``layout``: commit each finished source's row, show the progress,
    report warnings and errors in the sources' order. Returns one result per source, in that order."""
    tasks = [SourceTask(i, spec, layout.root, params) for i, spec in enumerate(specs)]
    results: dict[int, SourceResult] = {}
    notes: dict[int, tuple[str, ...]] = {}
    shown = 0
    with report_progress() as progress:
        relay = ProgressRelay(progress)
        overall = progress.add_task("sources", total=len(tasks), info="")
        for batch in rounds(tasks, executor.concurrent):
            for out in executor.run(batch, relay):
                results[out.index], notes[out.index] = _commit(layout, out)
                failed = sum(not r.ok for r in results.values())
                progress.update(overall, completed=len(results), info=f"{failed} failed" if failed else "")
                while shown in results:  # report in the sources' order
                    for w in notes[shown]:
                        on_warning(w)
                    if not results[shown].ok:
                        on_error(results[shown].error)
                    shown += 1
    return [results[i] for i in range(len(tasks))]


def _commit(layout: DatasetLayout, out: SourceOutcome) -> tuple[SourceResult, tuple[str, ...]]:
    """Commit a finished source's row; its result (failed if the commit failed) and its warnings."""
    if out.commit is None:
        return out.result, out.warnings
    try:
        committed = commit_rows(layout, [out.commit])
    except GoNoGoError as err:
        return SourceResult(out.result.path, "failed", error=str(err)), out.warnings
    except OSError as err:
        msg = (f"{layout.recordings}: cannot commit the recording of {out.result.path} "
               f"({err.strerror or err}); check the dataset folder's free space and permissions, then re-run")
        return SourceResult(out.result.path, "failed", error=msg), out.warnings
    return replace(out.result, warnings=out.result.warnings + tuple(committed)), out.warnings + tuple(committed)
