"""`gonogo-train`: train and evaluate GONet on a dataset's materialised sets.

    gonogo-train all --dataset DIR --out RUN_DIR [--profile cpu|paper] [--set gan.steps=50 ...]
    gonogo-train gan|invgen|fc --dataset DIR --out RUN_DIR
    gonogo-train evaluate --model RUN_DIR
    gonogo-train sweep --dataset DIR --out RUN_DIR --seeds 0,1,2 [--profile cpu] [--set ...]

Each command parses its options, calls one library function and prints a summary.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from clikit import add_global_options, choices, handle_errors, split_list
from clikit.jsonout import echo_json
from schemas.layout import RunLayout
from training.config import PROFILES, apply_overrides, resolve_config
from training.errors import RunError
from training.run import RunContext, open_run, read_run_info

app = typer.Typer(help="Train and evaluate GONet (DCGAN, Gen^-1, FC layer) on a dataset's sets.",
                  no_args_is_help=True, add_completion=False)
out_console = Console()

DatasetOpt = Annotated[Path | None, typer.Option("--dataset", "-d", help="Dataset directory DIR (with `sets/`); "
                                                 "default: the one the run was made on.")]
OutOpt = Annotated[Path, typer.Option("--out", help="Run directory RUN_DIR.")]
if TYPE_CHECKING:
    Profile = str
else:
    Profile = choices("Profile", PROFILES)
ProfileOpt = Annotated[Profile, typer.Option("--profile", help="cpu (2 cores, fixed steps), paper (Tables I-III, "
                                             "128x128, batch 100; for a GPU) or smoke (a set-up check in under 2 "
                                             "minutes whose figures mean nothing).")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Config override section.key=value, e.g. "
                                                  "gan.steps=200, fc.subsets=R,RDF or calibration=none "
                                                  "(repeatable).")]
def _hub_id(value: str | None) -> str | None:
    from training.card import check_hub_dataset_id

    try:
        return None if value is None else check_hub_dataset_id(value)
    except ValueError as err:
        raise typer.BadParameter(str(err)) from err


HubIdOpt = Annotated[str | None, typer.Option("--hub-dataset-id", callback=_hub_id, metavar="OWNER/NAME",
                                              help="The dataset's Hugging Face id, named in the model cards (kept in "
                                              "the run's config.json); default: the run's earlier one, else the "
                                              "dataset's folder name, which the cards say is not a Hub id.")]
RestartOpt = Annotated[bool, typer.Option("--restart", help="Ignore existing checkpoints of this stage and "
                                          "train from scratch.")]


add_global_options(app, "Train and evaluate GONet.", name="gonogo-train")


def _context(dataset: Path | None, out: Path, profile: str, sets: list[str] | None, restart: bool,
             hub_dataset_id: str | None = None) -> RunContext:
    config = resolve_config(profile, sets)
    if dataset is None:
        if not RunLayout(out).config_json.exists():
            raise RunError(out, "no dataset given and no run there yet", "pass --dataset DIR")
        dataset = Path(read_run_info(RunLayout(out))["data"]["path"])
    return open_run(dataset, out, config, restart=restart, hub_dataset_id=hub_dataset_id)


def _print_val(rows: list[dict[str, Any]]) -> None:
    val_rows = [r for r in rows if isinstance(r.get("val"), dict)]
    if not val_rows:
        return
    buildings = ", ".join(val_rows[0]["val"].get("buildings", []))
    table = Table(title=f"Validation split ({buildings}): choose settings on these, not on the test split")
    for col in ("variant", "calibration", "accuracy", "recall_go", "recall_no_go", "auroc"):
        table.add_column(col, justify="left" if col in ("variant", "calibration") else "right")
    for r in val_rows:
        v = r["val"]
        cells = [str(r["variant"]), str(r.get("calibration", {}).get("mode", "none"))]
        cells += ["n/a" if v.get(c) is None else f"{v[c]:.3f}" for c in ("accuracy", "recall_go", "recall_no_go",
                                                                          "auroc")]
        table.add_row(*cells)
    out_console.print(table)


def _print_rows(rows: list[dict[str, Any]]) -> None:
    _print_val(rows)
    table = Table(title="Test split (GO is the positive class)")
    for col in ("variant", "accuracy", "precision", "recall", "f1", "recall_no_go", "auroc", "hz_batch1",
                "hz_batched", "peak_mem_mb"):
        table.add_column(col, justify="left" if col == "variant" else "right")
    for r in rows:
        cells = [str(r["variant"])]
        for col in ("accuracy", "precision", "recall", "f1", "recall_no_go", "auroc"):
            cells.append("n/a" if r.get(col) is None else f"{r[col]:.3f}")
        for col in ("hz_batch1", "hz_batched", "peak_mem_mb"):
            cells.append("n/a" if r.get(col) is None else f"{r[col]:.0f}")
        table.add_row(*cells)
    out_console.print(table)
    first = next((r for r in rows if "mean_R_s_go" in r), None)
    if first is not None:
        out_console.print(
            f"mean residual R_s of test GO {first['mean_R_s_go']:.4f} vs NO GO {first['mean_R_s_no_go']:.4f}; "
            f"D_s {first['mean_D_s_go']:.4f} vs {first['mean_D_s_no_go']:.4f}; "
            f"A {first['mean_A_go']:.4f} vs {first['mean_A_no_go']:.4f}", highlight=False)
    _print_warnings(rows)


def _print_warnings(rows: list[dict[str, Any]]) -> None:
    """The closing lines: each variant no better than chance on a held-out building, the smoke profile's and a cut
    run's warning (that one last)."""
    from training.chance import flags_of
    from training.cut_run import cut_last_line, cuts_of

    for r in rows:
        for flag in flags_of(r):
            typer.echo(flag.line())
    if any(r.get("profile") == "smoke" for r in rows):
        typer.echo("WARNING: smoke profile: a set-up check; these figures mean nothing (train with --profile cpu)")
    if (line := cut_last_line(cuts_of(rows))) is not None:
        typer.echo(line)


