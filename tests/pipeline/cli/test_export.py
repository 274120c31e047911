# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""`gonogo-data export` wiring: one format end to end, counts on stdout, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from pipeline.cli import app
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template  # noqa: F401


def test_export_command_writes_and_reports_counts(labelled_template: Labelled, tmp_path: Path) -> None:
    out = tmp_path / "ls"
    result = CliRunner().invoke(app, ["export", "--dataset", str(labelled_template.ds.layout.root), "--format",
                                      "labelstudio", "--out", str(out), "--split", "test"])
    assert result.exit_code == 0, result.output
    assert f"labelstudio: 12 frames to {out}" in result.stdout
    assert "left out:" in result.stdout and "frames of other splits" in result.stdout
    marker = json.loads((out / "gonogo_export.json").read_text())
    assert marker["format"] == "labelstudio" and marker["frames"] == 12


def test_export_command_errors_are_one_line(labelled_template: Labelled, tmp_path: Path) -> None:
    root = str(labelled_template.ds.layout.root)
    result = CliRunner().invoke(app, ["export", "--dataset", root, "--format", "coco", "--out", str(tmp_path / "x")])
    assert result.exit_code == 2  # a usage error: one line, with the list of formats
    assert result.stderr == ("error: gonogo-data export: invalid value for '--format' / '-f': 'coco' is not one of "
                             "'hf', 'imagefolder', 'labelstudio', 'cvat', 'mcap'; see gonogo-data export -h\n")
    result = CliRunner().invoke(app, ["export", "--dataset", root, "--format", "imagefolder", "--out",
                                      str(tmp_path / "x"), "--include", "all"])
    assert result.exit_code == 1 and result.stderr.startswith("error: --include all: imagefolder has a folder")


def test_export_json_reports_what_was_written(labelled_template: Labelled, tmp_path: Path) -> None:
    out = tmp_path / "ls"
    result = CliRunner().invoke(app, ["export", "-d", str(labelled_template.ds.layout.root), "--format",
                                      "labelstudio", "--out", str(out), "--split", "test", "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["format"] == "labelstudio" and doc["frames"] == 12 and doc["out"] == str(out)
