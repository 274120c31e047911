"""Library errors to the command line's contract: one line ``error: <thing>: <problem>; <hint>``, exit code 1."""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import typer

from schemas.errors import GoNoGoError
from schemas.safe_text import terminal_safe

P = ParamSpec("P")
R = TypeVar("R")

DEBUG_ENV = "GONOGO_DEBUG"


def debug_enabled() -> bool:
    """True when ``--debug`` was given (or ``GONOGO_DEBUG`` is set to anything but ``0``)."""
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def error_line(message: str) -> None:
    """Print one ``error: ...`` line on stderr (control characters from data shown as escapes, never acted on)."""
    sys.stderr.write(f"error: {terminal_safe(message)}\n")
    sys.stderr.flush()


def handle_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Turn :class:`GoNoGoError` into ``error: ...`` + exit 1 (tracebacks only with ``--debug``)."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except GoNoGoError as err:
            if debug_enabled():
                raise
            error_line(str(err))
            raise typer.Exit(code=1) from err

    return wrapper
