"""The paper's Table IV on this dataset: collect every variant's ``metrics.json`` into one table.

Every trainer and baseline writes ``RUN_DIR/<variant>/metrics.json`` with the TABLE4 columns of
:mod:`schemas.tables` (all but the ``paper_*`` ones, which live here). :func:`write_table4` reads them,
orders them as the paper does, and writes ``RUN_DIR/table4.md`` (markdown, hardware and timing method
stated, the paper's figures beside ours), ``RUN_DIR/table4.parquet`` (the TABLE4 schema) and a bar chart
of accuracy and frame rate (``RUN_DIR/figures/table4.png``).

The paper's figures, its Table IV in full, and the row each of our variants reproduces live in
:mod:`training.paper_table4`; the variants and their order in :mod:`training.variants`.
"""

from __future__ import annotations

import json
import math
import os
import platform
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from schemas.io import atomic_write_text, temp_path, write_parquet
from schemas.layout import RunLayout
from schemas.tables import TABLE4
from training.chance import flags_of, table_flag
from training.cut_run import cut_title, cuts_of, smoke_alert
from training.errors import RunError
from training.paper_table4 import NO_PAPER_ROW, PAPER_NOTE, PAPER_ROW_OF, PAPER_SOURCE
from training.reconstruction import ReconstructionCheck, recorded_check
from training.variants import (
    ANOGAN,
    CANONICAL_ROWS,
    CANONICAL_VARIANTS,
    NEAR_UNSUPERVISED,
    RECONSTRUCTOR,
    RESNET,
    TRIVIAL,
    UNSUPERVISED,
    VariantSpec,
)

_REQUIRED = ("accuracy", "precision", "recall", "f1", "recall_go", "recall_no_go", "n_test")
_OPTIONAL_FLOAT = ("auroc", "hz_batch1", "hz_batched", "peak_mem_mb")


@dataclass(frozen=True)
class Table4Row:
    """One variant's row: the TABLE4 columns."""

    variant: str
    method: str
    features: str
    accuracy: float
    precision: float
    recall: float
    f1: float
    recall_go: float
    recall_no_go: float
    auroc: float | None
    hz_batch1: float | None
    hz_batched: float | None
    peak_mem_mb: float | None
    n_test: int
    paper_accuracy: float | None
    notes: str | None
    paper_recall: float | None = None
    paper_precision: float | None = None
    paper_f1: float | None = None
    paper_hz: float | None = None
    paper_mb: float | None = None
    paper_row: str | None = None
    chance_flag: str | None = None  # training.chance.table_flag: the held-out buildings it is no better than chance on


@dataclass(frozen=True)
class Table4Report:
    """What :func:`write_table4` wrote, and which canonical variants had no metrics yet."""

    rows: tuple[Table4Row, ...]
    missing: tuple[str, ...]
    markdown: Path
    parquet: Path
    figure: Path
    hardware: str