@app.command("gan")
@handle_errors
def gan_cmd(out: OutOpt, dataset: DatasetOpt = None, profile: ProfileOpt = "cpu", sets: SetOpt = None,
            restart: RestartOpt = False) -> None:
    """Train (or resume) the DCGAN on sets/train/gan_pool.parquet -> RUN_DIR/gan/checkpoint.pt."""
    from training.train_gan import train_gan

    result = train_gan(_context(dataset, out, profile, sets, restart), restart=restart)
    typer.echo(result.summary())


@app.command("invgen")
@handle_errors
def invgen_cmd(out: OutOpt, dataset: DatasetOpt = None, profile: ProfileOpt = "cpu", sets: SetOpt = None,
               restart: RestartOpt = False) -> None:
    """Train (or resume) Gen^-1 on positives with the GAN fixed -> RUN_DIR/invgen/checkpoint.pt."""
    from training.train_invgen import train_invgen

    result = train_invgen(_context(dataset, out, profile, sets, False), restart=restart)
    typer.echo(result.summary())


@app.command("fc")
@handle_errors
def fc_cmd(out: OutOpt, dataset: DatasetOpt = None, profile: ProfileOpt = "cpu", sets: SetOpt = None) -> None:
    """Train the FC layer for every feature subset (fc-*) and fit the unsupervised thresholds (unsup-*)."""
    from training.train_fc import train_fc

    fc, unsup = train_fc(_context(dataset, out, profile, sets, False))
    for r in fc:
        typer.echo(f"{r.variant}: hold-out accuracy {r.val_accuracy:.3f} (best epoch {r.best_epoch})")
    for u in unsup:
        typer.echo(f"{u.variant}: a_th {u.threshold:.4f}")


def _run_to_read(model: Path | None, old_out: Path | None) -> Path:
    """``--model RUN_DIR`` (a run to read), or the deprecated ``--out`` with a warning; exactly one of them."""
    if model is not None and old_out is not None:
        raise typer.BadParameter("give the run once, as --model RUN_DIR", param_hint="--out")
    if old_out is not None:
        typer.echo("warning: --out on evaluate is deprecated (a run to read is --model); use --model RUN_DIR",
                   err=True)
        return old_out
    if model is None:
        raise typer.BadParameter("the training run to evaluate is required: --model RUN_DIR", param_hint="--model")
    return model


