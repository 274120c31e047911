"""Options every GoNoGo command line shares (``--debug``, ``--version``) and the list-option convention."""

from __future__ import annotations

import os
from collections.abc import Iterable
from importlib import metadata
from typing import Annotated

import typer

from clikit.errors import DEBUG_ENV

DISTRIBUTION = "gonogo-data"  # the installed distribution whose console scripts these command lines are


def split_list(values: Iterable[str] | None) -> list[str]:
    """Accept ``A,B`` and repeated options alike: ``['A,B', 'C'] -> ['A', 'B', 'C']``."""
    out: list[str] = []
    for v in values or []:
        out.extend(p.strip() for p in v.split(",") if p.strip())
    return out


def debug_callback(debug: bool) -> None:
    """Typer callback body for the global ``--debug`` flag."""
    if debug:
        os.environ[DEBUG_ENV] = "1"


def tool_version() -> str:
    """The installed ``gonogo-data`` version (the one in ``pyproject.toml``)."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown (not installed: run `pip install -e .` in the repository)"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(tool_version())
        raise typer.Exit()


def add_global_options(app: typer.Typer, help_text: str, *, name: str | None = None) -> None:
    """Give ``app`` the options every GoNoGo command line shares: ``--debug`` and ``--version``, and the shared
    convention of :mod:`clikit.conventions` (``-h``, ``--debug`` after the subcommand too, shell completion,
    one-line usage errors). ``name``: the tool's command (``gonogo-data``), as its messages name it."""
    from clikit.conventions import apply_conventions

    apply_conventions(app, name=name)

    def main(
        debug: Annotated[bool, typer.Option(
            "--debug", help="Show tracebacks on errors (also accepted after the subcommand).")] = False,
        version: Annotated[
            bool, typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version.")
        ] = False,
    ) -> None:
        debug_callback(debug)

    main.__doc__ = help_text
    app.callback()(main)
