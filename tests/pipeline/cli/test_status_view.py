"""`gonogo-data status`'s tables: drawn by the command line from the library's status dictionary."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

from rich.console import Console

import pipeline.curation.status as status_module
from pipeline.cli.status_view import render_status
from pipeline.curation.split import make_split
from pipeline.curation.status import dataset_status
from tests.factories import make_dataset


def _text(status: dict[str, object]) -> str:
    console = Console(width=200, record=True)
    console.print(render_status(status))
    return console.export_text()


def test_the_library_status_module_returns_data_and_draws_nothing() -> None:
    tree = ast.parse(inspect.getsource(status_module))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(m == "rich" or m.startswith("rich.") for m in imported)
    assert not hasattr(status_module, "render_status")


def test_render_status_shows_a_building_name_as_written_not_as_markup(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("[red]lab", "beta"), frames_per_recording=40)
    make_split(ds.layout, ["beta"], positives=5, negatives=3)
    text = _text(dataset_status(ds.layout))
    assert "[red]lab" in text and "split " in text and "0/3" in text
