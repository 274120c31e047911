"""`gonogo-data export`: the dataset in the formats other tools read (a thin wrapper over pipeline.export)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, handle_errors
from clikit.jsonout import echo_json

if TYPE_CHECKING:
    ExportFormat = str
    ExportSplit = str
    Include = str
else:  # the values of pipeline.export.run.FORMATS, schemas.tables.SPLITS + all, pipeline.export.select.INCLUDE_CHOICES
    ExportFormat = choices("ExportFormat", ("hf", "imagefolder", "labelstudio", "cvat", "mcap"))
    ExportSplit = choices("ExportSplit", ("train", "val", "test", "all"))
    Include = choices("Include", ("auto", "labeled", "all"))


@handle_errors
def export_cmd(
    dataset: Annotated[Path, typer.Option("--dataset", "-d", help="Dataset directory.")],
    fmt: Annotated[ExportFormat, typer.Option("--format", "-f", help="hf (Hugging Face datasets folder), imagefolder "
                                     "(split/class/*.png), labelstudio (tasks + config), cvat (CVAT for images "
                                     "1.1 zip), mcap (one recording for Foxglove).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (a .zip for cvat, a .mcap for mcap). An "
                                      "existing one is replaced only if it is an earlier export.")],
    split: Annotated[ExportSplit, typer.Option(help="Which split's frames.")] = "all",
    include: Annotated[Include, typer.Option(help="auto: frames labelled by Algorithm 1 or a person (a hand label "
                                         "wins); labeled: hand-labelled frames only; all: every frame (no class: "
                                         "-1).")] = "auto",
    flipped: Annotated[bool, typer.Option("--flipped", help="Also export the flipped twins (an augmentation).")
                       ] = False,
    annotator: Annotated[str | None, typer.Option(help="Whose hand labels (default: each split's primary "
                                                  "annotator).")] = None,
    license_id: Annotated[str, typer.Option("--license", help="hf: licence id for the dataset card (e.g. "
                                            "cc-by-4.0).")] = "unknown",
    embed: Annotated[bool, typer.Option("--embed", help="labelstudio: images inside tasks.json as data URLs.")
                     ] = False,
    image_url_prefix: Annotated[str | None, typer.Option(help="labelstudio: prefix of the image references "
                                                         "(default: Label Studio local files, "
                                                         "/data/local-files/?d=).")] = None,
    recording: Annotated[str | None, typer.Option(help="mcap: the recording (recording_id or source name).")
                         ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as one JSON object.")] = False,
) -> None:
    """Export the dataset for other tools: Hugging Face, ImageFolder, Label Studio, CVAT, Foxglove (MCAP).

    \b
    Examples:
      gonogo-data export --dataset DIR --format hf --out hf/ --license cc-by-4.0
      gonogo-data export --dataset DIR --format imagefolder --out folders/ --split train
      gonogo-data export --dataset DIR --format labelstudio --out ls/ --include all
      gonogo-data export --dataset DIR --format cvat --out cvat.zip --include all
      gonogo-data export --dataset DIR --format mcap --recording ID --out rec.mcap
    """
    from pipeline.dataset.directory import open_dataset
    from pipeline.export.run import FormatOptions, export_dataset
    from pipeline.export.select import ExportOptions

    report = export_dataset(open_dataset(dataset), fmt, out,
                            ExportOptions(split=split, include=include, flipped=flipped, annotator=annotator),
                            FormatOptions(license=license_id, embed=embed, url_prefix=image_url_prefix,
                                          recording=recording))
    for line in report.warnings:
        typer.echo(f"warning: {line}", err=True)
    echo_json(report) if as_json else typer.echo(report.render())


def register(app: typer.Typer) -> None:
    """Add `export` to the `gonogo-data` app."""
    app.command("export")(export_cmd)
