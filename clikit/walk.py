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


def _type_name(param: Any) -> str:
    enum = option_enum(param)
    if enum is not None:
        return "|".join(str(m.value) for m in enum)
    if getattr(param, "is_flag", False):
        return "flag"
    annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    names = {"Path": "PATH", "int": "INT", "float": "FLOAT", "str": "TEXT", "bool": "flag"}
    stack = [annotation]
    while stack:
        current = stack.pop()
        if isinstance(current, type) and current.__name__ in names:
            return names[current.__name__]
        stack.extend(get_args(current))
    return "TEXT"


def _default(param: Any) -> str:
    if param.required:
        return "required"
    default = param.default
    if default is None or default == [] or getattr(param, "show_default", True) is False:
        return ""
    if isinstance(default, bool):
        on, off = str(param.opts[0]), str((param.secondary_opts or [""])[0])
        return on if default else off
    return f"`{default.value if isinstance(default, Enum) else default}`"


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def markdown_section(entry: CommandEntry) -> str:
    """A starting ``docs/cli.md`` section for ``entry``: heading, help, arguments and an option table."""
    help_text = entry.help.replace("\b\n", "").replace("\b", "")
    summary, _, rest = help_text.partition("\n\n")
    lines = [f"### `{entry.name}`", "", " ".join(summary.split()), ""]
    if rest.strip():
        lines += ["```", *[line.strip() for line in rest.strip().splitlines() if line.strip()], "```", ""]
    arguments = [p for p in entry.command.params if p.param_type_name == "argument"]
    for arg in arguments:
        lines.append(f"- `{str(arg.name).upper()}`: {_cell(getattr(arg, 'help', '') or '')}")
    if arguments:
        lines.append("")
    if entry.options:
        lines += ["| option | value | default | what |", "|---|---|---|---|"]
        for p in entry.options:
            names = ", ".join(f"`{o}`" for o in [*p.opts, *p.secondary_opts])
            value = _type_name(p)
            lines.append(f"| {names} | {_cell(value) if value != 'flag' else ''} | {_default(p)} | "
                         f"{_cell(p.help or '')} |")
        lines.append("")
    return "\n".join(lines)
