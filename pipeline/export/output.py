"""Writing an export: staged (never half-visible), deterministic, and replacing only an earlier export.

A folder export is built in a hidden temporary folder beside ``--out`` and put in place when complete (an atomic
exchange with an earlier export: :mod:`pipeline.export.staging`); a file export (``.zip``, ``.mcap``) is written to
a hidden temporary file and renamed. The temporaries of killed exports to the same ``--out`` are removed first.
An existing ``--out`` is replaced only when it is an earlier export (a folder with ``gonogo_export.json``, a zip
with this tool's comment, an MCAP written by this tool); anything else is refused, so a mistyped path never deletes
a user's files.

Same inputs give the same bytes: rows in a fixed order, no clock anywhere in the output, zip entries with pinned
times, permissions and order.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO

from pipeline import __version__
from pipeline.errors import ExportError
from pipeline.export.select import Algorithm1Params, LeftOut, Selection, SplitCounts
from pipeline.export.staging import prepare_out, replace_folder
from schemas.io import temp_path
from schemas.layout import ExportLayout

MARKER_VERSION = 1
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)  # the earliest time a zip entry can hold: pinned, so zips are reproducible
ZIP_COMMENT = b"gonogo-data export"


@dataclass(frozen=True)
class ExportReport:
    """What an export wrote."""

    format: str
    out: Path
    frames: int
    counts: tuple[SplitCounts, ...]
    left_out: LeftOut
    algorithm1: tuple[Algorithm1Params, ...] = ()
    files: int = 0  # files written (images included)
    bytes: int = 0  # size of the export
    warnings: tuple[str, ...] = field(default=())

    def render(self) -> str:
        """Human-readable summary with every count."""
        lines = [f"{self.format}: {self.frames} frames to {self.out} ({self.files} files, "
                 f"{self.bytes / 1e6:.1f} MB)"]
        for c in self.counts:
            lines.append(f"  {c.split:8s} {c.frames} frames: {c.go} go, {c.no_go} no_go, {c.no_class} without a "
                         f"class; labels from Algorithm 1 {c.algorithm1}, from a person {c.hand} "
                         f"(annotator {c.annotator or '-'})")
        left = self.left_out.lines()
        if left:
            lines.append("  left out: " + "; ".join(left))
        return "\n".join(lines)


def marker_doc(fmt: str, selection: Selection, extra: dict[str, object] | None = None) -> dict[str, object]:
    """The content of ``gonogo_export.json`` (no clock, no machine path: exports are reproducible)."""
    return {
        "marker_version": MARKER_VERSION, "tool": "gonogo-data", "tool_version": __version__, "format": fmt,
        "options": asdict(selection.options),
        "split_fingerprint": selection.split_info.fingerprint if selection.split_info else None,
        "frames": len(selection), "counts": [asdict(c) for c in selection.counts],
        "left_out": asdict(selection.left_out), **(extra or {}),
    }


def write_json(path: Path, obj: object) -> int:
    """Write JSON (sorted keys, indented); returns the bytes written."""
    data = (json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()
    return write_bytes(path, data)


def write_bytes(path: Path, data: bytes) -> int:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return len(data)


def folder_size(root: Path) -> tuple[int, int]:
    """(files, bytes) under ``root``."""
    files = size = 0
    for folder, _dirs, names in os.walk(root):
        for name in names:
            files += 1
            size += (Path(folder) / name).stat().st_size
    return files, size


def _check_replaceable(out: Path, ours: Callable[[Path], bool], what: str) -> None:
    if (out.exists() or out.is_symlink()) and not ours(out):
        raise ExportError(out, f"exists and is not an earlier {what}", "choose another --out, or move it away")


def is_export_folder(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink() and ExportLayout(path).marker.is_file()


def is_export_zip(path: Path) -> bool:
    if not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as zf:
            return zf.comment == ZIP_COMMENT
    except (zipfile.BadZipFile, OSError):
        return False


@contextlib.contextmanager
def staged_folder(out: Path) -> Iterator[Path]:
    """A hidden temporary folder that becomes ``out`` when the block ends without an error.

    Raises:
        ExportError: ``out`` exists and is not an earlier export.
    """
    prepare_out(out)
    _check_replaceable(out, is_export_folder, "gonogo-data export (no gonogo_export.json in it)")
    tmp = temp_path(out)
    tmp.mkdir()
    try:
        yield tmp
        os.sync()  # every file of the export on disk before the rename makes it visible
        replace_folder(tmp, out)  # the old export or the new one at `out`, whenever a kill comes
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def staged_file(out: Path, ours: Callable[[Path], bool], what: str) -> Iterator[IO[bytes]]:
    """A hidden temporary file, open for writing, that becomes ``out`` when the block ends without an error.

    Raises:
        ExportError: ``out`` exists and is not an earlier export (``ours`` says which are).
    """
    prepare_out(out)
    _check_replaceable(out, ours, what)
    tmp = temp_path(out)
    try:
        with open(tmp, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def zip_info(name: str, *, compress: bool) -> zipfile.ZipInfo:
    """A zip entry with pinned time, system and permissions (reproducible archives)."""
    info = zipfile.ZipInfo(name, date_time=ZIP_EPOCH)
    info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    info.create_system = 3  # unix, whatever the platform
    info.external_attr = 0o644 << 16
    return info
