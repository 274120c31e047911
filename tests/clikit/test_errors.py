"""``handle_errors``: a library error is one ``error:`` line and exit 1; ``--debug`` keeps the traceback."""

from __future__ import annotations

import pytest
import typer
from typer.testing import CliRunner

from clikit import add_global_options, debug_enabled, error_line, handle_errors
from schemas.errors import GoNoGoError


def _app() -> typer.Typer:
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    add_global_options(app, "test app")

    @app.command("fail")
    @handle_errors
    def fail() -> None:
        raise GoNoGoError("things.csv", "column vx is missing", "add a vx column")

    @app.command("ok")
    @handle_errors
    def ok() -> None:
        typer.echo("fine")

    return app


def test_handle_errors_prints_one_error_line_and_exits_1(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GONOGO_DEBUG", "0")  # off; monkeypatch restores the variable afterwards
    res = CliRunner().invoke(_app(), ["fail"])
    assert res.exit_code == 1
    assert res.stderr.splitlines() == ["error: things.csv: column vx is missing; add a vx column"]
    assert "Traceback" not in res.output


def test_handle_errors_passes_results_through(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GONOGO_DEBUG", "0")  # off; monkeypatch restores the variable afterwards
    res = CliRunner().invoke(_app(), ["ok"])
    assert res.exit_code == 0 and res.stdout.strip() == "fine"


def test_debug_flag_reraises_the_library_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GONOGO_DEBUG", "0")  # off; monkeypatch restores the variable afterwards
    res = CliRunner().invoke(_app(), ["--debug", "fail"])
    assert isinstance(res.exception, GoNoGoError)
    assert debug_enabled()  # the flag set it for the process


def test_debug_enabled_reads_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GONOGO_DEBUG", "0")
    assert not debug_enabled()
    monkeypatch.setenv("GONOGO_DEBUG", "1")
    assert debug_enabled()


def test_error_line_writes_one_stderr_line(capsys: pytest.CaptureFixture[str]) -> None:
    error_line("x: y; z")
    captured = capsys.readouterr()
    assert captured.err == "error: x: y; z\n" and captured.out == ""