def describe_hardware() -> str:
    """A one-line description of this machine: CPU model, cores, threads, GPU (if any), torch version."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    parts = [f"CPU {cpu}, {cores} cores available"]
    try:
        import torch

        parts.append(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
        if torch.cuda.is_available():
            parts.append(f"GPU {torch.cuda.get_device_name(0)}")
        else:
            parts.append("no GPU")
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    parts.append(f"Python {platform.python_version()} on {platform.system()} {platform.release()}")
    return "; ".join(parts)


def _float_or_none(value: Any, path: Path, key: str) -> float | None:
    if value is None:
        return None
    try:
        out = float(value)
    except (TypeError, ValueError) as err:
        raise RunError(path, f"{key} is {value!r}, not a number", "re-run the variant's evaluation") from err
    return None if math.isnan(out) else out


def read_metrics(path: Path, spec: VariantSpec | None = None) -> Table4Row:
    """Read one ``metrics.json`` into a :class:`Table4Row`.

    Args:
        path: ``RUN_DIR/<variant>/metrics.json``.
        spec: the canonical row, used where the file lacks ``method`` or ``features``.

    Raises:
        RunError: the file is unreadable, not a JSON object, or lacks a required key.
    """
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise RunError(path, f"cannot read metrics ({err})", "re-run the variant's evaluation") from err
    except json.JSONDecodeError as err:
        raise RunError(path, f"not valid JSON ({err.msg}, line {err.lineno})",
                       "delete it and re-run the variant's evaluation") from err
    if not isinstance(raw, dict):
        raise RunError(path, "metrics are not a JSON object", "delete it and re-run the variant's evaluation")
    missing = [k for k in _REQUIRED if raw.get(k) is None]
    if missing:
        raise RunError(path, f"missing metrics: {', '.join(missing)}", "re-run the variant's evaluation")
    variant = str(raw.get("variant") or path.parent.name)
    method = str(raw.get("method") or (spec.method if spec else "other"))
    features = str(raw.get("features") or (spec.features if spec else ""))
    required = {k: _float_or_none(raw[k], path, k) for k in _REQUIRED if k != "n_test"}
    optional = {k: _float_or_none(raw.get(k), path, k) for k in _OPTIONAL_FLOAT}
    try:
        n_test = int(raw["n_test"])
    except (TypeError, ValueError) as err:
        raise RunError(path, f"n_test is {raw['n_test']!r}, not an integer", "re-run the evaluation") from err
    notes = raw.get("notes")
    paper = PAPER_ROW_OF.get(variant)
    return Table4Row(
        variant=variant,
        method=method,
        features=features,
        accuracy=float(required["accuracy"] or 0.0),
        precision=float(required["precision"] or 0.0),
        recall=float(required["recall"] or 0.0),
        f1=float(required["f1"] or 0.0),
        recall_go=float(required["recall_go"] or 0.0),
        recall_no_go=float(required["recall_no_go"] or 0.0),
        auroc=optional["auroc"],
        hz_batch1=optional["hz_batch1"],
        hz_batched=optional["hz_batched"],
        peak_mem_mb=optional["peak_mem_mb"],
        n_test=n_test,
        paper_accuracy=paper.accuracy if paper else None,
        notes=str(notes) if notes else None,
        paper_recall=paper.recall if paper else None,
        paper_precision=paper.precision if paper else None,
        paper_f1=paper.f1 if paper else None,
        paper_hz=paper.hz if paper else None,
        paper_mb=paper.mb if paper else None,
        paper_row=paper.label if paper else None,
        chance_flag=table_flag(flags_of(raw)),
    )


def collect_rows(run_layout: RunLayout) -> tuple[list[Table4Row], list[str], list[dict[str, Any]]]:
    """Every variant with a ``metrics.json``, in canonical order, then any other variants by name.

    Returns:
        The rows, the canonical variants that have no metrics yet, and the raw metrics dicts (same order).
    """
    rows: list[Table4Row] = []
    raws: list[dict[str, Any]] = []
    missing: list[str] = []
    for spec in CANONICAL_ROWS:
        path = run_layout.metrics(spec.variant)
        if path.is_file():
            rows.append(read_metrics(path, spec))
            raws.append(_raw(path))
        else:
            missing.append(spec.variant)
    if run_layout.root.is_dir():
        known = set(CANONICAL_VARIANTS)
        for child in sorted(run_layout.root.iterdir()):
            if child.is_dir() and child.name not in known and (child / "metrics.json").is_file():
                rows.append(read_metrics(child / "metrics.json"))
                raws.append(_raw(child / "metrics.json"))
    return rows, missing, raws


def _raw(path: Path) -> dict[str, Any]:
    data = json.loads(path.read_text(encoding="utf-8"))
    return data if isinstance(data, dict) else {}


def _fmt(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _fmt_hz(value: float | None) -> str:
    if value is None:
        return "–"
    if value < 10:
        return f"{value:.3g}"  # AnoGAN's search runs below 1 Hz: keep its digits
    return f"{value:.1f}" if value < 1000 else f"{value:.0f}"


def _fmt_paper(value: float | None) -> str:
    """A paper rate as printed there (94.25 % -> 0.9425): four digits, so nothing is rounded away."""
    return "–" if value is None else f"{value:.4f}"


def _fmt_plain(value: float | None) -> str:
    """Hz and MB as the paper prints them (0.127, 102.381, 1357)."""
    return "–" if value is None else f"{value:g}"


def paper_comparison(rows: list[Table4Row]) -> list[str]:
    """Markdown lines: every row of the paper's Table IV, our variant for it, and our figures beside the paper's."""
    ours = {r.variant: r for r in rows}
    lines = [
        "## The paper's Table IV beside ours",
        "",
        f"Source: {PAPER_SOURCE}. Rates are fractions here (the paper prints percent: 94.25 % is 0.9425); "
        "\"ours\" is this run (– where the variant has not run).",
        "",
        "| Table IV row | Variant | Accuracy: paper | ours | Recall GO: paper | ours | Precision: paper | ours "
        "| F1: paper | ours | Hz: paper | ours (batch 1) | MB: paper | ours (peak) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for variant, p in PAPER_ROW_OF.items():
        r = ours.get(variant)
        lines.append("| " + " | ".join([
            _cell(p.label), f"`{variant}`",
            _fmt_paper(p.accuracy), _fmt(r.accuracy if r else None),
            _fmt_paper(p.recall), _fmt(r.recall if r else None),
            _fmt_paper(p.precision), _fmt(r.precision if r else None),
            _fmt_paper(p.f1), _fmt(r.f1 if r else None),
            _fmt_plain(p.hz), _fmt_hz(r.hz_batch1 if r else None),
            _fmt_plain(p.mb), _fmt(r.peak_mem_mb if r else None, 0),
        ]) + " |")
    extra = [f"`{v}`" for v in NO_PAPER_ROW] + [f"`{r.variant}`" for r in rows
                                                 if r.variant not in PAPER_ROW_OF and r.variant not in NO_PAPER_ROW]
    lines += ["", f"No Table IV row: {', '.join(extra)}. {PAPER_NOTE}", ""]
    return lines


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(rows: list[Table4Row], missing: list[str], hardware: str, timing: list[str],
                    dataset: str | None, reconstruction: ReconstructionCheck | None = None,
                    cuts: list[str] | None = None, profile: str = "") -> str:
    """The Table IV markdown: table, hardware, timing method, paper sources and footnotes; ``reconstruction`` (the
    run's reconstruction check) adds a warning when the backbone does not reconstruct; ``cuts`` (the stages a
    budget cut) and the smoke ``profile`` go in the title; a row no better than chance on a held-out building
    is flagged in its notes and listed under the table."""
    lines = [f"# Table IV on this dataset{cut_title(cuts or [])}"
             f"{' (SMOKE PROFILE: THESE FIGURES MEAN NOTHING)' if smoke_alert(profile) else ''}", ""]
    if dataset:
        lines += [f"Dataset: `{dataset}`.", ""]
    lines += [
        f"Written {datetime.now(UTC).isoformat(timespec='seconds')}. GO is the positive class (precision, "
        "recall and F1 are those of GO); accuracy and both per-class recalls on the test split's `labeled` set "
        "(or the subset stated in the notes).",
        "",
        "| Method | Features | Variant | Accuracy | Paper accuracy | Precision | Recall | F1 | Recall GO "
        "| Recall NO GO | AUROC | Hz (batch 1) | Hz (batched) | Peak MB | n test | Notes |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            "| " + " | ".join([
                _cell(r.method), _cell(r.features), f"`{r.variant}`", _fmt(r.accuracy),
                _fmt_paper(r.paper_accuracy),
                _fmt(r.precision), _fmt(r.recall), _fmt(r.f1), _fmt(r.recall_go), _fmt(r.recall_no_go),
                _fmt(r.auroc), _fmt_hz(r.hz_batch1), _fmt_hz(r.hz_batched), _fmt(r.peak_mem_mb, 0),
                str(r.n_test), _cell((f"**{r.chance_flag}** " if r.chance_flag else "") + (r.notes or "")),
            ]) + " |"
        )
    lines.append("")
    flagged = [r for r in rows if r.chance_flag]
    if flagged:
        lines += ["> **WARNING: no better than chance on a held-out building** (AUROC below 0.5, one class for 95 % "
                  "or more of its frames, or a ranking that inverts against the hold-out recording): "
                  + "; ".join(f"`{r.variant}` {(r.chance_flag or '').removeprefix('CHANCE: ')}" for r in flagged)
                  + ".", ""]
    warnings = [r for r in rows if r.notes and "RANDOM INIT" in r.notes]
    for r in warnings:
        lines += [f"> **WARNING: `{r.variant}` ran from RANDOM INITIALISATION, not ImageNet weights:** its row "
                  "is not the paper's ImageNet-feature baseline. Give `--resnet-weights-50/152 FILE` to fix.", ""]
    if reconstruction is not None and reconstruction.poor:
        rc = reconstruction
        lines += [f"> **WARNING: the GAN and Gen^-1 do not reconstruct:** R_s of X - X' is {rc.r_s:.4f} on {rc.n} "
                  f"unseen train positives against {rc.mean_image_r_s:.4f} for their mean image (ratio "
                  f"{rc.ratio_text}), so the "
                  "unsupervised rows (and R and D) measure distance from the average view, not novelty. Train "
                  "longer (`--set gan.budget_s=0 --set invgen.budget_s=0`, more steps, or the paper profile on a "
                  "GPU).", ""]
    if missing:
        lines += [f"Not run yet: {', '.join(f'`{m}`' for m in missing)}.", ""]
    lines += ["## Hardware", "", hardware, "", "## Timing method", ""]
    lines += [f"- {t}" for t in timing]
    lines += ["", *paper_comparison(rows)]
    return "\n".join(lines)


_DEFAULT_TIMING = (
    "Hz (batch 1): images per second of the whole feed-forward pipeline (image in, GO probability out), one "
    "image at a time, after warm-up; Hz (batched): the same in batches. Wall-clock time on the hardware above.",
    "Peak MB: peak memory of the pipeline during the timed runs, as measured by the evaluation.",
    "AnoGAN has no feed-forward pipeline: its Hz is images per second of the full z search (steps stated in "
    "its notes).",
)


def _timing_lines(raws: list[dict[str, Any]]) -> list[str]:
    seen: list[str] = []
    for raw in raws:
        t = raw.get("timing_method")
        if isinstance(t, str) and t and t not in seen:
            seen.append(t)
    return seen or list(_DEFAULT_TIMING)


def _hardware(raws: list[dict[str, Any]]) -> str:
    found = sorted({str(raw["hardware"]) for raw in raws if raw.get("hardware")})
    if not found:
        return describe_hardware() + " (this machine, at the time the table was written)."
    if len(found) == 1:
        return found[0]
    return "Rows were measured on different machines: " + " / ".join(found)


def plot_table4(rows: list[Table4Row], path: Path) -> None:
    """Bar chart of accuracy (with the paper's where known) and frame rate, one bar group per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    names = [r.variant for r in rows]
    x = list(range(len(rows)))
    fig, (ax_acc, ax_hz) = plt.subplots(2, 1, figsize=(max(8.0, 0.6 * len(rows) + 3), 7.5), sharex=True)
    colours = {NEAR_UNSUPERVISED: "tab:green", UNSUPERVISED: "tab:olive", ANOGAN: "tab:purple",
               RESNET: "tab:blue", TRIVIAL: "tab:gray", RECONSTRUCTOR: "tab:brown"}
    ax_acc.bar(x, [r.accuracy for r in rows], color=[colours.get(r.method, "tab:orange") for r in rows],
               label="ours")
    px = [i for i, r in enumerate(rows) if r.paper_accuracy is not None]
    if px:
        ax_acc.scatter(px, [rows[i].paper_accuracy or 0.0 for i in px], marker="D", color="black", zorder=3,
                       label="paper (its own data)")
        ax_acc.legend(loc="lower right")
    ax_acc.axhline(0.5, color="black", lw=0.6, ls=":")
    ax_acc.set_ylim(0, 1)
    ax_acc.set_ylabel("test accuracy")
    ax_acc.set_title("Table IV: accuracy and frame rate per variant")
    width = 0.4
    b1 = [r.hz_batch1 or 0.0 for r in rows]
    bb = [r.hz_batched or 0.0 for r in rows]
    ax_hz.bar([i - width / 2 for i in x], b1, width, label="batch 1", color="tab:cyan")
    ax_hz.bar([i + width / 2 for i in x], bb, width, label="batched", color="tab:blue")
    if any(v > 0 for v in b1 + bb):
        ax_hz.set_yscale("log")
    ax_hz.set_ylabel("frames per second (Hz)")
    ax_hz.legend(loc="upper right")
    ax_hz.set_xticks(x)
    ax_hz.set_xticklabels(names, rotation=45, ha="right")
    fig.tight_layout()
    tmp = temp_path(path)
    fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    os.replace(tmp, path)


def write_table4(run_layout: RunLayout, dataset: str | None = None) -> Table4Report:
    """Collect every ``RUN_DIR/<variant>/metrics.json`` into Table IV (markdown, Parquet, bar chart).

    Args:
        run_layout: the run directory.
        dataset: optional dataset name or path, stated in the markdown.

    Returns:
        The rows written, the canonical variants still missing and the paths written.

    Raises:
        RunError: no variant has metrics yet, or a ``metrics.json`` is malformed.
    """
    rows, missing, raws = collect_rows(run_layout)
    if not rows:
        raise RunError(run_layout.root, "no RUN_DIR/<variant>/metrics.json found",
                       "train and evaluate at least one variant first (gonogo-train all / ablation)")
    hardware = _hardware(raws)
    profiles = {str(raw.get("profile")) for raw in raws if raw.get("profile")}
    md = render_markdown(rows, missing, hardware, _timing_lines(raws), dataset, recorded_check(raws), cuts_of(raws),
                         "smoke" if "smoke" in profiles else "")
    atomic_write_text(run_layout.table4_md, md)
    table = TABLE4.from_rows([asdict(r) for r in rows], run_layout.table4_parquet)
    write_parquet(TABLE4, table, run_layout.table4_parquet)
    figure = run_layout.figure("table4")
    plot_table4(rows, figure)
    return Table4Report(
        rows=tuple(rows), missing=tuple(missing), markdown=run_layout.table4_md,
        parquet=run_layout.table4_parquet, figure=figure, hardware=hardware,
    )
