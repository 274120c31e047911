"""``--format cvat``: a "CVAT for images 1.1" zip: ``annotations.xml`` with tag annotations, and ``images/``.

Why this format and not CVAT's ImageNet (class-folder) zip: a GO / NO GO label is a whole-image *tag*, and CVAT's
own XML is the one format that carries tags both ways with what we need. It holds every frame, labelled or not (an
ImageNet zip has no place for a frame still to be labelled); a tag records its ``source`` (``auto`` for a
pre-annotation, ``manual`` for a person's), so Algorithm 1's labels go in as pre-annotations that a person corrects
and a later import can tell apart; and CVAT exports the same XML, with the image names we gave, so labels come back
to their frames with no extra file. The zip's layout is the one CVAT itself writes for this format::

    annotations.xml         version 1.1; meta/task/labels go, no_go, unsure (type tag); one <image> per frame
    images/<name>.png       the frames, in the lexical order of their names (CVAT's image ids)

Create a CVAT task from the images (or import the zip as a dataset in "CVAT 1.1" format), label, and export the
annotations in "CVAT for images 1.1": ``gonogo-data labels import`` reads that ``.xml`` or ``.zip``. A frame with a
current hand label gets no pre-annotation (the hand label stays in ``labels.sqlite``); an auto-positive frame without
one gets ``<tag label="go" source="auto">``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import IO
from xml.sax.saxutils import escape, quoteattr

from pipeline import __version__
from pipeline.export.output import ZIP_COMMENT, ExportReport, is_export_zip, staged_file, zip_info
from pipeline.export.select import ALGORITHM1, Selection
from schemas.layout import ExportLayout
from schemas.progress import report_progress

LABELS = (("go", "#2ca02c"), ("no_go", "#d62728"), ("unsure", "#7f7f7f"))
TASK_NAME = "gonogo-data GO / NO GO"
CVAT_VERSION = "1.1"


def _meta(size: int) -> str:
    labels = "".join(f"        <label>\n          <name>{name}</name>\n          <color>{color}</color>\n"
                     "          <type>tag</type>\n          <attributes>\n          </attributes>\n        </label>\n"
                     for name, color in LABELS)
    return ("  <meta>\n    <task>\n"
            f"      <name>{escape(TASK_NAME)}</name>\n      <size>{size}</size>\n      <mode>annotation</mode>\n"
            "      <overlap>0</overlap>\n      <bugtracker></bugtracker>\n      <flipped>False</flipped>\n"
            f"      <labels>\n{labels}      </labels>\n    </task>\n"
            f"    <dumped>{escape('gonogo-data ' + __version__)}</dumped>\n  </meta>\n")


def _write_annotations(sel: Selection, fh: IO[bytes]) -> None:
    fh.write(f'<?xml version="1.0" encoding="utf-8"?>\n<annotations>\n  <version>{CVAT_VERSION}</version>\n'
             .encode())
    fh.write(_meta(len(sel)).encode())
    for index, f in enumerate(sel.frames(sort_by_name=True)):
        size = f.image_size
        head = f'  <image id="{index}" name={quoteattr(f.name + ".png")} width="{size}" height="{size}">'
        if f.label_source == ALGORITHM1:
            fh.write(f'{head}\n    <tag label="go" source="auto">\n    </tag>\n  </image>\n'.encode())
        else:
            fh.write(f"{head}\n  </image>\n".encode())
    fh.write(b"</annotations>\n")


def write_cvat(sel: Selection, out: Path) -> ExportReport:
    """Write the ``cvat`` export of ``sel`` to the zip file ``out`` (see the module docstring).

    Raises:
        ExportError: ``out`` exists and is not an earlier export, or an image is missing.
    """
    with staged_file(out, is_export_zip, "gonogo-data cvat export") as raw, report_progress() as prog:
        bar = prog.add_task("export cvat", total=len(sel), info="")
        with zipfile.ZipFile(raw, "w", allowZip64=True) as zf:
            zf.comment = ZIP_COMMENT
            with zf.open(zip_info(ExportLayout.CVAT_ANNOTATIONS, compress=True), "w", force_zip64=True) as fh:
                _write_annotations(sel, fh)
            for f in sel.frames(sort_by_name=True):
                zf.writestr(zip_info(ExportLayout.cvat_image_entry(f.name), compress=False), sel.image_bytes(f))
                prog.advance(bar)
        size = raw.tell()
    return ExportReport("cvat", out, len(sel), sel.counts, sel.left_out, sel.algorithm1, len(sel) + 1, size)
