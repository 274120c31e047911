"""The records of a seed sweep that :mod:`training.sweep` computes and :mod:`training.sweep_markdown` renders:
what the sweep was asked to do, and each variant's metrics over the seeds (a module of their own, so the two
import it and not each other)."""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path

from training.paper_table4 import PaperRow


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
