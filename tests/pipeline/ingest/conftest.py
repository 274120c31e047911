"""Shared helpers for the ingest tests: run the real CLI, read the dataset back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from click.testing import Result
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.dataset.manifest import read_frames, read_recordings
from schemas.layout import DatasetLayout

REAL = Path(__file__).resolve().parents[4] / "shared" / "fixtures" / "real"


def run_ingest(*args: object) -> Result:
    """``gonogo-data ingest ARGS`` through typer's CliRunner (stdout and stderr kept apart)."""
    return CliRunner(env={"COLUMNS": "200"}).invoke(app, ["ingest", *(str(a) for a in args)])


def frames_of(dataset: Path, flipped: bool | None = False) -> list[dict[str, Any]]:
    rows = read_frames(DatasetLayout(dataset)).to_pylist()
    if flipped is not None:
        rows = [r for r in rows if r["flipped"] == flipped]
    return sorted(rows, key=lambda r: (r["recording_id"], r["stamp_ns"], r["flipped"]))


def recordings_of(dataset: Path) -> list[dict[str, Any]]:
    return read_recordings(DatasetLayout(dataset)).to_pylist()


def image_of(dataset: Path, row: dict[str, Any]) -> np.ndarray:
    img = cv2.imread(str(dataset / row["image_path"]), cv2.IMREAD_COLOR)
    assert img is not None, row["image_path"]
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))


@pytest.fixture
def real() -> Path:
    if not REAL.exists():
        pytest.skip("shared real fixtures absent")
    return REAL
