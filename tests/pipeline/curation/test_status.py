# ruff: noqa: F811  (pytest fixtures imported from sets_fixtures are parameters here)
"""`status`: per building before a split, per split after, with labels and Cohen's kappa."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rich.console import Console

from pipeline.cli.status_view import render_status
from pipeline.curation.sets import read_queue
from pipeline.curation.split import make_split
from pipeline.curation.status import dataset_status
from pipeline.labels.store import LabelStore
from tests.factories import FactoryDataset, make_dataset
from tests.pipeline.sets_fixtures import ds, held, held_template, template  # noqa: F401

SPLIT_KEYS = {"frames", "auto_positive", "positives_selected", "hand_go", "hand_no_go", "unsure",
              "candidates_remaining", "target_positives", "target_negatives", "annotators", "kappa"}


def _text(status: dict[str, object]) -> str:
    console = Console(width=200, record=True)
    console.print(render_status(status))
    return console.export_text()


def test_dataset_status_before_split_has_buildings_only(ds: FactoryDataset) -> None:
    status = dataset_status(ds.layout)
    assert status["buildings"] == {b: {"frames": 60, "auto_positive": 12, "recordings": 1, "hand_labelled": 0,
                                       "cmd_vel_recordings": 0, "cmd_vel_frames": 0}
                                   for b in ("alpha", "beta", "gamma")}
    assert status["splits"] == {} and status["split"] is None
    json.dumps(status)
    assert "no split yet" in _text(status)


def test_dataset_status_after_split_counts_labels_and_kappa(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=10, negatives=4)
    store = LabelStore(ds.layout.labels_db)
    queue = read_queue(ds.layout, "train", "candidates")
    positives = read_queue(ds.layout, "train", "positives")
    ann = ["go", "go", "no_go", "no_go", "go", "unsure", "go", "no_go", "go", "go"]
    bob = ["go", "no_go", "no_go", "no_go", "go", "go", "go", "go", "go", "no_go"]
    for f, a in zip(queue, ann, strict=False):
        store.add(f, a, "ann")
    for f, b in zip(queue, bob, strict=False):
        store.add(f, b, "bob")
    store.add(positives[0], "no_go", "ann")  # a rejected positive
    store.add(queue[11], "go", "carl")  # a third annotator without overlap with ann
    status = dataset_status(ds.layout)
    train = status["splits"]["train"]  # type: ignore[index]
    assert set(train) >= SPLIT_KEYS
    assert train["frames"] == 120 and train["auto_positive"] == 24
    assert train["positives_selected"] == 10 and train["rejected_positives"] == 1
    assert (train["hand_go"], train["hand_no_go"], train["unsure"]) == (6, 4, 1)
    assert train["negatives_selected"] == 3
    assert train["candidates_remaining"] == len(queue) - 10
    assert train["annotators"] == ["ann", "bob", "carl"] and train["primary_annotator"] == "ann"
    assert train["kappa"] == pytest.approx(3 / 13) and train["kappa_with"] == "bob" and train["overlap"] == 10
    buildings = status["buildings"]
    assert buildings["beta"]["hand_labelled"] == 0  # type: ignore[index]
    assert buildings["alpha"]["hand_labelled"] + buildings["gamma"]["hand_labelled"] == 12  # type: ignore[index]
    test = status["splits"]["test"]  # type: ignore[index]
    assert test["kappa"] is None and test["annotators"] == [] and test["hand_go"] == 0
    assert test["candidates_remaining"] == 12
    assert status["split"]["stale"] is None  # type: ignore[index]
    text = _text(status)
    assert "0.23 (10 w/ bob)" in text and "alpha" in text and "3/4" in text
    json.dumps(status)


def test_dataset_status_flags_a_stale_split(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=10, negatives=3)
    make_dataset(ds.layout.root, buildings=("alpha", "beta", "gamma"), frames_per_recording=50)
    status = dataset_status(ds.layout)
    assert "changed since the split" in status["split"]["stale"]  # type: ignore[index]
    assert "split is stale" in _text(status)


def test_status_says_which_recordings_label_from_commanded_speed(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from pipeline.cli import app
    from tests.logfixtures import write_log

    for building, name, odom, n in (("alpha", "cmd_a.bag", False, 40), ("alpha", "odom.bag", True, 40),
                                    ("beta", "cmd_b.bag", False, 45)):  # three logs of different content
        write_log(tmp_path / "logs" / building / name, "rosbag1", n_frames=n, width=160, height=120,
                  with_odom=odom)
    runner = CliRunner(env={"COLUMNS": "200"})
    res = runner.invoke(app, ["ingest", str(tmp_path / "logs"), "--dataset", str(tmp_path / "ds"),
                              "--speed-source", "cmd_vel"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["status", "--dataset", str(tmp_path / "ds"), "--json"])
    assert res.exit_code == 0, res.output
    buildings = json.loads(res.stdout)["buildings"]
    assert buildings["alpha"]["recordings"] == 2 and buildings["alpha"]["cmd_vel_recordings"] == 1
    assert buildings["beta"]["cmd_vel_recordings"] == 1
    assert 0 < buildings["beta"]["cmd_vel_frames"] <= buildings["beta"]["frames"]
    res = runner.invoke(app, ["status", "--dataset", str(tmp_path / "ds")])
    assert res.exit_code == 0, res.output
    text = " ".join(res.stdout.split())
    frames = buildings["alpha"]["cmd_vel_frames"] + buildings["beta"]["cmd_vel_frames"]
    assert (f"2 recordings label from commanded speed (cmd_vel), not odometry: {frames:,} frames in alpha (1), "
            "beta (1); a robot pushing against a wall gets GO labels from its commands") in text


def test_dataset_status_has_a_val_split_with_the_keys_of_train_and_test(held: FactoryDataset) -> None:
    make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3)
    store = LabelStore(held.layout.labels_db)
    for f in read_queue(held.layout, "val", "candidates")[:4]:
        store.add(f, "no_go", "ann")
    status = dataset_status(held.layout)
    splits = status["splits"]
    assert isinstance(splits, dict) and list(splits) == ["train", "val", "test"]
    assert set(splits["val"]) == set(splits["train"]) == set(splits["test"]) >= SPLIT_KEYS
    val = splits["val"]
    assert val["frames"] == 120 and val["calibration_frames"] == 60 and val["calibration_auto_positive"] == 12
    assert val["auto_positive"] == 12 and val["hand_no_go"] == 4 and val["buildings"] == ["gamma"]
    assert splits["train"]["calibration_frames"] == 0
    split = status["split"]
    assert isinstance(split, dict) and split["val_buildings"] == ["gamma"]
    cal = split["calibration"]["buildings"]
    assert set(cal) == {"gamma", "delta"} and cal["gamma"]["mode"] == "recordings"
    assert len(cal["gamma"]["recordings"]) == 1 and cal["gamma"]["evaluation_frames"] == 60
    json.dumps(status)
    text = _text(status)
    assert "│ gamma    │ val   │" in text and "calibration parts" in text


def test_dataset_status_without_val_has_no_val_entry(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=3)
    status = dataset_status(ds.layout)
    assert list(status["splits"]) == ["train", "test"]  # type: ignore[call-overload]
    assert status["split"]["calibration"] is None and status["split"]["val_buildings"] == []  # type: ignore[index]
