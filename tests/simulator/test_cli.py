"""`gonogo-data simulate` through the real CLI app."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from pipeline.cli import app
from schemas.layout import SimLayout

runner = CliRunner()


def test_cli_simulate_writes_logs_and_prints_per_building_counts(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    result = runner.invoke(app, ["simulate", str(out), "--format", "mcap", "--buildings", "1", "--minutes", "0.05",
                                 "--seed", "4", "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "building_a" in result.stdout and "auto+" in result.stdout
    lay = SimLayout(out)
    assert lay.recording("building_a", "rec_000", ".mcap").is_file()
    assert lay.truth_labels_csv.is_file() and lay.world_json.is_file()


def test_cli_simulate_bad_format_is_one_error_line(tmp_path: Path) -> None:
    result = runner.invoke(app, ["simulate", str(tmp_path / "x"), "--format", "rosbag3"])
    assert result.exit_code == 2  # a usage error, listing the formats
    assert result.stderr.strip().splitlines() == [
        "error: gonogo-data simulate: invalid value for '--format': 'rosbag3' is not one of 'rosbag1', "
        "'rosbag2-sqlite3', 'rosbag2-mcap', 'mcap', 'video'; see gonogo-data simulate -h"
    ]
    assert not (tmp_path / "x").exists()


def test_cli_simulate_refuses_non_empty_output(tmp_path: Path) -> None:
    (tmp_path / "keep.txt").write_text("x")
    result = runner.invoke(app, ["simulate", str(tmp_path), "--buildings", "1", "--minutes", "0.05"])
    assert result.exit_code == 1
    assert "exists and is not an empty folder" in result.stderr


def test_cli_simulate_has_help() -> None:
    result = runner.invoke(app, ["simulate", "--help"])
    assert result.exit_code == 0 and "--format" in result.stdout and "Example" in result.stdout
