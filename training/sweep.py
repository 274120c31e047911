"""`gonogo-train sweep`: one profile over several seeds, and Table IV as mean, spread and range over them.

``gonogo-train sweep --dataset DIR --out RUN_DIR --seeds 0,1,2`` runs what `gonogo-train all` runs (same profile,
``--set`` overrides and ``--restart``) once per seed, each into ``RUN_DIR/seed-K/``, a complete run folder as
`all` writes it (``config.json``, ``gan/``, ``invgen/``, one folder per variant, its own ``table4.md``). The seeds
differ only in the config's ``seed``: the dataset, its split and its test set are the same for every seed.

It is resumable. ``RUN_DIR/sweep.json`` records each seed that finished together with fingerprints of its
resolved config and of the dataset's sets; such a seed is skipped while both still match and its metrics are
on disk. Any other seed is handed to `all`'s chain, which resumes an interrupted stage from its checkpoint,
skips a complete one and refits the FC layers (``--restart`` trains every seed again from scratch).

Then, per variant, the mean, the sample standard deviation (ddof = 1, none for a single seed), the min, the max
and n of every metric the seeds' ``metrics.json`` record (accuracy, recall of GO and of NO GO, precision, F1,
AUROC, frame rates, memory) go into ``RUN_DIR/table4.md`` and ``RUN_DIR/table4.parquet`` (the TABLE4_SWEEP
schema), with the paper's Table IV figure beside ours. No seed is singled out: there is no "best seed".
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypedDict

from pipeline.dataset.directory import open_dataset
from schemas.digest import canonical_sha256
from schemas.io import atomic_write_json, atomic_write_text, write_parquet
from schemas.layout import RunLayout
from schemas.tables import SWEEP_METRICS, TABLE4_SWEEP
from training.config import TrainConfig, resolve_config
from training.errors import ConfigError, RunError
from training.loop import Log, default_log
from training.paper_table4 import PAPER_ROW_OF
from training.pipeline import train_all
from training.run import open_run, summarise_sets
from training.sweep_markdown import SeedSchedule, _seed_schedules, render_sweep_markdown, schedule_lines  # noqa: F401
from training.sweep_records import MetricSummary, SweepOptions, VariantSummary
from training.table4 import Table4Row, collect_rows

SWEEP_FORMAT = 1  # version of RUN_DIR/sweep.json


@dataclass(frozen=True)
class SeedOutcome:
    """What the sweep did with one seed."""

    seed: int
    run_dir: Path
    trained: bool  # False: finished earlier with the same config and sets, skipped
    seconds: float  # wall clock of this call's training (0 when skipped)


@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did and wrote."""

    outcomes: tuple[SeedOutcome, ...]
    variants: tuple[VariantSummary, ...]
    markdown: Path
    parquet: Path
    seconds: float

    def summary_lines(self) -> list[str]:
        """Lines for the terminal: accuracy over the seeds per variant, then what was trained and written."""
        n = len(self.outcomes)
        lines = [f"{'variant':<11} {'n':>2} {'accuracy mean':>13} {'sd':>6} {'min':>6} {'max':>6} {'paper':>7}"]
        for v in self.variants:
            acc = v.metric("accuracy")
            if acc is None:
                continue
            paper = f"{acc.paper:.4f}" if acc.paper is not None else "–"
            sd = f"{acc.std:.3f}" if acc.std is not None else "–"
            lines.append(f"{v.variant:<11} {acc.n:>2} {acc.mean:>13.3f} {sd:>6} {acc.min:>6.3f} {acc.max:>6.3f} "
                         f"{paper:>7}")
        trained = [o.seed for o in self.outcomes if o.trained]
        skipped = [o.seed for o in self.outcomes if not o.trained]
        lines.append(f"seeds: {n}; trained now: {_seed_list(trained) or 'none'}; finished earlier, skipped: "
                     f"{_seed_list(skipped) or 'none'}; {self.seconds:.0f} s")
        lines.append("sd is the sample standard deviation (ddof = 1) over the seeds; the paper's figures are on "
                     "its own data")
        lines += [f"wrote {self.markdown}", f"wrote {self.parquet}"]
        return lines