@app.command("evaluate")
@handle_errors
def evaluate_cmd(
    model: Annotated[Path | None, typer.Option("--model", help="Training run RUN_DIR to evaluate.",
                                               show_default=False)] = None,
    old_out: Annotated[Path | None, typer.Option("--out", hidden=True, help="Deprecated spelling of --model.")
                       ] = None,
    dataset: DatasetOpt = None, sets: SetOpt = None,
    variants: Annotated[list[str] | None, typer.Option("--variants", help="Only these variants "
                                                       "(comma-separated or repeated).")] = None,
    figures: Annotated[bool, typer.Option("--figures/--no-figures", help="Also draw RUN_DIR/figures.")] = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print each variant's metrics as one JSON object.")
                       ] = False,
    hub_dataset_id: HubIdOpt = None,
) -> None:
    """Evaluate the run's variants on sets/test (and sets/val when the split has one): metrics.json, model cards,
    figures, table4.md."""
    from training.evaluate import evaluate_run

    out = _run_to_read(model, old_out)
    run = RunLayout(out)
    info = read_run_info(run)
    from training.config import TrainConfig

    config = apply_overrides(TrainConfig.from_dict(info["config"]), sets)
    ds = dataset if dataset is not None else Path(info["data"]["path"])
    ctx = open_run(ds, out, config, hub_dataset_id=hub_dataset_id)
    rows = evaluate_run(ctx, variants=split_list(variants) or None, figures=figures)
    echo_json({"run": out, "variants": rows}) if as_json else _print_rows(rows)


@app.command("all")
@handle_errors
def all_cmd(out: OutOpt, dataset: DatasetOpt = None, profile: ProfileOpt = "cpu", sets: SetOpt = None,
            restart: RestartOpt = False, hub_dataset_id: HubIdOpt = None) -> None:
    """GAN, Gen^-1, FC layers and evaluation in one go (each stage resumes from its checkpoint).

    Example: gonogo-train all --dataset DIR --out runs/demo --profile cpu
    """
    from training.pipeline import train_all

    rows = train_all(_context(dataset, out, profile, sets, restart, hub_dataset_id), restart=restart)
    _print_rows(rows)


