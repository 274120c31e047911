# ruff: noqa: F811  (pytest fixtures imported from sets_fixtures are parameters here)
"""`gonogo-data split | sets | status | labels import | labels export` through the real CLI app."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from typer.testing import CliRunner, Result

from pipeline.cli import app
from pipeline.labels.store import LabelStore
from schemas.io import read_parquet
from schemas.tables import LABELED
from tests.factories import FactoryDataset
from tests.pipeline.sets_fixtures import (  # noqa: F401
    ds,
    held,
    held_template,
    template,
    truth_label,
    write_truth_csv,
)


def _run(*args: object) -> Result:
    return CliRunner(env={"COLUMNS": "200"}).invoke(app, [str(a) for a in args])


def test_cli_demo_flow_split_import_queue_sets_status(ds: FactoryDataset, tmp_path: Path) -> None:
    d = ds.layout.root
    before = _run("status", "--dataset", d, "--json")
    assert before.exit_code == 0, before.output
    assert sorted(json.loads(before.stdout)["buildings"]) == ["alpha", "beta", "gamma"]

    res = _run("split", "--dataset", d, "--test-buildings", "beta", "--test-buildings", "gamma", "--seed", "1",
               "--positives", "10", "--negatives", "3")
    assert res.exit_code == 0, res.output
    assert "test  beta, gamma: 2 recordings, 120 frames, 24 auto-positive" in res.stdout
    assert "first split of this dataset" in res.stdout

    truth = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    for split in ("train", "test"):
        res = _run("labels", "import", truth, "--dataset", d, "--annotator", "sim-truth", "--queue", split)
        assert res.exit_code == 0, res.output
        assert f"queue {split}/candidates" in res.stdout and "3/3 NO GO" in res.stdout
        # the rows past each recording's last sampled frame are reported on stderr, by value
        assert "warning: truth_labels.csv: 6 row(s) with no sampled frame within half a sampling period" in \
            res.stderr

    res = _run("sets", "--dataset", d)
    assert res.exit_code == 0, res.output
    assert "train 10/10 positives" in res.stdout and "3/3 NO GO, annotator sim-truth" in res.stdout
    for split in ("train", "test"):
        rows = read_parquet(LABELED, ds.layout.labeled(split)).to_pylist()
        neg = [r for r in rows if r["role"] == "negative"]
        assert len(neg) == 3 and all(not ds.truth[r["frame_id"]] for r in neg)  # true NO GO frames

    res = _run("status", "--dataset", d, "--json")
    status = json.loads(res.stdout)
    assert status["splits"]["test"]["hand_no_go"] == 3 and status["splits"]["train"]["annotators"] == ["sim-truth"]
    assert status["splits"]["train"]["kappa"] is None
    table = _run("status", "--dataset", d)
    assert table.exit_code == 0 and "sim-truth" in table.stdout and "train" in table.stdout


def test_cli_split_with_val_buildings_import_val_queue_sets_status(held: FactoryDataset, tmp_path: Path) -> None:
    d = held.layout.root
    res = _run("split", "--dataset", d, "--test-buildings", "delta", "--val-buildings", "gamma", "--val-buildings",
               "beta", "--positives", "5", "--negatives", "3")
    assert res.exit_code == 0, res.output
    assert "val   beta, gamma: 4 recordings, 240 frames, 24 auto-positive" in res.stdout
    assert "calibration part 120 frames (24 auto-positive), 0 guard frames dropped" in res.stdout
    truth = write_truth_csv(held, tmp_path / "truth_labels.csv")
    for split in ("train", "val", "test"):
        res = _run("labels", "import", truth, "--dataset", d, "--annotator", "sim", "--queue", split)
        assert res.exit_code == 0 and f"queue {split}/candidates" in res.stdout and "3/3 NO GO" in res.stdout
    res = _run("sets", "--dataset", d)
    assert res.exit_code == 0 and "val   5/5 positives" in res.stdout
    status = json.loads(_run("status", "--dataset", d, "--json").stdout)
    assert set(status["splits"]) == {"train", "val", "test"} and status["splits"]["val"]["hand_no_go"] == 3
    assert set(status["splits"]["val"]) == set(status["splits"]["test"])
    same = _run("split", "--dataset", d, "--test-buildings", "delta", "--val-buildings", "beta,gamma", "--positives",
                "5", "--negatives", "3")
    assert "unchanged: same inputs and seed" in same.stdout


def test_cli_split_refuses_a_building_in_test_and_val(held: FactoryDataset) -> None:
    res = _run("split", "--dataset", held.layout.root, "--test-buildings", "delta", "--val-buildings", "gamma,delta")
    assert res.exit_code == 1
    assert res.stderr == ("error: delta: building(s) given as both test and validation buildings; put each building "
                          "in only one of --test-buildings and --val-buildings\n")
    res = _run("split", "--dataset", held.layout.root, "--test-buildings", "delta", "--calibration-guard-s", "5")
    assert res.exit_code == 1 and "below the protocol's 30 s; pass 30 or more" in res.stderr


def test_cli_split_calibration_recordings_keeps_one_recording_for_evaluation(held: FactoryDataset) -> None:
    d = held.layout.root
    res = _run("split", "--dataset", d, "--test-buildings", "delta", "--val-buildings", "gamma",
               "--calibration-recordings", "3", "--positives", "5", "--negatives", "3")
    assert res.exit_code == 0, res.output
    # two recordings a building: one goes to calibration (60 frames), the other stays for evaluation
    assert res.stdout.count("calibration part 60 frames (12 auto-positive), 0 guard frames dropped") == 2
    assert res.stdout.count("queues from the rest (1 of 2 recordings given whole)") == 2
    doc = json.loads(held.layout.split_json.read_text())
    assert doc["calibration"]["calibration_recordings"] == 3
    res = _run("split", "--dataset", d, "--test-buildings", "delta", "--calibration-recordings", "2")
    assert res.exit_code == 1 and "sets aside no calibration part" in res.stderr
    res = _run("split", "--dataset", d, "--test-buildings", "delta", "--val-buildings", "gamma",
               "--calibration-recordings", "0")
    assert res.exit_code == 2


def test_cli_labels_export_import_round_trip(ds: FactoryDataset, tmp_path: Path) -> None:
    d = ds.layout.root
    store = LabelStore(ds.layout.labels_db)
    ids = sorted(ds.truth)[:6]
    for f in ids:
        store.add(f, truth_label(ds.truth[f]), "ann")
    out = tmp_path / "labels.parquet"
    res = _run("labels", "export", "--dataset", d, "--out", out)
    assert res.exit_code == 0 and "wrote 6 current labels" in res.stdout
    events = tmp_path / "events.csv"
    assert "wrote 6 events" in _run("labels", "export", "--dataset", d, "--out", events, "--events").stdout
    assert len(list(csv.DictReader(events.open()))) == 6
    res = _run("labels", "import", out, "--dataset", d, "--annotator", "copy")
    assert res.exit_code == 0, res.output
    assert "6 labels written" in res.stdout
    assert {f: e.label for f, e in store.current_for("copy").items()} == \
        {f: e.label for f, e in store.current_for("ann").items()}


def test_cli_split_unknown_building_is_one_error_line(ds: FactoryDataset) -> None:
    res = _run("split", "--dataset", ds.layout.root, "--test-buildings", "beta,delta")
    assert res.exit_code == 1
    assert res.stderr == ("error: delta: unknown building(s) (known: alpha, beta, gamma); "
                          "pass names from the known buildings\n")


def test_cli_split_missing_option_is_a_usage_error(ds: FactoryDataset) -> None:
    res = _run("split", "--dataset", ds.layout.root)
    assert res.exit_code == 2 and "--test-buildings" in res.output


def test_cli_commands_refuse_a_non_dataset(tmp_path: Path) -> None:
    for args in (["split", "--test-buildings", "a"], ["sets"], ["status"], ["labels", "export", "--out", "x.csv"]):
        res = _run(*args, "--dataset", tmp_path)
        assert res.exit_code == 1, args
        assert res.stderr.startswith(f"error: {tmp_path}: not a GoNoGo dataset (no dataset.json); "), args


def test_cli_sets_before_split(ds: FactoryDataset) -> None:
    res = _run("sets", "--dataset", ds.layout.root)
    assert res.exit_code == 1
    assert res.stderr == f"error: {ds.layout.root}: no split yet; run `gonogo-data split` first\n"


def test_cli_labels_import_errors(ds: FactoryDataset, tmp_path: Path) -> None:
    d = ds.layout.root
    res = _run("labels", "import", tmp_path / "missing.csv", "--dataset", d, "--annotator", "a")
    assert res.exit_code == 1 and "label file not found; check the path" in res.stderr
    truth = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    _run("split", "--dataset", d, "--test-buildings", "beta", "--positives", "5", "--negatives", "2")
    res = _run("labels", "import", truth, "--dataset", d, "--annotator", "a", "--queue", "val")
    assert res.exit_code == 1
    assert res.stderr == ("error: val: this dataset's split has no validation buildings; re-run `gonogo-data split` "
                          "with --val-buildings B (labels are kept)\n")
    res = _run("labels", "import", truth, "--dataset", d, "--annotator", "a", "--queue", "dev")
    assert res.exit_code == 2 and res.stderr == ("error: gonogo-data labels import: invalid value for '--queue': "
                                                 "'dev' is not one of 'train', 'val', 'test'; see gonogo-data "
                                                 "labels import -h\n")
    res = _run("labels", "import", truth, "--dataset", d, "--annotator", "a", "--strict")
    assert res.exit_code == 1 and "nothing was imported" in res.stderr
    assert not ds.layout.labels_db.exists() or LabelStore(ds.layout.labels_db).count() == 0
    bad = tmp_path / "bad.csv"
    bad.write_text("frame_id,label\nnope,go\n")
    res = _run("labels", "import", bad, "--dataset", d, "--annotator", "a")
    assert res.exit_code == 1 and "no row matched a frame of the dataset (1 row(s) with an unknown frame_id: nope)" \
        in res.stderr


def test_cli_labels_export_bad_suffix(ds: FactoryDataset, tmp_path: Path) -> None:
    res = _run("labels", "export", "--dataset", ds.layout.root, "--out", tmp_path / "x.xlsx")
    assert res.exit_code == 1
    assert res.stderr == (f"error: {tmp_path / 'x.xlsx'}: unknown output type '.xlsx'; "
                          "use a .csv or .parquet file name\n")


def test_cli_commands_have_help() -> None:
    for args in (["split"], ["sets"], ["status"], ["labels", "import"], ["labels", "export"]):
        res = _run(*args, "--help")
        assert res.exit_code == 0 and "Example: gonogo-data" in res.stdout, args


def test_split_import_and_sets_print_one_json_object_with_json(ds: FactoryDataset, tmp_path: Path) -> None:
    d = ds.layout.root
    res = _run("split", "-d", d, "--test-buildings", "beta,gamma", "--seed", "1", "--positives", "10",
               "--negatives", "3", "--json")
    assert res.exit_code == 0, res.output
    split = json.loads(res.stdout)
    assert isinstance(split, dict) and split  # the split's report, field by field
    truth = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    res = _run("labels", "import", truth, "-d", d, "--annotator", "sim-truth", "--queue", "train", "--json")
    assert res.exit_code == 0, res.output
    imported = json.loads(res.stdout)
    assert imported["rows"] > imported["matched"] > 0 and "warning:" in res.stderr and "warning:" not in res.stdout
    again = _run("labels", "import", truth, "-d", d, "--annotator", "sim-truth")  # the human line: rows vs frames
    assert again.stdout.splitlines()[0].startswith(
        f"truth_labels.csv: {imported['rows']} rows; {imported['matched']} match ")
    assert "rows were not the nearest to their frame in time and were not used" in again.stdout
    res = _run("sets", "-d", d, "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["ranking"] is None and isinstance(doc["sets"], dict)
