"""`gonogo-data split`, `sets`, `status` and `labels import|export`: thin wrappers over the library."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.text import Text

from clikit import choices, handle_errors, split_list
from clikit.jsonout import echo_json
from schemas.safe_text import terminal_safe

if TYPE_CHECKING:
    Order = str
    Split = str
else:  # the values of pipeline.curation.ranking.ORDERS (anomaly, model: pointed to gonogo-train rank) and SPLITS
    Order = choices("Order", ("random", "anomaly", "model"))
    Split = choices("Split", ("train", "val", "test"))

DatasetOpt = Annotated[Path, typer.Option("--dataset", "-d", help="Dataset directory.")]

labels_app = typer.Typer(help="Import and export hand labels (labels.sqlite).", no_args_is_help=True)


def _out() -> Console:
    console = Console(soft_wrap=True)
    if not console.is_terminal:  # piped or captured: do not squeeze the tables into 80 columns
        console = Console(soft_wrap=True, width=max(console.width, 140))
    return console


def _print(text: str) -> None:
    """A report's text as it is: names from data show their control characters as escapes, no Rich markup."""
    _out().print(Text(terminal_safe(text, lines=True)))


def _warn(lines: list[str]) -> None:
    for line in lines:
        typer.echo(f"warning: {terminal_safe(line)}", err=True)


@handle_errors
def split_cmd(
    dataset: DatasetOpt,
    test_buildings: Annotated[list[str], typer.Option("--test-buildings", help="Buildings held out for test "
                                                      "(A,B or repeated).")],
    val_buildings: Annotated[list[str] | None, typer.Option(
        "--val-buildings", help="Buildings held out for validation (A,B or repeated): a `val` split with its own "
        "queues and sets, for choosing settings without the test buildings.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the positive sample, the candidate queue and the calibration "
                                      "recordings.")] = 0,
    positives: Annotated[int, typer.Option(help="Target number of auto-positive frames per split.")] = 400,
    negatives: Annotated[int, typer.Option(help="Target number of hand NO GO frames per split.")] = 400,
    calibration: Annotated[bool | None, typer.Option(
        "--calibration/--no-calibration", help="Set aside a calibration part of every validation and test building "
        "(whole recordings, one in four, where it has two or more; else the first 25% of each), which no queue or "
        "set draws from. Default: on with --val-buildings, off without.", show_default=False)] = None,
    calibration_recordings: Annotated[int | None, typer.Option(
        "--calibration-recordings", min=1, help="Whole recordings a held-out building with several gives to its "
        "calibration part, all but one at most (default: one in four, at least one). More recordings cover more of "
        "the building's GO views for the label-free cut.", show_default=False)] = None,
    calibration_guard_s: Annotated[float, typer.Option(
        "--calibration-guard-s", help="Seconds of frames dropped either side of a calibration boundary inside a "
        "recording (at least 30).")] = 30.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as one JSON object.")] = False,
) -> None:
    """Split frames into train/val/test by building and draw the positive sample and the NO GO candidate queue.

    \b
    Example: gonogo-data split --dataset DIR --test-buildings hall --val-buildings lab --seed 0
    """
    from pipeline.curation.split import make_split
    from pipeline.dataset.directory import open_dataset

    report = make_split(open_dataset(dataset, write=True), split_list(test_buildings),
                        val_buildings=split_list(val_buildings), seed=seed, positives=positives, negatives=negatives,
                        calibration=calibration, guard_s=calibration_guard_s,
                        calibration_recordings=calibration_recordings)
    _warn(list(report.warnings))
    echo_json(report) if as_json else _print(report.render())


