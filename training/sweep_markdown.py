"""The markdown of a seed sweep (``RUN_DIR/table4.md`` of `gonogo-train sweep --seeds`): mean ± sd [min, max] per
variant and metric, the paper's figures beside, and each seed's schedule."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from schemas.layout import RunLayout
from training.checkpoint import load_checkpoint
from training.loop import budget_cut
from training.paper_table4 import PAPER_NOTE, PAPER_SOURCE, PaperRow
from training.reconstruction import ReconstructionCheck, recorded_check
from training.table4 import collect_rows

if TYPE_CHECKING:
    from training.sweep_records import MetricSummary, SweepOptions, VariantSummary

#: What the markdown table shows of SWEEP_METRICS (all of them are in the Parquet file), with their headings.
_SHOWN = (("accuracy", "Accuracy"), ("recall_go", "Recall GO"), ("recall_no_go", "Recall NO GO"),
          ("precision", "Precision"), ("f1", "F1"), ("auroc", "AUROC"), ("hz_batch1", "Hz (batch 1)"),
          ("peak_mem_mb", "Peak MB"))


def _seed_list(seeds: Sequence[int]) -> str:
    return ", ".join(str(s) for s in seeds)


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
