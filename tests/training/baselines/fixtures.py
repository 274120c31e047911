"""Helpers of the baseline / ablation tests (the datasets and the tiny GONet run are the training conftest's
session fixtures ``gonet_dataset``, ``tiny_run`` and ``run_copy``)."""

from __future__ import annotations

from pathlib import Path

from tests.factories import FactoryDataset
from tests.training.gonet_fixtures import TINY
from training.baselines.common import BaselineInputs
from training.config import TrainConfig, resolve_config
from training.data import load_labeled
from training.run import open_run
from training.runtime import make_runtime


def tiny_config(extra: tuple[str, ...] = ()) -> TrainConfig:
    """The GONet trainers' tiny test config (32x32, a few steps), in float32 for reproducible numbers."""
    return resolve_config("cpu", [*TINY, "precision=fp32", *extra])


def baseline_inputs(ds: FactoryDataset, run_dir: Path, config: TrainConfig | None = None) -> BaselineInputs:
    """Open (or reopen) a run on ``ds`` and load both labeled sets (stored 128x128) as a baseline's inputs."""
    cfg = config or tiny_config()
    ctx = open_run(ds.layout.root, run_dir, cfg)
    return BaselineInputs(run=ctx.run, config=cfg, runtime=make_runtime(cfg.device, cfg.precision, cfg.threads),
                          train=load_labeled(ds.layout, "train"), test=load_labeled(ds.layout, "test"),
                          dataset=ds.layout.root)
