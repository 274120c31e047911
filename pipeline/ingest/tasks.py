"""One source's ingest as a task any executor runs: the task, its outcome, its progress events.

:func:`run_task` is the one single-source path (the steps of :mod:`pipeline.ingest.recording`, its errors kept to
that source) that :class:`pipeline.ingest.jobs.InProcess`, :mod:`pipeline.ingest.local_jobs` and
:mod:`pipeline.ingest.dask_jobs` run; :class:`EventBoard` turns its progress calls into :class:`ProgressEvent`
values a worker can send. The executors import this module, never each other.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.ingest.params import IngestParams, ProgressBoard, SourceResult
from pipeline.ingest.recording import RecordingIngest
from pipeline.ingest.store import RowCommit
from pipeline.readers.sources import SourceSpec
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout
from schemas.progress import TaskID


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
        return self._lines

    def update(self, task_id: TaskID, *, total: float | None = None, completed: float | None = None,
               **fields: Any) -> None:
        now = time.monotonic()
        if total is None and now - self._last.get(int(task_id), -1e9) < self.every_s:
            return
        self._last[int(task_id)] = now
        info = fields.get("info")
        self.emit(ProgressEvent(self.source, int(task_id), None, total, completed, None if info is None else str(info)))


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
