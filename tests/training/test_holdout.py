"""The FC layer's early-stopping hold-out: whole recordings, or one guarded time block of a lone recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_checkpoint
from training.data import LabeledSet, load_labeled
from training.errors import TrainingDataError
from training.holdout import holdout_split


def _train(ds: FactoryDataset) -> LabeledSet:
    return load_labeled(ds.layout, "train", 32)


def test_holdout_is_whole_recordings(gonet_dataset: FactoryDataset) -> None:
    train = _train(gonet_dataset)
    recs = np.asarray(train.recording_ids)
    assert len(set(recs)) == 2  # one recording per train building
    for seed in range(4):
        split = holdout_split(train, 0.2, seed)
        assert split.method == "recordings"
        fit_recs, val_recs = set(recs[split.fit]), set(recs[split.val])
        assert fit_recs and val_recs and not fit_recs & val_recs  # no recording on both sides
        assert set(split.val_recordings) == val_recs
        assert sorted(np.concatenate([split.fit, split.val]).tolist()) == list(range(len(train)))
        go = train.go.numpy()
        assert go[split.fit].sum() >= 2 and (~go[split.fit]).sum() >= 2
        assert "whole recording" in split.describe()
    assert holdout_split(train, 0.2, 1).val.tolist() == holdout_split(train, 0.2, 1).val.tolist()  # seeded


def test_holdout_of_a_single_recording_is_a_guarded_time_block(gonet_dataset: FactoryDataset) -> None:
    full = _train(gonet_dataset)
    first = full.recording_ids[0]
    train = full.subset([i for i, r in enumerate(full.recording_ids) if r == first])
    guard_s = 2.0
    split = holdout_split(train, 0.25, 0, guard_s=guard_s)
    assert split.method == "time block" and split.val_recordings == (first,) and split.guard_s == guard_s
    stamps = np.asarray(train.stamps_ns)
    t0, t1 = stamps[split.val].min(), stamps[split.val].max()
    # contiguous: no fit frame inside the block's time span, and none within the guard of it
    fit_t = stamps[split.fit]
    assert not ((fit_t >= t0) & (fit_t <= t1)).any()
    gap = np.minimum(np.abs(fit_t - t0), np.abs(fit_t - t1))
    assert gap.min() >= guard_s * 1e9
    assert split.dropped > 0 and split.fit.size + split.val.size + split.dropped == len(train)
    assert f"{guard_s:g} s guard" in split.describe()


def test_holdout_refuses_a_split_that_leaves_nothing_to_fit(gonet_dataset: FactoryDataset) -> None:
    full = _train(gonet_dataset)
    first = full.recording_ids[0]
    train = full.subset([i for i, r in enumerate(full.recording_ids) if r == first])
    with pytest.raises(TrainingDataError, match="two GO and two NO GO frames to fit on"):
        holdout_split(train, 0.2, 0, guard_s=1000.0)  # the guard swallows the whole recording


def test_fc_layer_was_early_stopped_on_whole_recordings(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    ckpt = load_checkpoint(RunLayout(tiny_run).checkpoint("fc-RDF"), "fc")
    assert ckpt.extra["holdout_method"] == "recordings"
    train = _train(gonet_dataset)
    held = set(ckpt.extra["holdout_recordings"])
    n_held = sum(r in held for r in train.recording_ids)
    assert 0 < n_held < len(train)
    assert ckpt.extra["n_val"] == n_held  # every frame of the held-out recording(s), and nothing else
