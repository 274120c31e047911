"""The shared stderr console and progress bar (quiet when stderr is not a terminal).

Importing the kit installs them as the drawer of the library's reports (:mod:`schemas.progress`): the library
reports, the command line draws.
"""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from schemas.progress import Drawer, set_drawer

console = Console(stderr=True)


def make_progress(*, transient: bool = False) -> Progress:
    """A rich progress bar with counts and ETA; quiet when stderr is not a terminal."""
    return Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=transient,
        disable=not console.is_terminal,
    )


set_drawer(Drawer(lambda transient: make_progress(transient=transient),
                  lambda message: console.print(message, highlight=False), lambda: console.is_terminal))
