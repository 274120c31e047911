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
from typing import Any

from pipeline.dataset.directory import open_dataset
from schemas.digest import canonical_sha256
from schemas.io import atomic_write_json, atomic_write_text, write_parquet
from schemas.layout import RunLayout
from schemas.tables import SWEEP_METRICS, TABLE4_SWEEP
from training.checkpoint import load_checkpoint
from training.config import TrainConfig, resolve_config
from training.errors import ConfigError, RunError
from training.loop import Log, budget_cut, default_log
from training.pipeline import train_all
from training.reconstruction import ReconstructionCheck, recorded_check
from training.run import open_run, summarise_sets
from training.table4 import PAPER_NOTE, PAPER_ROW_OF, PAPER_SOURCE, PaperRow, Table4Row, collect_rows

SWEEP_FORMAT = 1  # version of RUN_DIR/sweep.json

#: What the markdown table shows of SWEEP_METRICS (all of them are in the Parquet file), with their headings.
_SHOWN = (("accuracy", "Accuracy"), ("recall_go", "Recall GO"), ("recall_no_go", "Recall NO GO"),
          ("precision", "Precision"), ("f1", "F1"), ("auroc", "AUROC"), ("hz_batch1", "Hz (batch 1)"),
          ("peak_mem_mb", "Peak MB"))


@dataclass(frozen=True)
class SweepOptions:
    """What `gonogo-train sweep` was asked to do."""

    run_dir: Path  # RUN_DIR: seed-K/ folders, sweep.json, table4.md and table4.parquet
    seeds: tuple[int, ...]  # in the order to run them
    dataset: Path | None = None  # None: the dataset of an earlier call, from sweep.json
    profile: str = "cpu"
    overrides: tuple[str, ...] = ()  # `section.key=value`, as for `gonogo-train all` (never `seed`)
    restart: bool = False  # train every seed again from scratch


@dataclass(frozen=True)
class SeedOutcome:
    """What the sweep did with one seed."""

    seed: int
    run_dir: Path
    trained: bool  # False: finished earlier with the same config and sets, skipped
    seconds: float  # wall clock of this call's training (0 when skipped)


@dataclass(frozen=True)
class MetricSummary:
    """One metric of one variant over the seeds that have it."""

    metric: str
    seeds: tuple[int, ...]
    values: tuple[float, ...]  # in the order of ``seeds``
    paper: float | None  # the paper's Table IV figure for it, on the paper's own data

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return statistics.fmean(self.values)

    @property
    def std(self) -> float | None:
        """Sample standard deviation (ddof = 1); None for fewer than two seeds."""
        return statistics.stdev(self.values) if self.n >= 2 else None

    @property
    def min(self) -> float:
        return min(self.values)

    @property
    def max(self) -> float:
        return max(self.values)


@dataclass(frozen=True)
class VariantSummary:
    """A variant's metrics over the seeds."""

    variant: str
    method: str
    features: str
    paper_row: PaperRow | None
    metrics: tuple[MetricSummary, ...]

    def metric(self, name: str) -> MetricSummary | None:
        return next((m for m in self.metrics if m.metric == name), None)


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


