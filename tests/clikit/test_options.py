"""Shared options: ``--version`` prints the installed version; list options take ``A,B`` and repeats alike."""

from __future__ import annotations

from importlib import metadata

import typer
from typer.testing import CliRunner

from clikit import add_global_options, split_list
from clikit.options import tool_version
from pipeline import __version__


def test_split_list_accepts_commas_and_repeats() -> None:
    assert split_list(["A,B", "C", " D , ,E "]) == ["A", "B", "C", "D", "E"]
    assert split_list(None) == [] and split_list([]) == []


def test_version_option_prints_the_installed_version() -> None:
    app = typer.Typer(add_completion=False)
    add_global_options(app, "test app")

    @app.command("noop")
    def noop() -> None:
        """Nothing."""

    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.stdout.strip() == metadata.version("gonogo-data") == tool_version() == __version__


def test_global_options_keep_the_help_text() -> None:
    app = typer.Typer(add_completion=False)
    add_global_options(app, "The help of this app.")

    @app.command("noop")
    def noop() -> None:
        """Nothing."""

    res = CliRunner().invoke(app, ["--help"])
    assert res.exit_code == 0 and "The help of this app." in res.stdout and "--debug" in res.stdout