def parse_seeds(values: Sequence[str]) -> tuple[int, ...]:
    """``['0,1', '2']`` -> ``(0, 1, 2)``: comma-separated or repeated, as every list option.

    Raises:
        ConfigError: no seed, a value that is not a non-negative integer, or a seed given twice.
    """
    seeds: list[int] = []
    for item in values:
        for part in (p.strip() for p in item.split(",")):
            if not part:
                continue
            try:
                seed = int(part)
            except ValueError:
                raise ConfigError("--seeds", f"{part!r} is not an integer seed", "give e.g. --seeds 0,1,2") from None
            if seed < 0:
                raise ConfigError("--seeds", f"{seed} is negative", "give seeds >= 0, e.g. --seeds 0,1,2")
            if seed in seeds:
                raise ConfigError("--seeds", f"seed {seed} is given twice", "give each seed once")
            seeds.append(seed)
    if not seeds:
        raise ConfigError("--seeds", "no seed given", "give e.g. --seeds 0,1,2")
    return tuple(seeds)


def seed_config(profile: str, overrides: Sequence[str], seed: int) -> TrainConfig:
    """The profile with ``overrides`` and ``seed=<seed>`` applied.

    Raises:
        ConfigError: an override sets ``seed`` itself (the sweep does), or any error of the overrides.
    """
    if any(o.split("=", 1)[0].strip() == "seed" for o in overrides):
        raise ConfigError("--set seed", "conflicts with --seeds (the sweep sets each run's seed)",
                          "drop --set seed=... and list the seeds in --seeds")
    return resolve_config(profile, [*overrides, f"seed={seed}"])


def _digest(obj: Any) -> str:
    return canonical_sha256(obj, length=16)


def _sets_digest(data: dict[str, Any]) -> str:
    """Fingerprint of what a run trains and tests on (its sets), not of where the dataset lies."""
    return _digest({k: v for k, v in data.items() if k != "path"})


def _seed_list(seeds: Sequence[int]) -> str:
    return ", ".join(str(s) for s in seeds)


def _read_state(layout: RunLayout) -> dict[str, Any]:
    path = layout.sweep_json
    if not path.is_file():
        return {}
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise RunError(path, f"unreadable sweep record ({err})",
                       "delete it: the seeds are then resumed or re-evaluated, none is lost") from err
    if not isinstance(state, dict) or not isinstance(state.get("seeds", {}), dict):
        raise RunError(path, "not a sweep record", "delete it: the seeds are then resumed or re-evaluated")
    if int(state.get("format_version", 0)) > SWEEP_FORMAT:
        raise RunError(path, f"sweep record version {state.get('format_version')} is newer than this tool's "
                       f"{SWEEP_FORMAT}", "upgrade gonogo-data")
    return state


def _configured_variants(config: TrainConfig) -> list[str]:
    return [f"fc-{s}" for s in config.fc.subsets] + [f"unsup-{s}" for s in config.eval.unsup_subsets]


def _finished(entry: Any, run: RunLayout, config: TrainConfig, config_fp: str, sets_fp: str) -> bool:
    """A seed finished earlier with this config and these sets, and its metrics are all still there."""
    if not isinstance(entry, dict) or entry.get("status") != "done":
        return False
    if entry.get("config") != config_fp or entry.get("sets") != sets_fp:
        return False
    return run.table4_parquet.is_file() and all(run.metrics(v).is_file() for v in _configured_variants(config))


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def _eta(durations: Sequence[float], left: int) -> str:
    """``2 seed(s) left to train, ETA 9.5 min (4.8 min a seed)``: from the seeds trained so far."""
    if left <= 0:
        return "no seed left to train"
    if not durations:
        return f"{left} seed(s) left to train; ETA known once one has finished"
    mean = statistics.fmean(durations)
    return f"{left} seed(s) left to train, ETA {_duration(mean * left)} ({_duration(mean)} a seed)"


class SeedEntryJson(TypedDict, total=False):
    """One seed in ``sweep.json``."""

    status: str  # "running" or "done"
    config: str  # fingerprint of the seed's resolved config
    sets: str  # fingerprint of the dataset's sets
    started_at: str
    finished_at: str
    seconds: float


class SweepJson(TypedDict):
    """``RUN_DIR/sweep.json`` of a seed sweep: its settings and which seeds finished, with what config and sets."""

    format_version: int
    dataset: str
    profile: str
    overrides: list[str]
    seeds_requested: list[int]
    seeds: dict[str, SeedEntryJson]  # str(seed) -> its entry


@dataclass(frozen=True)
class _SeedPlan:
    """What the sweep will do: each seed's config and its fingerprint, which finished earlier, the record."""

    layout: RunLayout
    dataset: Path
    configs: dict[int, TrainConfig]
    fps: dict[int, str]
    sets_fp: str
    finished: dict[int, bool]
    record: SweepJson


