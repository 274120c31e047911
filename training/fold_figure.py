"""The picture of a building-level cross-validation: ``RUN_DIR/figures/buildings.png``.

One column per held-out test building, sorted by the main variant's accuracy. The top panel gives each variant's
accuracy at the cut rule chosen for it on the validation buildings, the lower panel the AUROC. Each seed is a
small dot and the mean over seeds a marker. Dashed lines mark the issue's floor (0.75), its target mean (0.90) and
chance (0.5). A user sees at a glance which buildings a model fails on and whether the failure is the ranking (low
AUROC) or the cut (high AUROC, low accuracy).
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from training.figures import save_png
from training.fold_table import FLOOR, BuildingScore, choose_rules

# the variants drawn, in this order, where the sweep scored them
DRAWN = ("fc-RDF", "ens-fc-RDF", "fc-RF", "trivial", "unsup-RD", "ens-unsup-RD", "recon-pca", "recon-mean")
MARKERS = ("o", "D", "s", "*", "v", "^", "x", "+")
TARGET = 0.90
BUILDINGS_FIGURE = "buildings"  # RunLayout.figure(BUILDINGS_FIGURE): RUN_DIR/figures/buildings.png


def _per_building(scores: Sequence[BuildingScore], variant: str, rule: str,
                  attr: str) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for s in scores:
        if s.variant == variant and s.rule == rule and s.split == "test":
            v = getattr(s, attr)
            if v is not None:
                out.setdefault(s.building, []).append(float(v))
    return out


def buildings_figure(path: Path, scores: Sequence[BuildingScore], title: str) -> Path | None:
    """Draw the figure (see the module docstring) and write it atomically. Returns None, and writes nothing,
    when no drawn variant has a test building."""
    chosen = choose_rules(scores)
    variants = [v for v in DRAWN if v in chosen and _per_building(scores, v, chosen[v][0], "accuracy")]
    if not variants:
        return None
    main = _per_building(scores, variants[0], chosen[variants[0]][0], "accuracy")
    order = sorted(main, key=lambda b: (statistics.fmean(main[b]), b))
    order += sorted({s.building for s in scores if s.split == "test"} - set(order))
    x_of = {b: i for i, b in enumerate(order)}
    fig, axes = plt.subplots(2, 1, figsize=(max(6.0, 0.45 * len(order) + 2.5), 6.5), sharex=True)
    width = 0.7 / len(variants)
    for k, variant in enumerate(variants):
        rule = chosen[variant][0]
        offset = (k - (len(variants) - 1) / 2) * width
        for ax, attr in zip(axes, ("accuracy", "auroc"), strict=True):
            values = _per_building(scores, variant, rule, attr)
            if not values:
                continue
            xs = [x_of[b] + offset for b in values]
            style = DRAWN.index(variant)  # the same colour and marker for a variant in every figure
            colour = f"C{style}"
            for xb, vals in zip(xs, values.values(), strict=True):
                ax.scatter([xb] * len(vals), vals, s=8, color=colour, alpha=0.4, linewidths=0)
            means = [statistics.fmean(v) for v in values.values()]
            overall = statistics.fmean(means)
            label = f"{variant} ({rule}): mean {overall:.3f}, min {min(min(v) for v in values.values()):.3f}"
            ax.scatter(xs, means, s=28, color=colour, marker=MARKERS[style], label=label)
    for ax, name in zip(axes, ("accuracy at the chosen cut", "AUROC"), strict=True):
        ax.axhline(0.5, color="grey", lw=0.8, ls=":")
        ax.axhline(FLOOR, color="firebrick", lw=0.8, ls="--")
        ax.axhline(TARGET, color="darkgreen", lw=0.8, ls="--")
        ax.set_ylabel(name)
        ax.set_ylim(0.0, 1.02)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title(title, fontsize=9)
    axes[1].set_xticks(range(len(order)), [b.removeprefix("building_") for b in order], rotation=90, fontsize=8)
    axes[1].set_xlabel("held-out test building (each scored by the fold that never saw it)")
    return save_png(fig, path)
