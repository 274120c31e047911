"""The command-line convention every GoNoGo tool shares, applied in one place (:func:`apply_conventions`).

- ``-h`` as well as ``--help``, on every command (``help_option_names``, inherited by every subcommand).
- ``--debug`` anywhere on the line: before the subcommand (the app's own option) or after it, as in
  ``gonogo-data ingest logs/ -d ds --debug`` (:class:`ConventionGroup` takes it off the line before parsing).
- Shell completion: ``--install-completion`` / ``--show-completion`` on each tool.
- Choices are enumerations (:func:`choices`): typer shows them in help (``<a|b|c>``) and a bad value exits 2 with
  the list.
- A usage error is one line too, like every other error, and exits 2:
  ``error: gonogo-data export: invalid value for '--format' / '-f': 'coco' is not one of 'hf', ...; see
  gonogo-data export -h``.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Iterable, Sequence
from enum import StrEnum
from typing import Any

import typer
from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError
from typer.core import TyperGroup
from typer.exceptions import Abort

from clikit.errors import DEBUG_ENV

HELP_OPTIONS = ["-h", "--help"]
CONTEXT_SETTINGS: dict[str, Any] = {"help_option_names": HELP_OPTIONS}


def take_debug(args: Sequence[str]) -> tuple[list[str], bool]:
    """``args`` without any ``--debug`` before a ``--`` separator, and whether there was one."""
    out: list[str] = []
    found = False
    for i, arg in enumerate(args):
        if arg == "--":
            out.extend(args[i:])
            break
        if arg == "--debug":
            found = True
            continue
        out.append(arg)
    return out, found


def usage_line(err: UsageError) -> str:
    """A usage error as the tools' one line: ``<command>: <what is wrong>; see <command> -h``."""
    ctx = err.ctx
    where = ctx.command_path if ctx is not None else "usage"
    message = " ".join(err.format_message().split())
    message = re.sub(r"\bValue error, ", "", message).rstrip(".")
    message = re.sub(r"\. Did you mean (.*?)\??$", r" (did you mean \1?)", message)
    message = message[:1].lower() + message[1:]
    return f"{where}: {message}; see {where} -h"


class ConventionGroup(TyperGroup):
    """The tools' root group: ``--debug`` after the subcommand too, and one-line usage errors (exit 2)."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True, windows_expand_args: bool = True,
             **extra: Any) -> Any:
        rest, debug = take_debug(sys.argv[1:] if args is None else list(args))
        if debug:
            os.environ[DEBUG_ENV] = "1"
        if not standalone_mode:
            return super().main(rest, prog_name, complete_var, False, windows_expand_args, **extra)
        try:
            rv = super().main(rest, prog_name, complete_var, False, windows_expand_args, **extra)
        except NoArgsIsHelpError as err:  # the help was shown
            sys.exit(err.exit_code)
        except UsageError as err:
            sys.stderr.write(f"error: {usage_line(err)}\n")
            sys.exit(err.exit_code)
        except ClickException as err:
            err.show()
            sys.exit(err.exit_code)
        except Abort:
            sys.stderr.write("Aborted!\n")
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


def apply_conventions(app: typer.Typer, *, name: str | None = None) -> None:
    """Give a tool's root ``app`` the shared convention: ``-h``, ``--debug`` anywhere, shell completion.

    Set on the app after it is made (its ``TyperInfo`` and completion flag), so the tools' own
    ``typer.Typer(...)`` lines need no change.
    """
    if name is not None:
        app.info.name = name
    app.info.context_settings = dict(CONTEXT_SETTINGS)
    app.info.cls = ConventionGroup
    app._add_completion = True


def choices(name: str, values: Iterable[str]) -> type[StrEnum]:
    """A string enumeration of ``values`` for a typer option: shown in help, a bad value exits 2 with the list.

    Members are ``str`` (``StrEnum``), equal to their value and printed as it, so library calls take them as they
    are; a member pickles as its plain value, so one can cross to a worker process that never made the enum.
    """
    members = {v: v for v in values}
    enum = StrEnum(name, members)  # type: ignore[misc]
    enum.__module__ = __name__
    enum.__reduce_ex__ = _reduce_to_str  # type: ignore[method-assign,assignment]
    return enum


def _reduce_to_str(self: StrEnum, protocol: object) -> tuple[type[str], tuple[str]]:
    return str, (self.value,)
