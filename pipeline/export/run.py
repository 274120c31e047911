"""One entry point for every export format (what `gonogo-data export` calls)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import ExportError
from pipeline.export.output import ExportReport
from pipeline.export.select import ExportOptions, select_frames
from schemas.layout import DatasetLayout

FORMATS = ("hf", "imagefolder", "labelstudio", "cvat", "mcap")


@dataclass(frozen=True)
class FormatOptions:
    """Options of single formats."""

    license: str = "unknown"  # hf: the dataset card's licence (a Hub licence id)
    embed: bool = False  # labelstudio: images as data URLs inside tasks.json
    url_prefix: str | None = None  # labelstudio: prefix of the image references
    recording: str | None = None  # mcap: the recording


def export_dataset(layout: DatasetLayout, fmt: str, out: Path, options: ExportOptions,
                   extra: FormatOptions | None = None) -> ExportReport:
    """Export the dataset in format ``fmt`` to ``out`` (a folder, or a file for ``cvat`` and ``mcap``).

    Raises:
        ExportError: unknown format, options the format cannot take, or what the format's writer refuses.
    """
    extra = extra or FormatOptions()
    if fmt not in FORMATS:
        raise ExportError("--format", f"unknown format {fmt!r}", f"use one of {', '.join(FORMATS)}")
    if fmt == "mcap":
        if extra.recording is None:
            raise ExportError("--format mcap", "an MCAP export holds one recording", "pass --recording ID")
        if options.flipped or options.split != "all" or options.include != "auto":
            raise ExportError("--format mcap", "the MCAP holds every sampled frame of the recording, unflipped",
                              "leave out --split, --include and --flipped")
        from pipeline.export.foxglove import write_mcap

        return write_mcap(layout, extra.recording, out, annotator=options.annotator)
    if extra.recording is not None:
        raise ExportError("--recording", f"only --format mcap takes a recording (not {fmt})", "leave it out")
    if fmt == "cvat" and out.suffix.lower() != ".zip":
        raise ExportError(out, "the cvat export is a zip file", "give --out a name ending in .zip")
    if fmt == "imagefolder":
        from pipeline.export.imagefolder import check_options

        check_options(options)
    selection = select_frames(layout, options)
    if fmt == "hf":
        from pipeline.export.hf import write_hf

        return write_hf(selection, out, license_id=extra.license)
    if fmt == "imagefolder":
        from pipeline.export.imagefolder import write_imagefolder

        return write_imagefolder(selection, out)
    if fmt == "labelstudio":
        from pipeline.export.labelstudio import DEFAULT_URL_PREFIX, write_labelstudio

        return write_labelstudio(selection, out, embed=extra.embed,
                                 url_prefix=DEFAULT_URL_PREFIX if extra.url_prefix is None else extra.url_prefix)
    from pipeline.export.cvat import write_cvat

    return write_cvat(selection, out)
