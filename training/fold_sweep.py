"""`gonogo-train sweep --folds K`: building-level cross-validation, run step by step and resumable.

The steps (:func:`run_fold_sweep`): plan the folds (:func:`training.folds.plan_folds`), prepare each fold's dataset
(:func:`training.folds.prepare_fold`), train and evaluate each fold and seed as `gonogo-train all` does into
``RUN_DIR/fold-I/seed-K`` (a finished one, same config and sets, is skipped), refit the FC layers of each with
every ``--calibrations`` entry on the same GAN and Gen^-1 (``RUN_DIR/fold-I/seed-K.calibration-C``; their cut
rules are named ``C:own``, ``C:p01``, ..., and chosen on the validation buildings with the rest), then write Table
IV over held-out
buildings (:mod:`training.fold_table`): ``RUN_DIR/table4.md`` and ``RUN_DIR/table4.parquet`` (TABLE4_BUILDINGS).
``RUN_DIR/sweep.json`` is the typed record :class:`training.fold_record.FoldSweepJson`.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path

from pipeline.dataset.directory import open_dataset
from schemas.io import atomic_write_text, write_parquet
from schemas.layout import RunLayout
from schemas.tables import TABLE4_BUILDINGS
from training import fold_table
from training.baselines.trivial import train_trivial_into
from training.config import CALIBRATIONS, TrainConfig
from training.errors import ConfigError, RunError
from training.fold_figure import BUILDINGS_FIGURE, buildings_figure
from training.fold_record import (
    FOLD_SWEEP_FORMAT,
    FoldRunJson,
    FoldSweepJson,
    fold_json,
    read_runs,
    set_run,
    write_record,
)
from training.folds import Fold, FoldData, dataset_buildings, plan_folds, prepare_fold
from training.loop import Log, default_log
from training.pipeline import train_all
from training.run import open_run, summarise_sets
from training.seed_ensemble import fold_ensembles
from training.sweep import _digest, _sets_digest, seed_config
from training.table4 import write_table4

#: The baselines a fold sweep can train into every fold and seed run, beside GONet: the trivial baseline (16x16
#: thumbnails, logistic regression, seconds a fold) is the first row a reviewer reads GONet against. ResNet and
#: AnoGAN stay with `gonogo-train ablation` (weights files; minutes a building).
FOLD_BASELINES = ("trivial",)


@dataclass(frozen=True)
class FoldSweepOptions:
    """What `gonogo-train sweep --folds K` was asked to do."""

    run_dir: Path
    dataset: Path
    folds: int
    seeds: tuple[int, ...] = (0,)
    profile: str = "cpu"
    overrides: tuple[str, ...] = ()
    val_per_fold: int = 1
    labels: Path | None = None  # truth labels for each fold's queues (the demo's stand-in for a person)
    split_seed: int = 0
    positives: int = 100
    negatives: int = 100
    restart: bool = False
    calibrations: tuple[str, ...] = ()  # more calibrations refitted on each fold's backbones (CALIBRATIONS)
    jobs: int = 1  # fold and seed runs trained at once, each in a process of its own
    baselines: tuple[str, ...] = FOLD_BASELINES  # baselines trained into every fold and seed run (FOLD_BASELINES)
    calibration_recordings: int | None = None  # whole recordings a held-out building gives to calibration


@dataclass(frozen=True)
class FoldSweepReport:
    """What :func:`run_fold_sweep` wrote."""

    folds: tuple[Fold, ...]
    scores: tuple[fold_table.BuildingScore, ...]
    markdown: Path
    parquet: Path
    seconds: float
    cuts: tuple[str, ...]
    profile: str = "cpu"
    figure: Path | None = None  # RUN_DIR/figures/buildings.png (training.fold_figure)

    def summary_lines(self) -> list[str]:
        chosen = fold_table.choose_rules(self.scores)
        lines = [f"{'variant':<13} {'cut':<8} {'n':>3} {'accuracy mean':>13} {'sd':>6} {'min':>6} {'max':>6}"]
        for variant, (rule, _) in chosen.items():
            for r in dict.fromkeys([fold_table.OWN_CUT, rule]):
                test = [s.accuracy for s in self.scores if s.variant == variant and s.rule == r and s.split == "test"]
                sp = fold_table.Spread.of(test)
                if sp is None:
                    continue
                sd = f"{sp.sd:.3f}" if sp.sd is not None else "–"
                lines.append(f"{variant:<13} {r:<8} {sp.n:>3} {sp.mean:>13.3f} {sd:>6} {sp.min:>6.3f} {sp.max:>6.3f}")
        lines += [f"{len(self.folds)} folds, over held-out test buildings (and seeds); the cut rule is chosen on the "
                  f"validation buildings; {self.seconds:.0f} s", f"wrote {self.markdown}", f"wrote {self.parquet}",
                  *([f"wrote {self.figure} (every held-out building, accuracy and AUROC)"] if self.figure else [])]
        if self.profile == "smoke":
            lines.append("WARNING: smoke profile: a set-up check; these figures mean nothing (use --profile cpu)")
        if self.cuts:
            lines.append(f"WARNING: these figures come from a cut run ({'; '.join(self.cuts)})")
        return lines


def _recorded_run(data: FoldData, key: str, config: TrainConfig, options: FoldSweepOptions, layout: RunLayout,
                  log: Log, *, base: RunLayout | None = None) -> None:
    """Run `all` into ``RUN_DIR/<key>`` with its state in ``sweep.json``; skipped when it finished with the same
    config and sets (and, for a refit on ``base``'s GAN and Gen^-1, on the same backbone)."""
    run = RunLayout(layout.root / key)
    config_fp, sets_fp = _digest(config.to_dict()), _sets_digest(summarise_sets(data.layout))
    runs = read_runs(layout)
    backbone = None if base is None else runs[str(base.root.relative_to(layout.root))].get("finished_at", "")
    restart = options.restart and base is None
    prev = runs.get(key, {})
    if (not restart and prev.get("status") == "done" and prev.get("config") == config_fp
            and prev.get("sets") == sets_fp and prev.get("backbone") == backbone and run.table4_parquet.is_file()):
        how = "with this config" if base is None else "on this backbone with this config"
        log(f"sweep: {key} finished earlier {how} and these sets: skipped")
        return
    entry = FoldRunJson(status="running", config=config_fp, sets=sets_fp)
    if backbone is not None:
        entry["backbone"] = backbone
    set_run(layout, key, entry)
    t0 = time.perf_counter()
    if base is not None:
        _link_backbone(base, run)

    def fold_log(message: str) -> None:
        log(f"{key} {message}")

    train_all(open_run(data.layout.root, run.root, config, restart=restart), restart=restart, log=fold_log)
    done = entry.copy()
    done["status"], done["seconds"] = "done", round(time.perf_counter() - t0, 1)
    done["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    set_run(layout, key, done)


def _train_fold_seed(data: FoldData, seed: int, options: FoldSweepOptions, layout: RunLayout, log: Log) -> None:
    """Train and evaluate one fold and seed (skipped when it finished with the same config and sets), then refit
    its FC layers with every ``--calibrations`` entry on the same GAN and Gen^-1."""
    key = f"fold-{data.fold.index}/seed-{seed}"
    config = seed_config(options.profile, options.overrides, seed)
    _recorded_run(data, key, config, options, layout, log)
    if "trivial" in options.baselines:
        _trivial_run(data, RunLayout(layout.root / key), config, seed, log)
    for calibration in options.calibrations:
        _calibration_run(data, seed, calibration, options, layout, log)


def _trivial_run(data: FoldData, run: RunLayout, config: TrainConfig, seed: int, log: Log) -> None:
    """The trivial baseline in a finished fold run (where it is missing), and the run's own Table IV with it."""
    outcome = train_trivial_into(run, data.layout, config, seed)
    if outcome is not None:
        write_table4(run, str(data.layout.root))
        log(f"sweep: {run.root.parent.name}/{run.root.name} trivial baseline: accuracy "
            f"{outcome.metrics['accuracy']:.3f} ({outcome.seconds:.0f} s)")


def _fold_seed_job(data: FoldData, seed: int, options: FoldSweepOptions, root: Path) -> str | None:
    """One fold and seed in a process of its own (``--jobs N``): None when it finished, else what went wrong (a
    message, not the exception: the project's errors carry paths and hints that need not survive pickling)."""
    try:
        _train_fold_seed(data, seed, options, RunLayout(root), default_log)
    except Exception as err:  # reported by the parent, with the run's name
        return f"{type(err).__name__}: {err}"
    return None


def calibration_key(fold: int, seed: int, calibration: str) -> str:
    """``fold-I/seed-K.calibration-C``: the run that refits fold I, seed K's FC layers with ``calibration``."""
    return f"fold-{fold}/seed-{seed}.calibration-{calibration}"


def _link_backbone(base: RunLayout, run: RunLayout) -> None:
    """Hard-link (or copy) the base run's finished GAN and Gen^-1 checkpoints into ``run``: its `all` then skips
    both stages and refits only the FC layers. Checkpoints are replaced by atomic renames, never written in place,
    so a link cannot change the base run."""
    for src, dst in ((base.gan_checkpoint, run.gan_checkpoint), (base.invgen_checkpoint, run.invgen_checkpoint)):
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.unlink(missing_ok=True)
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


def _calibration_run(data: FoldData, seed: int, calibration: str, options: FoldSweepOptions, layout: RunLayout,
                     log: Log) -> None:
    """Refit one fold and seed's FC layers with another feature calibration on the same GAN and Gen^-1, and
    evaluate (skipped when done on the same backbone, config and sets)."""
    config = seed_config(options.profile, (*options.overrides, f"calibration={calibration}"), seed)
    _recorded_run(data, calibration_key(data.fold.index, seed, calibration), config, options, layout, log,
                  base=RunLayout(layout.root / f"fold-{data.fold.index}" / f"seed-{seed}"))


def _write_tables(layout: RunLayout, folds: Sequence[Fold], options: FoldSweepOptions) -> tuple[
        list[fold_table.BuildingScore], list[str], Path | None]:
    runs = [(f.index, s, RunLayout(layout.root / f"fold-{f.index}" / f"seed-{s}")) for f in folds
            for s in options.seeds]
    scores, cuts = fold_table.collect(runs)
    for c in options.calibrations:  # each refit's rules are named `<calibration>:<rule>`, chosen like the others
        more, more_cuts = fold_table.collect([(f.index, s, RunLayout(layout.root / calibration_key(f.index, s, c)))
                                              for f in folds for s in options.seeds])
        scores += [replace(x, rule=f"{c}:{x.rule}") for x in more]
        cuts += [m for m in more_cuts if m not in cuts]
    if not scores:
        raise RunError(layout.root, "no fold run has per-building figures", "run the sweep again")
    notes: list[str] = []
    for f in folds:  # each fold's seed ensembles (two or more seeds), from the runs' predictions
        rows, more_notes = fold_ensembles(f.index, [(s, run) for i, s, run in runs if i == f.index], scores)
        scores += rows
        notes += more_notes
    md = fold_table.render_markdown(scores, folds=[f.describe() for f in folds], seeds=options.seeds,
                                    dataset=str(options.dataset), profile=options.profile,
                                    overrides=options.overrides, cuts=cuts, notes=notes)
    atomic_write_text(layout.table4_md, md)
    write_parquet(TABLE4_BUILDINGS, TABLE4_BUILDINGS.from_rows(fold_table.score_rows(scores), layout.table4_parquet),
                  layout.table4_parquet)
    seeds = ", ".join(map(str, options.seeds))
    figure = buildings_figure(layout.figure(BUILDINGS_FIGURE), scores,
                              f"{len(folds)} folds, seeds {seeds}, {options.dataset.name}, profile {options.profile}: "
                              f"each variant at the cut chosen on the validation buildings"
                              f"{' (CUT RUN)' if cuts else ''}"
                              f"{' (SMOKE: MEANS NOTHING)' if options.profile == 'smoke' else ''}")
    return scores, cuts, figure


def _check_calibrations(options: FoldSweepOptions) -> None:
    own = seed_config(options.profile, options.overrides, 0).calibration
    for c in options.calibrations:
        if c not in CALIBRATIONS:
            raise ConfigError("--calibrations", f"{c!r} unknown", f"use some of {', '.join(CALIBRATIONS)}")
        if c == own:
            raise ConfigError("--calibrations", f"{c!r} is the config's own calibration (every fold runs it)",
                              "leave it out, or set another with --set calibration=...")
    if len(set(options.calibrations)) != len(options.calibrations):
        raise ConfigError("--calibrations", "a calibration is named twice", "name each once")


def jobs_threads(options: FoldSweepOptions, cores: int | None = None) -> FoldSweepOptions:
    """With ``--jobs N`` and no thread count pinned (``threads=0``, every core), each run gets ``threads = cores //
    N`` (at least 1), recorded in its config like any override: N runs of every core each would wait on each
    other."""
    if options.jobs <= 1 or seed_config(options.profile, options.overrides, 0).threads > 0:
        return options
    threads = max(1, (cores or os.cpu_count() or 1) // options.jobs)
    return replace(options, overrides=(*options.overrides, f"threads={threads}"))


def _run_jobs(prepared: Sequence[FoldData], options: FoldSweepOptions, layout: RunLayout, log: Log) -> None:
    """Every fold and seed, ``options.jobs`` at a time, each in a fresh process (spawned: no state of this one is
    shared). A failed run does not stop the others; the sweep fails after they end, naming each failed run."""
    tasks = [(data, seed) for seed in options.seeds for data in prepared]
    log(f"sweep: {len(tasks)} fold and seed runs, {min(options.jobs, len(tasks))} at a time")
    failed: list[str] = []
    with ProcessPoolExecutor(max_workers=min(options.jobs, len(tasks)),
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_fold_seed_job, data, seed, options, layout.root): f"fold-{data.fold.index}/seed-{seed}"
                   for data, seed in tasks}
        for future in as_completed(futures):
            problem = future.result()
            if problem is not None:
                failed.append(f"{futures[future]} ({problem})")
                log(f"sweep: {futures[future]} failed: {problem}")
    if failed:
        raise RunError(layout.root, f"{len(failed)} of {len(tasks)} fold and seed runs failed: {'; '.join(failed)}",
                       "mend what the messages name and run the sweep again: finished runs are skipped")


def run_fold_sweep(options: FoldSweepOptions, log: Log = default_log) -> FoldSweepReport:
    """Run the building-level cross-validation (see the module docstring).

    Raises:
        ConfigError: a bad number of folds or validation buildings, a bad profile, override or calibration.
        RunError: RUN_DIR holds a single run or a seed sweep, or no run has figures.
        SplitError, LabelError, TrainingDataError: a fold cannot be split, labelled or trained.
    """
    t0 = time.perf_counter()
    if options.jobs < 1:
        raise ConfigError("--jobs", f"{options.jobs} runs at a time", "give 1 or more")
    options = jobs_threads(options)
    _check_calibrations(options)
    unknown = [b for b in options.baselines if b not in FOLD_BASELINES]
    if unknown:
        raise ConfigError("--baselines", f"{', '.join(unknown)} unknown",
                          f"use {', '.join(FOLD_BASELINES)} or none (the others: gonogo-train ablation)")
    layout = RunLayout(Path(options.run_dir))
    if layout.config_json.is_file():
        raise RunError(layout.root, "holds a single training run (config.json), not a sweep",
                       "give the sweep another --out")
    source = open_dataset(Path(options.dataset))
    folds = plan_folds(dataset_buildings(source), options.folds, val_per_fold=options.val_per_fold,
                       seed=options.split_seed)
    layout.root.mkdir(parents=True, exist_ok=True)
    record = FoldSweepJson(format_version=FOLD_SWEEP_FORMAT, kind="folds", dataset=str(options.dataset),
                           profile=options.profile, overrides=list(options.overrides), seeds=list(options.seeds),
                           split_seed=options.split_seed, positives=options.positives, negatives=options.negatives,
                           val_per_fold=options.val_per_fold,
                           labels=str(options.labels) if options.labels else None,
                           calibrations=list(options.calibrations), folds=[fold_json(f) for f in folds],
                           runs={})  # write_record keeps every run already recorded
    if options.calibration_recordings is not None:
        record["calibration_recordings"] = options.calibration_recordings
    write_record(layout, record)
    prepared: list[FoldData] = []
    for fold in folds:
        log(f"sweep: {fold.describe()}")
        data = prepare_fold(source, fold, layout.root / f"fold-{fold.index}" / "dataset", labels=options.labels,
                            split_seed=options.split_seed, positives=options.positives, negatives=options.negatives,
                            calibration_recordings=options.calibration_recordings)
        for note in data.notes:
            log(f"sweep: fold {fold.index}: {note}")
        if options.jobs == 1:
            for seed in options.seeds:
                _train_fold_seed(data, seed, options, layout, log)
        prepared.append(data)
    if options.jobs > 1:
        _run_jobs(prepared, options, layout, log)
    scores, cuts, figure = _write_tables(layout, folds, options)
    return FoldSweepReport(tuple(folds), tuple(scores), layout.table4_md, layout.table4_parquet,
                           time.perf_counter() - t0, tuple(cuts), options.profile, figure)