def _plan_seeds(options: SweepOptions) -> _SeedPlan:
    """Check the options, read the record, resolve each seed's config and find the seeds that finished earlier."""
    layout = RunLayout(Path(options.run_dir))
    if not options.seeds:
        raise ConfigError("--seeds", "no seed given", "give e.g. --seeds 0,1,2")
    if len(set(options.seeds)) != len(options.seeds):
        raise ConfigError("--seeds", "a seed is given twice", "give each seed once")
    if layout.config_json.is_file():
        raise RunError(layout.root, "holds a single training run (config.json), not a sweep",
                       "give the sweep another --out; its seeds go into --out/seed-K/")
    state = _read_state(layout)
    if options.dataset is not None:
        dataset = Path(options.dataset)
    elif state.get("dataset"):
        dataset = Path(str(state["dataset"]))
    else:
        raise RunError(layout.root, "no dataset given and no sweep there yet", "pass --dataset DIR")
    configs = {seed: seed_config(options.profile, options.overrides, seed) for seed in options.seeds}
    sets_fp = _sets_digest(summarise_sets(open_dataset(dataset)))
    record = SweepJson(format_version=SWEEP_FORMAT, dataset=str(dataset), profile=options.profile,
                       overrides=list(options.overrides), seeds_requested=list(options.seeds),
                       seeds=dict(state.get("seeds", {})))
    fps = {seed: _digest(cfg.to_dict()) for seed, cfg in configs.items()}
    finished = {seed: not options.restart and _finished(record["seeds"].get(str(seed)), layout.seed_run(seed),
                                                        configs[seed], fps[seed], sets_fp)
                for seed in options.seeds}
    return _SeedPlan(layout, dataset, configs, fps, sets_fp, finished, record)


