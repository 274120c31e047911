"""Every command of a tool, for the tests and the command reference (``docs/cli.md``) that must cover them all."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum
from typing import Any, get_args

import typer
import typer.main


@dataclass(frozen=True)
class CommandEntry:
    """One command a user can type: its full name (``gonogo-data labels import``) and its click command."""

    name: str
    command: Any  # typer's click command (typer.core.TyperCommand)

    @property
    def help(self) -> str:
        return str(self.command.help or "").strip()

    @property
    def options(self) -> list[Any]:
        """Its visible options (not arguments, not hidden ones, not -h/--help)."""
        return [p for p in self.command.params
                if p.param_type_name == "option" and not getattr(p, "hidden", False)]


def option_enum(param: Any) -> type[Enum] | None:
    """The enumeration an option's values come from (for ``list[E]`` / ``E | None`` too), or None."""
    descriptor = getattr(param, "type_descriptor", None)
    annotation = getattr(descriptor, "annotation", None)
    stack = [annotation]
    while stack:
        current = stack.pop()
        if isinstance(current, type) and issubclass(current, Enum):
            return current
        stack.extend(get_args(current))
    return None


def walk(app: typer.Typer, prog: str) -> Iterator[CommandEntry]:
    """Every leaf command of ``app``, named as typed after ``prog``, in registration order."""
    yield from _walk(typer.main.get_command(app), prog)


def _walk(command: Any, name: str) -> Iterator[CommandEntry]:
    subcommands = getattr(command, "commands", None)
    if subcommands is None:
        yield CommandEntry(name, command)
        return
    for sub_name, sub in subcommands.items():
        if not getattr(sub, "hidden", False):
            yield from _walk(sub, f"{name} {sub_name}")
