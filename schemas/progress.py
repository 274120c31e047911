"""Progress and status lines of the library: the library reports, a command line draws.

Library code opens :func:`report_progress` and adds and advances its tasks on what it gets, and says a status
line with :func:`note`. Without a drawer (a test, a notebook, a worker process) the progress goes nowhere and a
note is one plain line on stderr. A command line installs its drawer once with :func:`set_drawer`: the command-
line kit (:mod:`clikit.progress`) installs its rich bar and console, so no library module imports ``rich`` or
``typer`` for a progress bar. Events of one kind with a richer shape keep their own hooks (for example
``costmap.make.Hooks``); this is the common one.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol, TypeAlias

#: A drawer's handle of one task (rich's ``TaskID``, or a plain int).
TaskID: TypeAlias = Any


class ProgressSink(Protocol):
    """What library code calls to report progress (the subset of ``rich.progress.Progress`` it uses)."""

    def add_task(self, description: str, *, total: float | None = ..., **fields: Any) -> TaskID: ...

    def update(self, task_id: TaskID, *, total: float | None = ..., completed: float | None = ...,
               advance: float | None = ..., **fields: Any) -> None: ...

    def advance(self, task_id: TaskID, advance: float = ...) -> None: ...


class NullProgress:
    """A sink that draws nothing (the default)."""

    def __init__(self) -> None:
        self._tasks = 0

    def __enter__(self) -> NullProgress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None

    def add_task(self, description: str, *, total: float | None = None, **fields: Any) -> TaskID:
        self._tasks += 1
        return self._tasks

    def update(self, task_id: TaskID, *, total: float | None = None, completed: float | None = None,
               advance: float | None = None, **fields: Any) -> None:
        return None

    def advance(self, task_id: TaskID, advance: float = 1) -> None:
        return None


ProgressFactory = Callable[[bool], AbstractContextManager[ProgressSink]]


def _plain_note(message: str) -> None:
    sys.stderr.write(message + "\n")
    sys.stderr.flush()


@dataclass(frozen=True)
class Drawer:
    """How a command line shows the library's reports: a progress display (``transient`` or kept), a status line,
    and whether it draws on a terminal (when not, long loops print a line now and then instead)."""

    progress: ProgressFactory
    note: Callable[[str], None] = _plain_note
    interactive: Callable[[], bool] = lambda: False


_DEFAULT = Drawer(lambda _transient: NullProgress())
_drawer: list[Drawer] = [_DEFAULT]


def set_drawer(drawer: Drawer | None) -> None:
    """Install the drawer of this process's reports (``None``: back to drawing nothing)."""
    _drawer[0] = drawer or _DEFAULT


def report_progress(*, transient: bool = False) -> AbstractContextManager[ProgressSink]:
    """A progress sink for one piece of work (``with report_progress() as progress: ...``)."""
    return _drawer[0].progress(transient)


def note(message: str) -> None:
    """Say one status line (on stderr)."""
    _drawer[0].note(message)


def interactive() -> bool:
    """Whether the reports are drawn on a terminal (a bar the user sees) rather than into a log."""
    return _drawer[0].interactive()
