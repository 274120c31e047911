# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""Replacing an earlier export: a real export process, SIGKILLed at each step of the replace, leaves the old or
the new export at ``--out``; the next export removes what the killed one left and, where the system could not
exchange the two folders atomically, first puts the old export back. ``--out`` below a file is a one-line error."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.dataset.manifest import read_recordings
from pipeline.errors import ExportError
from pipeline.export.run import export_dataset
from pipeline.export.select import ExportOptions
from pipeline.export.staging import OLD_MARK, prepare_out
from tests.pipeline.export.fixtures import Labelled, labelled_template, tree_bytes  # noqa: F401

REPO = Path(__file__).resolve().parents[3]

# An export to argv[2] that SIGKILLs itself at one step of putting the finished export in place (argv[4]):
# `sync` before the swap, `replace1` / `replace2` at the first / second os.replace, `rmtree` when the old one
# is deleted; argv[5] `fallback` runs the replace as on a system without an atomic exchange.
_CHILD = """
import os, shutil, signal, sys
from pathlib import Path
import pipeline.export.staging as staging
from pipeline.export.run import export_dataset
from pipeline.export.select import ExportOptions
from schemas.layout import DatasetLayout

ds, out, include, hook, mode = sys.argv[1:6]
die = lambda *a, **k: os.kill(os.getpid(), signal.SIGKILL)
if mode == "fallback":
    staging.exchange = lambda a, b: False
if hook == "sync":
    os.sync = die
elif hook == "rmtree":
    real_rmtree = shutil.rmtree
    ours = lambda p: Path(p).name.startswith("." + Path(out).name)
    shutil.rmtree = lambda p, *a, **k: die() if ours(p) else real_rmtree(p, *a, **k)
else:
    real_replace, calls = os.replace, []
    def replace(src, dst):
        calls.append(1)
        if len(calls) == int(hook[-1]):
            die()
        real_replace(src, dst)
    os.replace = replace
export_dataset(DatasetLayout(Path(ds)), "labelstudio", Path(out), ExportOptions(include=include))
"""


def _killed_export(ds: Path, out: Path, include: str, hook: str, mode: str) -> int:
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(ds), str(out), include, hook, mode], cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, check=False, capture_output=True)
    assert proc.returncode in (0, -9), proc.stderr.decode()[-2000:]
    return proc.returncode


def _hidden(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}"))


@pytest.fixture(scope="module")
def references(labelled_template: Labelled, tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    root = tmp_path_factory.mktemp("refs")
    layout = labelled_template.ds.layout
    export_dataset(layout, "labelstudio", root / "old", ExportOptions(include="all"))
    export_dataset(layout, "labelstudio", root / "new", ExportOptions(include="auto"))
    old, new = tree_bytes(root / "old"), tree_bytes(root / "new")
    assert old != new
    return old, new


@pytest.mark.parametrize("hook", ["sync", "replace1", "replace2", "rmtree"])
def test_a_kill_at_any_step_of_the_replace_leaves_the_old_or_the_new_export(
        labelled_template: Labelled, references: tuple[dict, dict], tmp_path: Path, hook: str) -> None:
    old, new = references
    layout = labelled_template.ds.layout
    out = tmp_path / "ls"
    export_dataset(layout, "labelstudio", out, ExportOptions(include="all"))
    _killed_export(layout.root, out, "auto", hook, "exchange")
    assert out.is_dir(), f"a kill at {hook} left no export at --out"
    assert tree_bytes(out) in (old, new)
    export_dataset(layout, "labelstudio", out, ExportOptions(include="auto"))  # the re-run puts it right
    assert tree_bytes(out) == new
    assert _hidden(out) == []  # the killed export's temporaries are gone


def test_without_an_atomic_exchange_the_next_export_puts_the_old_one_back(
        labelled_template: Labelled, references: tuple[dict, dict], tmp_path: Path) -> None:
    old, _ = references
    layout = labelled_template.ds.layout
    out = tmp_path / "ls"
    export_dataset(layout, "labelstudio", out, ExportOptions(include="all"))
    assert _killed_export(layout.root, out, "auto", "replace2", "fallback") == -9
    assert not out.exists()  # the one moment without an export, on such a system
    aside = _hidden(out)
    assert any(OLD_MARK in name for name in aside), aside
    removed = prepare_out(out)  # what any export to --out does first
    assert tree_bytes(out) == old and _hidden(out) == [] and len(removed) == 1  # the staged new one swept


def test_out_below_a_regular_file_or_over_a_short_foreign_mcap_is_a_one_line_error(
        labelled_template: Labelled, tmp_path: Path) -> None:
    layout = labelled_template.ds.layout
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ExportError, match=r"file/sub/ls: its folder .* cannot be made .*; choose an --out inside"):
        export_dataset(layout, "labelstudio", blocker / "sub" / "ls", ExportOptions())
    runner = CliRunner()
    short = tmp_path / "short.mcap"
    short.write_bytes(b"\x89MCA")
    rid = str(read_recordings(layout).column("recording_id")[0])
    for out in (blocker / "x.mcap", short):
        result = runner.invoke(app, ["export", "--dataset", str(layout.root), "--format", "mcap", "--recording", rid,
                                     "--out", str(out)])
        assert result.exit_code == 1, result.output
        assert result.stderr.startswith("error: ") and "Traceback" not in result.output
    assert short.read_bytes() == b"\x89MCA" and blocker.read_text() == "x"