@app.command("sweep")
@handle_errors
def sweep_cmd(
    out: Annotated[Path, typer.Option("--out", help="Sweep directory RUN_DIR: seed-K/ (or fold-I/seed-K/) runs, "
                                      "sweep.json, table4.md and table4.parquet.")],
    seeds: Annotated[list[str], typer.Option("--seeds", help="Seeds to run, comma-separated or repeated "
                                             "(--seeds 0,1,2 or --seeds 0 --seeds 1).")],
    dataset: Annotated[Path | None, typer.Option("--dataset", "-d", help="Dataset directory DIR (with `sets/`); "
                                                 "default: the one of the sweep's earlier call.")] = None,
    profile: ProfileOpt = "cpu", sets: SetOpt = None,
    restart: Annotated[bool, typer.Option("--restart", help="Train every seed again from scratch (finished "
                                          "seeds too).")] = False,
    folds: Annotated[int, typer.Option("--folds", help="Building-level cross-validation: K folds, each holding out "
                                       "its own test buildings (and validation buildings to choose settings on); "
                                       "0: one split, the dataset's own.", min=0)] = 0,
    val_per_fold: Annotated[int, typer.Option("--val-per-fold", help="--folds: validation buildings per fold.",
                                              min=0)] = 1,
    labels: Annotated[Path | None, typer.Option("--labels", help="--folds: a label file (e.g. a simulation's "
                                                "truth_labels.csv) that labels each fold's queues in order, as a "
                                                "person would; default: the dataset's own labels.")] = None,
    positives: Annotated[int, typer.Option("--positives", help="--folds: positives per split.", min=1)] = 100,
    negatives: Annotated[int, typer.Option("--negatives", help="--folds: NO GO frames per split.", min=1)] = 100,
    split_seed: Annotated[int, typer.Option("--split-seed", help="--folds: seed of the folds and their splits.",
                                            min=0)] = 0,
    calibrations: Annotated[list[str] | None, typer.Option(
        "--calibrations", help="--folds: more feature calibrations (shift, map, features, none), comma-separated: "
        "each fold's FC layers are refitted with each on the same GAN and Gen^-1, and the calibration and cut are "
        "chosen together on the validation buildings.")] = None,
    calibration_recordings: Annotated[int | None, typer.Option(
        "--calibration-recordings", min=1, help="--folds: whole recordings a held-out building with several gives to "
        "its calibration part (as `gonogo-data split`; default one in four).", show_default=False)] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="--folds: fold and seed runs trained at once, each in a "
                                      "process of its own; each gets threads = cores / N unless --set threads=... "
                                      "is given.", min=1)] = 1,
    baselines: Annotated[list[str] | None, typer.Option(
        "--baselines", help="--folds: baselines trained into every fold and seed run and scored per building beside "
        "GONet: trivial (the default) or none.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the sweep's report as one JSON object.")] = False,
) -> None:
    """Run `all` once per seed into RUN_DIR/seed-K/ and write Table IV as mean, sample sd, min, max over seeds;
    with --folds K, once per fold and seed (the trivial baseline beside it), and Table IV over held-out buildings
    (with two or more seeds, each fold's seed ensemble too: `ens-<variant>`, the mean logit of its seeds' models).

    A seed that finished with the same config and sets is skipped; an interrupted one resumes as `all` does.

    \b
    Example: gonogo-train sweep --dataset DIR --out runs/sweep --profile cpu --seeds 0,1,2
             gonogo-train sweep --dataset DIR --out runs/cv --folds 3 --seeds 0 --labels sim/truth_labels.csv
             gonogo-train sweep --dataset DIR --out runs/cv --folds 3 --seeds 0 --calibrations shift,features
             gonogo-train sweep --dataset DIR --out runs/cv --folds 4 --val-per-fold 2 --seeds 0,1,2 --jobs 2
    """
    from training.errors import ConfigError
    from training.sweep import parse_seeds, run_sweep
    from training.sweep_records import SweepOptions

    try:
        seed_list = parse_seeds(seeds)
    except ConfigError as err:
        raise typer.BadParameter(f"{err.problem}; {err.hint}", param_hint="--seeds") from err
    if jobs > 1 and not folds:
        raise typer.BadParameter("--jobs needs --folds", param_hint="--jobs")
    if calibration_recordings is not None and not folds:
        raise typer.BadParameter("--calibration-recordings needs --folds (without it, split the dataset with "
                                 "`gonogo-data split --calibration-recordings`)", param_hint="--calibration-recordings")
    if calibrations and not folds:
        raise typer.BadParameter("--calibrations needs --folds (the choice is made on each fold's validation "
                                 "buildings)", param_hint="--calibrations")
    if folds:
        from training.fold_sweep import FoldSweepOptions, run_fold_sweep

        if dataset is None:
            raise typer.BadParameter("a fold sweep needs the dataset", param_hint="--dataset")
        fold_report = run_fold_sweep(FoldSweepOptions(
            run_dir=out, dataset=dataset, folds=folds, seeds=seed_list, profile=profile, overrides=tuple(sets or ()),
            val_per_fold=val_per_fold, labels=labels, split_seed=split_seed, positives=positives,
            negatives=negatives, restart=restart, jobs=jobs,
            baselines=tuple(b for b in split_list(baselines or ["trivial"]) if b != "none"),
            calibrations=tuple(split_list(calibrations)), calibration_recordings=calibration_recordings))
        if as_json:
            echo_json(fold_report)
            return
        for line in fold_report.summary_lines():
            typer.echo(line)
        return
    report = run_sweep(SweepOptions(run_dir=out, seeds=seed_list, dataset=dataset, profile=profile,
                                    overrides=tuple(sets or ()), restart=restart))
    if as_json:
        echo_json(report)
        return
    for line in report.summary_lines():
        typer.echo(line)


if importlib.util.find_spec("training.cli_ablation") is not None:
    importlib.import_module("training.cli_ablation").register(app)
if importlib.util.find_spec("training.cli_export") is not None:
    importlib.import_module("training.cli_export").register(app)
if importlib.util.find_spec("training.cli_rank") is not None:
    importlib.import_module("training.cli_rank").register(app)
if importlib.util.find_spec("training.cli_choose") is not None:
    importlib.import_module("training.cli_choose").register(app)
