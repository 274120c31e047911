"""Folder names reach the terminal: an escape sequence in one never reaches it raw, a building name with control
characters is refused at ingest (nothing stored), and Rich markup in a name prints as written."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from pipeline.cli import app
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import recordings_of, run_ingest

RETITLE = "hall\x1b]0;pwned\x07"  # ESC ] 0 ; title BEL: a terminal would take its title from this folder name


def test_a_building_folder_with_control_characters_is_refused_and_never_printed_raw(tmp_path: Path) -> None:
    log = write_log(tmp_path / "logs" / RETITLE / "a.mcap", "mcap", n_frames=30, width=160, height=120).path
    ds = tmp_path / "ds"
    res = run_ingest(log, "--dataset", ds)
    assert res.exit_code == 1
    assert "\x1b" not in res.output and "\x07" not in res.output
    assert "building name 'hall\\x1b]0;pwned\\x07' holds control or non-printable character(s) U+0007, U+001B " \
           "(its folder's name); pass --building NAME with a printable name or rename the folder" in res.stderr
    assert not (ds / "recordings.parquet").exists() or recordings_of(ds) == []
    named = run_ingest(log, "--dataset", ds, "--building", "hall")  # a printable name given: ingested
    assert named.exit_code == 0, named.output
    assert "\x1b" not in named.output and "hall\\x1b]0;pwned\\x07/a.mcap" in named.stdout  # the path, escaped
    assert [r["building"] for r in recordings_of(ds)] == ["hall"]
    bad = run_ingest(log, "--dataset", ds, "--building", "x\x1b[2J")
    assert bad.exit_code == 1 and "\x1b" not in bad.output and "building name 'x\\x1b[2J'" in bad.stderr


def test_rich_markup_in_a_building_name_prints_as_written_in_split_and_status(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    for b, building in enumerate(("lab[p]", "hall[bold]")):
        for k in range(2):  # distinct content: one log cannot be in two buildings
            write_log(logs / building / f"r{k}.mcap", "mcap", n_frames=45 + 2 * b + k, width=160, height=120,
                      speed_profile=lambda t: 0.5)
    ds = tmp_path / "ds"
    assert run_ingest(logs, "--dataset", ds).exit_code == 0
    runner = CliRunner(env={"COLUMNS": "200"})
    res = runner.invoke(app, ["split", "--dataset", str(ds), "--test-buildings", "lab[p]", "--positives", "3",
                              "--negatives", "3"])
    assert res.exit_code == 0, res.output
    assert "test  lab[p]:" in res.stdout and "train hall[bold]:" in res.stdout
    status = runner.invoke(app, ["status", "--dataset", str(ds)])
    assert status.exit_code == 0 and "lab[p]" in status.stdout and "hall[bold]" in status.stdout