def _train_seed(plan: _SeedPlan, options: SweepOptions, seed: int, i: int, eta: str, log: Log) -> float:
    """Run `all` for one seed into ``RUN_DIR/seed-K`` and record it; returns its seconds."""
    layout, record = plan.layout, plan.record
    run_dir = layout.seed_dir(seed)
    n = len(options.seeds)
    log(f"sweep: seed {seed} [{i}/{n}] running -> {run_dir}; this one included, {eta}")
    record["seeds"][str(seed)] = SeedEntryJson(status="running", config=plan.fps[seed], sets=plan.sets_fp,
                                               started_at=datetime.now(UTC).isoformat(timespec="seconds"))
    atomic_write_json(layout.sweep_json, record)
    t0 = time.perf_counter()
    prefix = f"seed {seed} [{i}/{n}] "

    def seed_log(message: str, prefix: str = prefix) -> None:
        log(prefix + message)

    ctx = open_run(plan.dataset, run_dir, plan.configs[seed], restart=options.restart)
    train_all(ctx, restart=options.restart, log=seed_log)
    seconds = time.perf_counter() - t0
    entry = record["seeds"][str(seed)]
    entry["status"], entry["seconds"] = "done", round(seconds, 1)
    entry["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    atomic_write_json(layout.sweep_json, record)
    return seconds


def _write_sweep_tables(plan: _SeedPlan, options: SweepOptions, log: Log) -> list[VariantSummary]:
    """Aggregate the seeds' metrics and write ``table4.md`` / ``table4.parquet``."""
    layout = plan.layout
    seed_runs = [(seed, layout.seed_run(seed)) for seed in options.seeds]
    variants = aggregate(seed_runs)
    if not variants:
        raise RunError(layout.root, "no seed-K/<variant>/metrics.json found",
                       "run the sweep again: each seed's `all` writes them")
    schedules = _seed_schedules(seed_runs)
    for sc in schedules:
        if sc.cut:
            log(f"WARNING: sweep: {sc.line.removeprefix('- ')}")
    md = render_sweep_markdown(variants, options, str(plan.dataset), schedules)
    atomic_write_text(layout.table4_md, md)
    write_parquet(TABLE4_SWEEP, TABLE4_SWEEP.from_rows(sweep_rows(variants), layout.table4_parquet),
                  layout.table4_parquet)
    return variants


def run_sweep(options: SweepOptions, log: Log = default_log) -> SweepReport:
    """Run the profile once per seed into ``RUN_DIR/seed-K/`` (resumable) and write Table IV over the seeds: the
    steps :func:`_plan_seeds`, :func:`_train_seed` per seed to train, :func:`_write_sweep_tables`.

    Args:
        options: the sweep's settings.
        log: where status lines go; each seed's own lines come prefixed with ``seed K [i/n]``.

    Returns:
        What each seed did, the per-variant summaries and the files written.

    Raises:
        ConfigError: no seeds, a seed set by ``--set``, an unknown profile or a bad override.
        RunError: RUN_DIR is a single run, the sweep record is unreadable, no dataset is known, a seed folder
            holds a run on other sets or with another architecture (as for `all`), or no variant has metrics.
        TrainingDataError: the dataset's sets are missing.
    """
    t_sweep = time.perf_counter()
    plan = _plan_seeds(options)
    layout = plan.layout
    layout.root.mkdir(parents=True, exist_ok=True)
    to_train = [s for s in options.seeds if not plan.finished[s]]
    durations = [float(e["seconds"]) for e in plan.record["seeds"].values()
                 if isinstance(e, dict) and e.get("status") == "done" and e.get("seconds")]
    this_call: list[float] = []
    n = len(options.seeds)
    log(f"sweep: {n} seed(s) {_seed_list(options.seeds)} -> {layout.root}; to train: "
        f"{_seed_list(to_train) or 'none'}; finished earlier: "
        f"{_seed_list([s for s in options.seeds if plan.finished[s]]) or 'none'}")
    outcomes: list[SeedOutcome] = []
    for i, seed in enumerate(options.seeds, start=1):
        if plan.finished[seed]:
            log(f"sweep: seed {seed} [{i}/{n}] finished earlier with this config and these sets: skipped")
            outcomes.append(SeedOutcome(seed, layout.seed_dir(seed), trained=False, seconds=0.0))
            continue
        left_after = len(to_train) - to_train.index(seed) - 1
        seconds = _train_seed(plan, options, seed, i, _eta(this_call or durations, left_after + 1), log)
        this_call.append(seconds)
        log(f"sweep: seed {seed} [{i}/{n}] done in {_duration(seconds)}; {_eta(this_call, left_after)}")
        outcomes.append(SeedOutcome(seed, layout.seed_dir(seed), trained=True, seconds=seconds))
    atomic_write_json(layout.sweep_json, plan.record)
    variants = _write_sweep_tables(plan, options, log)
    seconds = time.perf_counter() - t_sweep
    log(f"sweep: wrote {layout.table4_md} and {layout.table4_parquet} ({seconds:.0f} s)")
    return SweepReport(outcomes=tuple(outcomes), variants=tuple(variants), markdown=layout.table4_md,
                       parquet=layout.table4_parquet, seconds=seconds)


def aggregate(seed_runs: Sequence[tuple[int, RunLayout]]) -> list[VariantSummary]:
    """Per variant (in Table IV order), every metric of SWEEP_METRICS over the seeds that record it.

    Raises:
        RunError: a seed's ``metrics.json`` is malformed.
    """
    per_seed: list[tuple[int, dict[str, Table4Row]]] = []
    order: list[str] = []
    for seed, run in seed_runs:
        rows, _, _ = collect_rows(run)
        per_seed.append((seed, {r.variant: r for r in rows}))
        order += [r.variant for r in rows if r.variant not in order]
    out: list[VariantSummary] = []
    for variant in order:
        present = [(seed, rows[variant]) for seed, rows in per_seed if variant in rows]
        first = present[0][1]
        paper = PAPER_ROW_OF.get(variant)
        metrics: list[MetricSummary] = []
        for metric in SWEEP_METRICS:
            pairs = [(seed, getattr(row, metric)) for seed, row in present if getattr(row, metric) is not None]
            if not pairs:
                continue
            metrics.append(MetricSummary(metric=metric, seeds=tuple(s for s, _ in pairs),
                                         values=tuple(float(v) for _, v in pairs),
                                         paper=paper.value(metric) if paper else None))
        out.append(VariantSummary(variant=variant, method=first.method, features=first.features, paper_row=paper,
                                  metrics=tuple(metrics)))
    return out


def sweep_rows(variants: Sequence[VariantSummary]) -> list[dict[str, Any]]:
    """The TABLE4_SWEEP rows: one per variant and metric."""
    return [
        {"variant": v.variant, "method": v.method, "features": v.features, "metric": m.metric, "n": m.n,
         "seeds": ",".join(str(s) for s in m.seeds), "mean": m.mean, "std": m.std, "min": m.min, "max": m.max,
         "paper_value": m.paper, "paper_row": v.paper_row.label if v.paper_row else None}
        for v in variants for m in v.metrics
    ]