@handle_errors
def sets_cmd(
    dataset: DatasetOpt,
    annotator: Annotated[str | None, typer.Option(help="Use this annotator's labels (default: the first to "
                                                  "label each split).")] = None,
    order: Annotated[Order | None, typer.Option(
        "--order", help="random: put the train NO GO candidates back in the seeded order. Ranking by a model is "
        "`gonogo-train rank --model RUN --dataset DIR`. Default: keep the current order.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as one JSON object.")] = False,
) -> None:
    """Materialise sets/<split>/labeled.parquet (train, val, test) and sets/train/gan_pool.parquet; optionally put
    the train NO GO candidates back in their seeded order first.

    \b
    Example: gonogo-data sets --dataset DIR
    Example: gonogo-data sets --dataset DIR --order random
    """
    from pipeline.curation.ranking import restore_seeded_order
    from pipeline.curation.sets import materialise_sets
    from pipeline.dataset.directory import open_dataset

    if order is not None and order != "random":
        raise typer.BadParameter(f"{order!r}: gonogo-data sets keeps the orders that need no model (random); rank "
                                 "by a model with `gonogo-train rank --model RUN --dataset DIR --order "
                                 f"{order}`", param_hint="--order")
    layout = open_dataset(dataset, write=True)
    ranking = restore_seeded_order(layout) if order is not None else None
    if ranking is not None and not as_json:
        _print(ranking.render())
    report = materialise_sets(layout, annotator=annotator)
    _warn(list(report.warnings))
    if as_json:
        echo_json({"ranking": ranking, "sets": report})
    else:
        _print(report.render())


@handle_errors
def status_cmd(
    dataset: DatasetOpt,
    as_json: Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")] = False,
) -> None:
    """Frames, auto-positives, labels, queues and agreement per building and per split.

    \b
    Example: gonogo-data status --dataset DIR --json
    """
    from pipeline.cli.status_view import render_status
    from pipeline.curation.status import dataset_status
    from pipeline.dataset.directory import open_dataset

    status = dataset_status(open_dataset(dataset))
    if as_json:
        typer.echo(json.dumps(status, indent=2, sort_keys=False))
    else:
        _out().print(render_status(status))


@handle_errors
def import_cmd(
    file: Annotated[Path, typer.Argument(help="Labels: a CSV or Parquet file (frame_id, or recording + stamp_ns; "
                                         "an imagefolder export's metadata.csv too), a Label Studio JSON export "
                                         "(.json) or a CVAT for images 1.1 export (.xml, or the .zip holding it).")],
    dataset: DatasetOpt,
    annotator: Annotated[str | None, typer.Option(help="Who gave these labels (default: the file's "
                                                  "`annotator` column).")] = None,
    queue: Annotated[Split | None, typer.Option(help="Label only this split's candidate queue, in order, until "
                                                "the NO GO target is met.")] = None,
    strict: Annotated[bool, typer.Option(help="Refuse the whole file when any row is unknown or bad.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as one JSON object.")] = False,
) -> None:
    """Import labels keyed by `frame_id`, or by `recording` + `stamp_ns` (nearest sampled frame).

    Labels: go; no_go (also nogo, no-go); unsure; retract. Numbers such as 0/1 are refused. Rows that match no
    frame or carry a bad label are reported by value; the rest are imported (`--strict`: nothing is).

    \b
    Example: gonogo-data labels import OUT/truth_labels.csv --dataset DIR --annotator sim --queue train
    """
    from pipeline.curation.ranking import import_queue_labels
    from pipeline.dataset.directory import open_dataset
    from pipeline.labels.io import import_labels

    layout = open_dataset(dataset, write=True)
    report = (import_labels(layout, file, annotator=annotator, strict=strict) if queue is None else
              import_queue_labels(layout, file, annotator=annotator, queue=queue, strict=strict))
    _warn([*report.problem_lines(), *report.warnings])
    echo_json(report) if as_json else _print(report.render())


@handle_errors
def export_cmd(
    dataset: DatasetOpt,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output file (.csv or .parquet).")],
    events: Annotated[bool, typer.Option("--events", help="Export every event, not just current labels.")] = False,
) -> None:
    """Export current labels (or the full event log) as CSV or Parquet.

    \b
    Example: gonogo-data labels export --dataset DIR --out labels.csv
    """
    from pipeline.dataset.directory import open_dataset
    from pipeline.labels.io import export_labels

    n = export_labels(open_dataset(dataset), out, events=events)
    typer.echo(f"wrote {n} {'events' if events else 'current labels'} to {out}")


def register(app: typer.Typer) -> None:
    """Add `split`, `sets`, `status` and the `labels` group to the `gonogo-data` app."""
    app.command("split")(split_cmd)
    app.command("sets")(sets_cmd)
    app.command("status")(status_cmd)
    labels_app.command("import")(import_cmd)
    labels_app.command("export")(export_cmd)
    app.add_typer(labels_app, name="labels")
