"""Every command of the three tools follows one convention (``clikit.conventions``); a test per rule, each failing
with the exact commands and options that break it, so a command added later is named, not missed."""

from __future__ import annotations

import pytest
import typer
from typer.testing import CliRunner

from clikit.walk import CommandEntry, option_enum, walk
from costmap.cli import app as map_app
from pipeline.cli import app as data_app
from training.cli import app as train_app

TOOLS: dict[str, typer.Typer] = {"gonogo-data": data_app, "gonogo-train": train_app, "gonogo-map": map_app}
COMMANDS: list[CommandEntry] = [e for prog, app in TOOLS.items() for e in walk(app, prog)]
#: Options whose values are a fixed set wherever they appear: each must be an enumeration.
CHOICE_OPTIONS = {"--format", "--profile", "--camera", "--split", "--include", "--lens", "--executor",
                  "--speed-source", "--order", "--queue", "--view", "--image", "--algorithm", "--device"}
#: Where a command writes a run (the others read one, as --model).
RUN_WRITERS = {"gonogo-train gan", "gonogo-train invgen", "gonogo-train fc", "gonogo-train all",
               "gonogo-train sweep", "gonogo-train ablation"}


def _invoke(entry: CommandEntry, *args: str) -> tuple[int, str]:
    prog, *path = entry.name.split()
    result = CliRunner().invoke(TOOLS[prog], [*path, *args], prog_name=prog)
    return result.exit_code, result.output


def test_the_walk_finds_every_command() -> None:
    names = {e.name for e in COMMANDS}
    assert {"gonogo-data ingest", "gonogo-data labels import", "gonogo-data label", "gonogo-train evaluate",
            "gonogo-map live"} <= names
    assert len(names) == len(COMMANDS) >= 20


@pytest.mark.parametrize("entry", COMMANDS, ids=lambda e: e.name)
def test_minus_h_shows_the_help(entry: CommandEntry) -> None:
    code, output = _invoke(entry, "-h")
    assert code == 0 and f"Usage: {entry.name}" in output


@pytest.mark.parametrize("prog", TOOLS)
def test_each_tool_has_h_debug_version_and_completion(prog: str) -> None:
    result = CliRunner().invoke(TOOLS[prog], ["-h"], prog_name=prog)
    for option in ("--debug", "--version", "--install-completion", "--show-completion"):
        assert option in result.output, (prog, option)


def test_dataset_is_also_minus_d() -> None:
    missing = [e.name for e in COMMANDS for p in e.options if "--dataset" in p.opts and "-d" not in p.opts]
    assert missing == [], f"--dataset without -d: {missing}"


def test_choices_are_enumerations() -> None:
    plain = [f"{e.name} {o}" for e in COMMANDS for p in e.options for o in p.opts
             if o in CHOICE_OPTIONS and option_enum(p) is None]
    assert plain == [], f"choice options that are free text (use clikit.choices): {plain}"


def test_a_bad_choice_exits_2_naming_the_choices() -> None:
    for entry in COMMANDS:
        for p in entry.options:
            enum = option_enum(p)
            if enum is None or p.required:
                continue
            code, output = _invoke(entry, p.opts[0], "no-such-choice")  # given values are checked first
            assert code == 2, (entry.name, p.opts[0], output)
            assert "'no-such-choice' is not one of " + ", ".join(repr(m.value) for m in enum) in output


def test_a_run_to_read_is_model_and_where_to_write_is_out() -> None:
    readers_with_out = [e.name for e in COMMANDS if e.name.startswith("gonogo-train") and e.name not in RUN_WRITERS
                        and e.name != "gonogo-train export" and any("--out" in p.opts for p in e.options)]
    assert readers_with_out == [], f"commands that read a run but spell it --out: {readers_with_out}"
    assert any("--model" in p.opts for e in COMMANDS if e.name == "gonogo-train evaluate" for p in e.options)


def test_every_command_has_help_text() -> None:
    empty = [e.name for e in COMMANDS if not e.help]
    assert empty == [], f"commands without help: {empty}"
    undocumented = [f"{e.name} {p.opts[0]}" for e in COMMANDS for p in e.options if not (p.help or "").strip()
                    and p.opts[0] not in ("--help",)]
    assert undocumented == [], f"options without help: {undocumented}"
