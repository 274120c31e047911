"""Building folds: each building a test building once, validation buildings apart, a fold's own dataset."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.curation.split import load_split
from tests.factories import FactoryDataset, make_dataset
from training.cli import app
from training.errors import ConfigError
from training.folds import fold_dataset, plan_folds, prepare_fold

NAMES = [f"b{i:02d}" for i in range(12)]


def test_every_building_is_a_test_building_in_exactly_one_fold_and_never_trained_on_there() -> None:
    folds = plan_folds(NAMES, 3, val_per_fold=1, seed=0)
    tests = [b for f in folds for b in f.test]
    assert sorted(tests) == NAMES
    for f in folds:
        assert len(f.test) == 4 and len(f.val) == 1
        assert not set(f.test) & set(f.train) and not set(f.val) & set(f.train) and not set(f.val) & set(f.test)
        assert sorted([*f.test, *f.val, *f.train]) == NAMES
    assert plan_folds(NAMES, 3, seed=0) == folds  # fixed by the seed
    assert plan_folds(NAMES, 3, seed=1) != folds


def test_bad_fold_counts_are_refused() -> None:
    with pytest.raises(ConfigError, match="at least 2"):
        plan_folds(NAMES, 1)
    with pytest.raises(ConfigError, match="at most 3"):
        plan_folds(["a", "b", "c"], 4)
    with pytest.raises(ConfigError, match="no train building"):
        plan_folds(["a", "b"], 2, val_per_fold=1)


def test_a_fold_has_its_own_dataset_split_and_labels(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    (fold, *_rest) = plan_folds(list(gonet_dataset.buildings), 3, val_per_fold=1)
    data = prepare_fold(gonet_dataset.layout, fold, tmp_path / "fold-0" / "dataset", labels=None, split_seed=0,
                        positives=10, negatives=10)
    info = load_split(data.layout)
    assert info.test_buildings == fold.test and info.val_buildings == fold.val
    assert info.train_buildings == fold.train
    assert data.layout.labeled("test").exists() and data.layout.labeled("val").exists()
    # the source dataset is untouched: its own split and labels stay
    assert load_split(gonet_dataset.layout).test_buildings == ("gamma",)
    src_img = next(gonet_dataset.layout.images_root.rglob("*.png"))
    dst_img = data.layout.root / src_img.relative_to(gonet_dataset.layout.root)
    assert dst_img.stat().st_ino == src_img.stat().st_ino  # images are hard links, not copies
    again = fold_dataset(gonet_dataset.layout, tmp_path / "fold-0" / "dataset")  # kept as it is
    assert load_split(again).fingerprint == info.fingerprint


def test_a_fold_split_gives_the_asked_count_of_calibration_recordings(tmp_path: Path) -> None:
    source = make_dataset(tmp_path / "ds", buildings=("alpha", "beta", "gamma", "delta"), recordings_per_building=3,
                          frames_per_recording=30)
    (fold, *_rest) = plan_folds(list(source.buildings), 2, val_per_fold=1)
    data = prepare_fold(source.layout, fold, tmp_path / "fold-0" / "dataset", labels=None, split_seed=0,
                        positives=3, negatives=2, calibration_recordings=2)
    plan = load_split(data.layout).calibration
    assert plan is not None and plan.recordings == 2
    held = (*fold.test, *fold.val)
    assert {b.building: len(b.calibration_recordings) for b in plan.buildings} == dict.fromkeys(held, 2)
    default = prepare_fold(source.layout, fold, tmp_path / "fold-0b" / "dataset", labels=None, split_seed=0,
                           positives=3, negatives=2)
    plan = load_split(default.layout).calibration
    assert plan is not None and plan.recordings is None
    assert {len(b.calibration_recordings) for b in plan.buildings} == {1}  # one in four, at least one


def test_sweep_calibration_recordings_needs_folds(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["sweep", "--dataset", str(tmp_path / "ds"), "--out", str(tmp_path / "s"),
                                   "--seeds", "0", "--calibration-recordings", "2"])
    assert res.exit_code == 2 and "--calibration-recordings needs --folds" in res.output
