"""The shared stderr console and progress display: a bar on a terminal, plain lines off one.

Off a terminal (a pipe, a log file, CI), :func:`make_progress` gives a :class:`PlainProgress`: no bar, but a line
per task every few seconds with its counts, rate and ETA, written whole (never wrapped at 80 columns), e.g.
``simulate building_b: 1,234/3,600 (34%) 19.6/s, elapsed 0:01:03, ETA 0:02:01``. A task done within the first
interval prints nothing, so quick commands (and tests) stay quiet.

Importing the kit installs them as the drawer of the library's reports (:mod:`schemas.progress`): the library
reports, the command line draws.
"""

from __future__ import annotations

import os
import sys
import time
from datetime import timedelta
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    Task,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from schemas.progress import Drawer, set_drawer

# soft_wrap: a warning or a long path is one line in a log, not three lines cut at 80 columns
console = Console(stderr=True, soft_wrap=True)

#: Seconds between two plain progress lines of one task (``GONOGO_PROGRESS_EVERY`` overrides).
PLAIN_EVERY_S = 5.0


def _clock(seconds: float | None) -> str:
    return "?" if seconds is None else str(timedelta(seconds=int(seconds)))


def plain_line(task: Task) -> str:
    """One progress line: ``description: done/total (pct%) rate/s, elapsed h:mm:ss, ETA h:mm:ss [info]``."""
    done = f"{int(task.completed):,}"
    if task.total:
        done += f"/{int(task.total):,} ({100 * task.completed / task.total:.0f}%)"
    speed = task.finished_speed or task.speed
    parts = [f"{task.description}: {done}"]
    if speed:
        parts.append(f"{speed:,.1f}/s,")
    parts.append(f"elapsed {_clock(task.elapsed)}")
    if task.total and not task.finished:
        parts[-1] += ","
        parts.append(f"ETA {_clock(task.time_remaining)}")
    info = str(task.fields.get("info", "") or "").strip()
    if info:
        parts.append(info)
    return " ".join(parts)


class PlainProgress(Progress):
    """A :class:`~rich.progress.Progress` that prints plain lines instead of drawing (off a terminal)."""

    def __init__(self, *columns: Any, every_s: float | None = None, **kwargs: Any) -> None:
        kwargs["disable"] = True  # no live display; this class prints its own lines
        super().__init__(*columns, **kwargs)
        env = os.environ.get("GONOGO_PROGRESS_EVERY")
        self.every_s = every_s if every_s is not None else float(env) if env else PLAIN_EVERY_S
        self._started: dict[TaskID, float] = {}
        self._printed: dict[TaskID, float] = {}  # task -> when its last line was printed

    def add_task(self, description: str, *args: Any, **kwargs: Any) -> TaskID:
        task_id = super().add_task(description, *args, **kwargs)
        self._started[task_id] = time.monotonic()
        return task_id

    def _maybe_print(self, task_id: TaskID) -> None:
        now = time.monotonic()
        last = self._printed.get(task_id, self._started.get(task_id, now))
        if now - last >= self.every_s:
            self._emit(task_id, now)

    def _emit(self, task_id: TaskID, now: float) -> None:
        with self._lock:
            task = self._tasks.get(task_id)
        if task is None:
            return
        sys.stderr.write(plain_line(task) + "\n")
        sys.stderr.flush()
        self._printed[task_id] = now

    def update(self, task_id: TaskID, *args: Any, **kwargs: Any) -> None:
        super().update(task_id, *args, **kwargs)
        self._maybe_print(task_id)

    def advance(self, task_id: TaskID, advance: float = 1) -> None:
        super().advance(task_id, advance)
        self._maybe_print(task_id)

    def stop(self) -> None:
        # a closing line for every task that printed at least once, so a log ends on the final count
        now = time.monotonic()
        for task_id in list(self._printed):
            self._emit(task_id, now)
        self._printed.clear()
        super().stop()


def make_progress(*, transient: bool = False) -> Progress:
    """Counts and ETA: a rich bar on a terminal, else :class:`PlainProgress` lines every few seconds."""
    columns = (
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    if not console.is_terminal:
        return PlainProgress(*columns, console=console, transient=transient)
    return Progress(*columns, console=console, transient=transient)


set_drawer(Drawer(lambda transient: make_progress(transient=transient),
                  lambda message: console.print(message, highlight=False), lambda: console.is_terminal))
