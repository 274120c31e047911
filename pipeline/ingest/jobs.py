"""Many sources at once: the executors that run the sources' ingests, and the driver that commits their rows.

One source's ingest is always :func:`run_task` (the steps of :mod:`pipeline.ingest.recording`, its errors kept to
that source), wherever it runs. An *executor* decides where; it is small (:class:`Executor`): ``run(tasks,
on_progress)`` yields each task's :class:`SourceOutcome` as it finishes and passes on the :class:`ProgressEvent`
its workers send. There are three:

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
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

from rich.progress import Progress, TaskID

from clikit import make_progress
from pipeline.errors import IngestError
from pipeline.ingest.params import IngestParams, ProgressBoard, Report, SourceResult
from pipeline.ingest.recording import RecordingIngest
from pipeline.ingest.store import RowCommit, commit_rows
from pipeline.readers.identity import recording_identity
from pipeline.readers.sources import SourceSpec
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout

#: The executors ``--executor`` names.
EXECUTORS = ("local", "dask")
#: Decode threads per source when one source is ingested at a time.
SEQUENTIAL_WORKERS = 2


@dataclass(frozen=True)
class SourceTask:
    """One source to ingest: its place among the call's sources, the source, the dataset and the options."""

    index: int
    spec: SourceSpec
    dataset: Path
    params: IngestParams


@dataclass(frozen=True)
class SourceOutcome:
    """What a task gave: the source's result, the row its driver commits (if any) and its warnings."""

    index: int
    result: SourceResult
    commit: RowCommit | None = None
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class ProgressEvent:
    """One progress call of a source's ingest, sent to the driver's display.

    ``task`` numbers the source's own progress lines; ``description`` is set when a line is added.
    """

    source: int
    task: int
    description: str | None = None
    total: float | None = None
    completed: float | None = None
    info: str | None = None

    def as_list(self) -> list[Any]:
        """The event as plain values (what a dask event carries)."""
        return [self.source, self.task, self.description, self.total, self.completed, self.info]


OnProgress = Callable[[ProgressEvent], None]


class Executor(Protocol):
    """Runs tasks somewhere and yields their outcomes as they finish (in any order).

    ``concurrent`` is False when tasks run one after another (then copies of one log need no second round).
    """

    concurrent: bool

    def run(self, tasks: Sequence[SourceTask], on_progress: OnProgress) -> Iterator[SourceOutcome]: ...


class EventBoard:
    """A :class:`~pipeline.ingest.params.ProgressBoard` that sends progress calls as :class:`ProgressEvent` through
    ``emit``: at most one update per line every ``every_s`` seconds, and always the last one (it sets the total)."""

    def __init__(self, source: int, emit: OnProgress, every_s: float = 0.25) -> None:
        self.source = source
        self.emit = emit
        self.every_s = every_s
        self._lines = 0
        self._last: dict[int, float] = {}

    def add_task(self, description: str, *, total: float | None = None, **fields: Any) -> TaskID:
        self._lines += 1
        self.emit(ProgressEvent(self.source, self._lines, description, total, 0, str(fields.get("info", ""))))
        return TaskID(self._lines)

    def update(self, task_id: TaskID, *, total: float | None = None, completed: float | None = None,
               **fields: Any) -> None:
        now = time.monotonic()
        if total is None and now - self._last.get(int(task_id), -1e9) < self.every_s:
            return
        self._last[int(task_id)] = now
        info = fields.get("info")
        self.emit(ProgressEvent(self.source, int(task_id), None, total, completed, None if info is None else str(info)))


class ProgressRelay:
    """Shows the :class:`ProgressEvent` of every source on one ``rich`` display."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self._ids: dict[tuple[int, int], TaskID] = {}

    def __call__(self, ev: ProgressEvent) -> None:
        key = (ev.source, ev.task)
        if key not in self._ids:
            self._ids[key] = self.progress.add_task(ev.description or "", total=ev.total, info=ev.info or "")
        fields: dict[str, Any] = {} if ev.info is None else {"info": ev.info}
        self.progress.update(self._ids[key], total=ev.total, completed=ev.completed, **fields)


def run_task(task: SourceTask, board: ProgressBoard) -> SourceOutcome:
    """Ingest one source, all but the commit: the one single-source path every executor runs.

    A source that fails gives a failed result (one line ``<file>: <problem>; <what to do>``) rather than an
    exception, so that the other sources go on; an unforeseen error is re-raised with ``--debug``.
    """
    warnings: list[str] = []
    layout = DatasetLayout(task.dataset)
    path = Path(task.spec.path)
    try:
        got = RecordingIngest(task.spec, layout, task.params, board, warnings.append).run()
    except GoNoGoError as err:
        return SourceOutcome(task.index, SourceResult(path, "failed", error=str(err)), None, tuple(warnings))
    except Exception as err:  # a reader bug or an unforeseen library error: isolate it to this source
        if os.environ.get("GONOGO_DEBUG", "") not in ("", "0"):
            raise
        msg = (f"{path}: unreadable ({type(err).__name__}: {err}); check the file, or re-run with "
               "--debug and report the traceback")
        return SourceOutcome(task.index, SourceResult(path, "failed", error=msg), None, tuple(warnings))
    return SourceOutcome(task.index, got.result, got.commit, tuple(warnings))


def lost(task: SourceTask, why: str) -> SourceOutcome:
    """The outcome of a task whose worker stopped before it answered (killed, out of memory, a lost host)."""
    msg = (f"{task.spec.path}: its ingest stopped before it finished ({why}); nothing of it was committed and "
           "what it wrote is cleaned up by the next ingest: re-run the same command to resume (if the system "
           "killed it for memory, use fewer --jobs)")
    return SourceOutcome(task.index, SourceResult(Path(task.spec.path), "failed", error=msg))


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
    with make_progress() as progress:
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
