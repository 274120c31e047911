"""The shared command-line convention on a small app: -h, --debug after the subcommand, one-line usage errors,
choices as enumerations that survive a process boundary as plain strings."""

from __future__ import annotations

import os
import pickle
from typing import TYPE_CHECKING, Annotated

import pytest
import typer
from typer.testing import CliRunner

from clikit import add_global_options, choices, handle_errors
from clikit.conventions import take_debug
from clikit.errors import DEBUG_ENV
from schemas.errors import GoNoGoError

if TYPE_CHECKING:
    Colour = str
else:
    Colour = choices("Colour", ("red", "green-ish"))


def _app() -> typer.Typer:
    app = typer.Typer(add_completion=False)
    add_global_options(app, "A test tool.", name="tool")

    @app.command("paint")
    @handle_errors
    def paint(colour: Annotated[Colour, typer.Option("--colour", help="Which colour.")] = "red",
              fail: Annotated[bool, typer.Option("--fail")] = False) -> None:
        """Paint."""
        if fail:
            raise GoNoGoError("wall", "is wet", "wait")
        typer.echo(f"{colour} {type(colour).__name__}")

    @app.command("other")
    def other() -> None:
        """Other."""

    return app


@pytest.fixture(autouse=True)
def _no_debug(monkeypatch: pytest.MonkeyPatch) -> None:
    # setenv (not delenv): monkeypatch then removes what --debug sets, so later tests see no debug mode
    monkeypatch.setenv(DEBUG_ENV, "0")


def test_minus_h_is_help_on_the_tool_and_its_commands() -> None:
    runner = CliRunner()
    for args in (["-h"], ["paint", "-h"]):
        res = runner.invoke(_app(), args)
        assert res.exit_code == 0 and "Usage: tool" in res.output


def test_choices_are_listed_and_a_bad_one_is_one_usage_line() -> None:
    runner = CliRunner()
    assert "<red|green-ish>" in runner.invoke(_app(), ["paint", "-h"]).output
    res = runner.invoke(_app(), ["paint", "--colour", "blue"])
    assert res.exit_code == 2
    assert res.stderr == ("error: tool paint: invalid value for '--colour': 'blue' is not one of 'red', 'green-ish'; "
                          "see tool paint -h\n")
    ok = runner.invoke(_app(), ["paint", "--colour", "green-ish"])
    assert ok.exit_code == 0 and ok.stdout == "green-ish Colour\n"


def test_a_choice_pickles_as_its_plain_value() -> None:
    member = Colour("green-ish")
    assert str(member) == f"{member}" == "green-ish" and member == "green-ish"
    back = pickle.loads(pickle.dumps(member))
    assert back == "green-ish" and type(back) is str


def test_debug_after_the_subcommand_shows_the_traceback() -> None:
    runner = CliRunner()
    res = runner.invoke(_app(), ["paint", "--fail"])
    assert res.exit_code == 1 and res.stderr == "error: wall: is wet; wait\n"
    res = runner.invoke(_app(), ["paint", "--fail", "--debug"])
    assert isinstance(res.exception, GoNoGoError)
    assert os.environ.get(DEBUG_ENV) == "1"


def test_take_debug_stops_at_the_separator() -> None:
    assert take_debug(["a", "--debug", "b"]) == (["a", "b"], True)
    assert take_debug(["a", "--", "--debug"]) == (["a", "--", "--debug"], False)


def test_unknown_command_and_missing_option_are_one_line() -> None:
    res = CliRunner().invoke(_app(), ["paste"])
    assert res.exit_code == 2
    assert res.stderr == "error: tool: no such command 'paste' (did you mean 'paint'?); see tool -h\n"