def run_sweep(options: SweepOptions, log: Log = default_log) -> SweepReport:
    """Run the profile once per seed into ``RUN_DIR/seed-K/`` (resumable) and write Table IV over the seeds.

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
    layout.root.mkdir(parents=True, exist_ok=True)
    seeds_state: dict[str, Any] = dict(state.get("seeds", {}))
    state = {"format_version": SWEEP_FORMAT, "dataset": str(dataset), "profile": options.profile,
             "overrides": list(options.overrides), "seeds_requested": list(options.seeds), "seeds": seeds_state}

    def save() -> None:
        atomic_write_json(layout.sweep_json, state)

    fps = {seed: _digest(cfg.to_dict()) for seed, cfg in configs.items()}
    finished = {seed: not options.restart and _finished(seeds_state.get(str(seed)), layout.seed_run(seed),
                                                        configs[seed], fps[seed], sets_fp)
                for seed in options.seeds}
    to_train = [s for s in options.seeds if not finished[s]]
    durations = [float(e["seconds"]) for e in seeds_state.values()
                 if isinstance(e, dict) and e.get("status") == "done" and e.get("seconds")]
    this_call: list[float] = []
    n = len(options.seeds)
    log(f"sweep: {n} seed(s) {_seed_list(options.seeds)} -> {layout.root}; to train: "
        f"{_seed_list(to_train) or 'none'}; finished earlier: "
        f"{_seed_list([s for s in options.seeds if finished[s]]) or 'none'}")
    outcomes: list[SeedOutcome] = []
    for i, seed in enumerate(options.seeds, start=1):
        run_dir = layout.seed_dir(seed)
        if finished[seed]:
            log(f"sweep: seed {seed} [{i}/{n}] finished earlier with this config and these sets: skipped")
            outcomes.append(SeedOutcome(seed, run_dir, trained=False, seconds=0.0))
            continue
        left_after = len(to_train) - to_train.index(seed) - 1
        log(f"sweep: seed {seed} [{i}/{n}] running -> {run_dir}; this one included, "
            f"{_eta(this_call or durations, left_after + 1)}")
        seeds_state[str(seed)] = {"status": "running", "config": fps[seed], "sets": sets_fp,
                                  "started_at": datetime.now(UTC).isoformat(timespec="seconds")}
        save()
        t0 = time.perf_counter()
        prefix = f"seed {seed} [{i}/{n}] "

        def seed_log(message: str, prefix: str = prefix) -> None:
            log(prefix + message)

        ctx = open_run(dataset, run_dir, configs[seed], restart=options.restart)
        train_all(ctx, restart=options.restart, log=seed_log)
        seconds = time.perf_counter() - t0
        this_call.append(seconds)
        seeds_state[str(seed)] = {**seeds_state[str(seed)], "status": "done", "seconds": round(seconds, 1),
                                  "finished_at": datetime.now(UTC).isoformat(timespec="seconds")}
        save()
        log(f"sweep: seed {seed} [{i}/{n}] done in {_duration(seconds)}; {_eta(this_call, left_after)}")
        outcomes.append(SeedOutcome(seed, run_dir, trained=True, seconds=seconds))
    save()
    variants = aggregate([(seed, layout.seed_run(seed)) for seed in options.seeds])
    if not variants:
        raise RunError(layout.root, "no seed-K/<variant>/metrics.json found",
                       "run the sweep again: each seed's `all` writes them")
    schedules = _seed_schedules([(seed, layout.seed_run(seed)) for seed in options.seeds])
    for sc in schedules:
        if sc.cut:
            log(f"WARNING: sweep: {sc.line.removeprefix('- ')}")
    md = render_sweep_markdown(variants, options, str(dataset), schedules)
    atomic_write_text(layout.table4_md, md)
    write_parquet(TABLE4_SWEEP, TABLE4_SWEEP.from_rows(sweep_rows(variants), layout.table4_parquet),
                  layout.table4_parquet)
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


def _digits(metric: str) -> int:
    return {"hz_batch1": 1, "hz_batched": 1, "peak_mem_mb": 0}.get(metric, 3)


def _cell(m: MetricSummary | None) -> str:
    """``0.931 ± 0.021 [0.910, 0.953]`` (± and the range only with two seeds or more)."""
    if m is None:
        return "–"
    d = _digits(m.metric)
    if m.std is None:
        return f"{m.mean:.{d}f}"
    return f"{m.mean:.{d}f} ± {m.std:.{d}f} [{m.min:.{d}f}, {m.max:.{d}f}]"


@dataclass(frozen=True)
class SeedSchedule:
    """One seed's schedule as a sweep reports it: its markdown bullet, whether a budget cut a stage, and its
    backbone's reconstruction check (None where its metrics record none)."""

    line: str
    cut: bool
    reconstruction: ReconstructionCheck | None


def _seed_schedules(seed_runs: Sequence[tuple[int, RunLayout]]) -> list[SeedSchedule]:
    """Per seed with a GAN or Gen^-1 checkpoint: the steps its stages trained of their configured steps (saying where
    a budget cut one) and its reconstruction ratio."""
    out = []
    for seed, run in seed_runs:
        parts, any_cut = [], False
        for stage, path in (("GAN", run.gan_checkpoint), ("Gen^-1", run.invgen_checkpoint)):
            if not path.is_file():
                continue
            ckpt = load_checkpoint(path)
            cfg = ckpt.train_config.gan if stage == "GAN" else ckpt.train_config.invgen
            cut = budget_cut(ckpt.step, cfg.steps, ckpt.elapsed_s, cfg.budget_s)
            any_cut = any_cut or cut
            parts.append(f"{stage} {ckpt.step:,} of {cfg.steps:,} steps"
                         + (f" (**stopped by its {cfg.budget_s:g} s budget**)" if cut else ""))
        if not parts:
            continue
        rec = recorded_check(collect_rows(run)[2])
        note = "" if rec is None else (f"; reconstruction ratio {rec.ratio_text}"
                                       + (" (**X' no closer to X than the mean image**)" if rec.poor else ""))
        out.append(SeedSchedule(f"- seed {seed}: " + ", ".join(parts) + note, any_cut, rec))
    return out


