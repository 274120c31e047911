"""``--format imagefolder``: ``OUT/<split>/<class>/<name>.png`` (torchvision ``ImageFolder``, Keras, HF imagefolder).

Class folders are ``go`` and ``no_go``; names are :func:`~pipeline.labels.keys.export_name` (frame ids hold ``:``,
which some file systems refuse). Each split folder has a ``metadata.csv`` (table ``imagefolder_metadata``) whose
``file_name`` column is what Hugging Face's ``imagefolder`` loader joins on, and whose ``frame_id``,
``recording_id`` and ``stamp_ns`` bring a label edited there back with ``gonogo-data labels import`` (by the
nearest frame in time after a re-ingest). A frame without a class has no folder to go to: ``--include all`` is
refused here.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pipeline.errors import ExportError
from pipeline.export.output import ExportReport, folder_size, marker_doc, staged_folder, write_bytes, write_json
from pipeline.export.select import ExportOptions, Selection
from schemas.layout import ExportLayout
from schemas.progress import report_progress
from schemas.tables import IMAGEFOLDER_METADATA


def check_options(options: ExportOptions) -> None:
    """Refuse the options a class-folder layout cannot hold.

    Raises:
        ExportError: ``--include all`` (frames without a class).
    """
    if options.include == "all":
        raise ExportError("--include all", "imagefolder has a folder per class and none for frames without a class",
                          "use --include auto or labeled (or --format hf / labelstudio / cvat for unlabelled frames)")


def write_imagefolder(sel: Selection, out: Path) -> ExportReport:
    """Write the ``imagefolder`` export of ``sel`` to the folder ``out`` (see the module docstring).

    Raises:
        ExportError: ``--include all``, ``out`` exists and is not an earlier export, or an image is missing.
    """
    check_options(sel.options)
    with staged_folder(out) as tmp, report_progress() as prog:
        task = prog.add_task("export imagefolder", total=len(sel), info="")
        lay = ExportLayout(tmp)
        for split in sel.splits:
            meta = lay.imagefolder_metadata(split)
            meta.parent.mkdir(parents=True, exist_ok=True)
            with meta.open("w", newline="", encoding="utf-8") as fh:
                _write_split(sel, lay, split, csv.writer(fh, lineterminator="\n"), lambda: prog.advance(task))
        write_json(lay.marker, marker_doc("imagefolder", sel))
        files, size = folder_size(tmp)
    return ExportReport("imagefolder", out, len(sel), sel.counts, sel.left_out, sel.algorithm1, files, size)


def _write_split(sel: Selection, lay: ExportLayout, split: str, writer: Any, advance: Callable[[], None]) -> None:
    writer.writerow(IMAGEFOLDER_METADATA.names)
    for f in sel.frames(split):
        assert f.label is not None and f.label_source is not None
        rel = lay.imagefolder_relpath(f.label, f.name)
        write_bytes(lay.imagefolder_split(split) / rel, sel.image_bytes(f))
        row = {"file_name": rel, "frame_id": f.frame_id, "recording_id": f.recording_id,
               "recording": f.recording, "building": f.building, "split": f.split, "stamp_ns": f.stamp_ns,
               "label": f.label, "label_source": f.label_source, "annotator": f.annotator or f.label_source}
        writer.writerow([row[n] for n in IMAGEFOLDER_METADATA.names])
        advance()