def schedule_lines(seed_runs: Sequence[tuple[int, RunLayout]]) -> list[str]:
    """One markdown bullet per seed: the steps its GAN and Gen^-1 trained of their configured steps, saying where a
    wall-clock budget cut the schedule (the seeds then differ in more than the seed), and its reconstruction
    ratio."""
    return [s.line for s in _seed_schedules(seed_runs)]


def render_sweep_markdown(variants: Sequence[VariantSummary], options: SweepOptions, dataset: str,
                          schedules: Sequence[SeedSchedule] = ()) -> str:
    """``RUN_DIR/table4.md`` of a sweep: mean ± sd [min, max] per variant and metric, the paper's beside, and
    each seed's schedule (``schedules``)."""
    seeds = _seed_list(options.seeds)
    overrides = ", ".join(f"`{o}`" for o in options.overrides) or "none"
    lines = [
        f"# Table IV over seeds {seeds}",
        "",
        f"Dataset: `{dataset}`. Profile `{options.profile}`; overrides: {overrides}. Written "
        f"{datetime.now(UTC).isoformat(timespec='seconds')}.",
        "",
        "Each seed K is a complete run in `seed-K/` (its own `table4.md`, model cards and figures); the seeds "
        "differ only in the training seed (the config's `seed`): the test split and its labeled set are the same. "
        "GO is the positive class (precision, recall and F1 are those of GO).",
        "",
        "Each cell is **mean ± standard deviation [min, max]** over the n seeds that have the variant; the "
        "standard deviation is the **sample** one (ddof = 1), and a single seed shows its value alone. No seed is "
        "singled out: read the spread, not the best run. The paper's columns hold its Table IV figure for the "
        "row the variant reproduces, on the paper's own data.",
        "",
    ]
    head = ["Variant", "Table IV row", "n"]
    align = ["---", "---", "---:"]
    for metric, title in _SHOWN:
        head.append(title)
        align.append("---:")
        if metric not in ("recall_no_go", "auroc"):  # the paper reports neither
            head.append("paper")
            align.append("---:")
    lines += ["| " + " | ".join(head) + " |", "|" + "|".join(align) + "|"]
    for v in variants:
        n = max((m.n for m in v.metrics), default=0)
        cells = [f"`{v.variant}`", v.paper_row.label if v.paper_row else "– (none)", str(n)]
        for metric, _ in _SHOWN:
            m = v.metric(metric)
            cells.append(_cell(m))
            if metric not in ("recall_no_go", "auroc"):
                cells.append(_paper_value(v.paper_row, metric))
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "`table4.parquet` holds every metric (batched Hz too) with n, the seeds, mean, standard deviation "
        "(ddof = 1), min, max and the paper's figure, one row per variant and metric.",
        "",
    ]
    if schedules:
        lines += ["## Schedule per seed", "", *(sc.line for sc in schedules), ""]
        if any(sc.reconstruction is not None for sc in schedules):
            lines += ["The reconstruction ratio is R_s of X - Gen(Gen^-1(X)) over R_s of X less the mean image, on the "
                      "train positives no stage trained on (`training/reconstruction.py`): at 1 or more the "
                      "reconstruction carries nothing beyond the average view, and the unsupervised rows cannot "
                      "mean what the paper's do.", ""]
        if any(sc.cut for sc in schedules):
            lines += ["A wall-clock budget ended a stage before its steps on this machine, so those seeds trained "
                      "less than the profile's schedule and the spread above is partly the machine's: re-run with "
                      "`--set gan.budget_s=0 --set invgen.budget_s=0` for the full schedule.", ""]
    lines += [
        "## The paper's figures",
        "",
        f"Source: {PAPER_SOURCE}. Rates are fractions here (94.25 % is 0.9425). Its Hz is per image (beside our "
        f"batch-1 rate) and its MB its GPU memory (beside our peak memory). {PAPER_NOTE}",
        "",
    ]
    return "\n".join(lines)


def _paper_value(paper: PaperRow | None, metric: str) -> str:
    value = paper.value(metric) if paper else None
    if value is None:
        return "–"
    return f"{value:g}" if metric in ("hz_batch1", "peak_mem_mb") else f"{value:.4f}"
