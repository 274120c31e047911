# ruff: noqa: F811  (pytest fixtures imported from sets_fixtures are parameters here)
"""Splits by building: determinism, no leakage, queues, re-splits keeping labels, errors and warnings."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pytest

from pipeline.curation.queues import CANDIDATE_FACTOR
from pipeline.curation.sets import read_queue
from pipeline.curation.split import make_split
from pipeline.curation.split_frames import check_no_overlap, check_split_current, seeded_order
from pipeline.curation.split_info import load_split, split_of_building
from pipeline.dataset.manifest import read_frames
from pipeline.errors import SplitError
from pipeline.labels.store import LabelStore, unflipped_id
from schemas.io import read_parquet
from schemas.layout import DatasetLayout
from schemas.tables import CANDIDATES, POSITIVES
from tests.factories import FactoryDataset, make_dataset
from tests.pipeline.sets_fixtures import ds, template  # noqa: F401

SPLIT_FILES = ("split.json", "sets/train/positives.parquet", "sets/train/candidates.parquet",
               "sets/test/positives.parquet", "sets/test/candidates.parquet")


def _bytes(root: Path) -> dict[str, bytes]:
    return {f: (root / f).read_bytes() for f in SPLIT_FILES}


def test_make_split_same_inputs_give_byte_identical_files(tmp_path: Path) -> None:
    a = make_dataset(tmp_path / "a", buildings=("alpha", "beta", "gamma"))
    b = make_dataset(tmp_path / "b", buildings=("alpha", "beta", "gamma"))
    ra = make_split(a.layout, ["beta"], seed=3, positives=8, negatives=5)
    rb = make_split(b.layout, ["beta"], seed=3, positives=8, negatives=5)
    assert ra.info.fingerprint == rb.info.fingerprint
    assert _bytes(a.layout.root) == _bytes(b.layout.root)
    # re-running on the same dataset is a no-op, reported as such
    again = make_split(a.layout, ["beta"], seed=3, positives=8, negatives=5)
    assert again.changes == () and again.previous_fingerprint == ra.info.fingerprint
    assert _bytes(a.layout.root) == _bytes(b.layout.root)
    assert "unchanged" in again.render()


def test_make_split_seed_changes_order_and_fingerprint(ds: FactoryDataset) -> None:
    r0 = make_split(ds.layout, ["beta"], seed=0, positives=8, negatives=5)
    q0 = read_queue(ds.layout, "train", "candidates")
    r1 = make_split(ds.layout, ["beta"], seed=1, positives=8, negatives=5)
    q1 = read_queue(ds.layout, "train", "candidates")
    assert r0.info.fingerprint != r1.info.fingerprint
    assert q0 != q1 and len(q0) == len(q1)
    assert any("seed 0 -> 1" in c for c in r1.changes)


def test_make_split_has_no_leakage(ds: FactoryDataset) -> None:
    info = make_split(ds.layout, ["beta", "gamma"], positives=5, negatives=5).info
    assert info.test_buildings == ("beta", "gamma") and info.train_buildings == ("alpha",)
    frames = read_frames(ds.layout).to_pylist()
    side = {f["frame_id"]: split_of_building(info, f["building"]) for f in frames}
    by_rec: dict[str, set[str]] = {}
    for f in frames:
        by_rec.setdefault(f["recording_id"], set()).add(side[f["frame_id"]])
        assert side[unflipped_id(f["frame_id"])] == side[f["frame_id"]]  # twins on the same side
    assert all(len(s) == 1 for s in by_rec.values())
    queues = {s: set(read_queue(ds.layout, s, "positives")) | set(read_queue(ds.layout, s, "candidates"))
              for s in ("train", "test")}
    assert not queues["train"] & queues["test"]
    for split, ids in queues.items():
        assert all(side[f] == split for f in ids)
        assert not any(f.endswith(":flip") for f in ids)


def test_check_no_overlap_refuses_a_recording_in_two_buildings() -> None:
    frames = pa.table({"frame_id": ["r1:1:front", "r1:2:front", "r2:1:front"],
                       "recording_id": ["r1", "r1", "r2"], "building": ["alpha", "beta", "beta"]})
    with pytest.raises(SplitError, match=r"recording\(s\) would be in both"):
        check_no_overlap(frames, ["beta"])
    check_no_overlap(frames.slice(1), ["beta"])  # r1 only in beta now: fine


def test_check_no_overlap_refuses_a_twin_on_the_other_side() -> None:
    frames = pa.table({"frame_id": ["r1:1:front", "r2:1:front", "r1:1:front:flip"],
                       "recording_id": ["r1", "r2", "r3"], "building": ["alpha", "beta", "beta"]})
    with pytest.raises(SplitError, match=r"frame\(s\) would be in both"):
        check_no_overlap(frames, ["beta"])


def test_make_split_queues_are_seeded_orders(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], seed=7, positives=5, negatives=4)
    frames = read_frames(ds.layout).to_pylist()
    train_pos = [f["frame_id"] for f in frames if f["building"] != "beta" and not f["flipped"]
                 and f["auto_label"] == "positive"]
    train_unl = [f["frame_id"] for f in frames if f["building"] != "beta" and not f["flipped"]
                 and f["auto_label"] == "unlabeled"]
    assert read_queue(ds.layout, "train", "positives") == seeded_order(train_pos, 7, "positives")
    queue = read_queue(ds.layout, "train", "candidates")
    assert len(queue) == CANDIDATE_FACTOR * 4
    assert queue == seeded_order(train_unl, 7, "candidates")[: len(queue)]
    table = read_parquet(CANDIDATES, ds.layout.candidates("train"))
    assert table.column("rank").to_pylist() == list(range(len(queue)))
    assert set(read_parquet(POSITIVES, ds.layout.positives("train")).column("building").to_pylist()) == {"alpha",
                                                                                                           "gamma"}


def test_make_split_order_of_a_building_is_stable_when_others_move(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=5)
    alpha_before = [f for f in read_queue(ds.layout, "train", "positives") if f.startswith("rec00")]
    make_split(ds.layout, ["beta", "gamma"], positives=5, negatives=5)
    alpha_after = read_queue(ds.layout, "train", "positives")
    assert alpha_after == alpha_before


def test_resplit_keeps_hand_labels_and_reports_changes(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=3)
    store = LabelStore(ds.layout.labels_db)
    queue = read_queue(ds.layout, "train", "candidates")
    for f in queue:
        store.add(f, "no_go" if not ds.truth[f] else "go", "ann")
    gamma_labelled = [f for f in queue if f.startswith("rec02")]
    assert gamma_labelled
    before = [(e.frame_id, e.label) for e in store.current()]
    report = make_split(ds.layout, ["gamma"], positives=5, negatives=3)
    assert [(e.frame_id, e.label) for e in LabelStore(ds.layout.labels_db).current()] == before
    text = "\n".join(report.changes)
    assert "test buildings beta -> gamma" in text
    assert "hand labels: all kept" in text
    moved = sum(f.startswith(("rec01", "rec02")) for f, _ in before)  # labelled beta/gamma frames change split
    assert f"{moved} labelled frame(s) changed split" in text
    # every labelled gamma frame is in the new test queue: labels are never stranded outside the queue
    assert set(gamma_labelled) <= set(read_queue(ds.layout, "test", "candidates"))


def test_resplit_queue_covers_extended_labelled_candidates(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=2)
    from pipeline.curation.sets import extend_candidates

    assert extend_candidates(ds.layout, "train", 10) == 10
    queue = read_queue(ds.layout, "train", "candidates")
    LabelStore(ds.layout.labels_db).add(queue[-1], "no_go", "ann")
    make_split(ds.layout, ["beta"], positives=5, negatives=2)  # same inputs: the queue keeps the labelled frame
    assert read_queue(ds.layout, "train", "candidates") == queue


def test_make_split_unknown_building_lists_known(ds: FactoryDataset) -> None:
    with pytest.raises(SplitError, match=r"unknown building\(s\) \(known: alpha, beta, gamma\)") as err:
        make_split(ds.layout, ["beta", "delta"])
    assert err.value.thing == "delta"
    assert not ds.layout.split_json.exists()


def test_make_split_refuses_no_train_and_no_test(ds: FactoryDataset) -> None:
    with pytest.raises(SplitError, match="leave at least one building for train"):
        make_split(ds.layout, ["alpha", "beta", "gamma"])
    with pytest.raises(SplitError, match="no test building"):
        make_split(ds.layout, [" "])


def test_make_split_refuses_empty_dataset(tmp_path: Path) -> None:
    from pipeline.dataset.directory import open_dataset

    with pytest.raises(SplitError, match="no frames"):
        make_split(open_dataset(tmp_path / "empty", create=True), ["a"])


def test_make_split_warns_with_numbers_when_targets_cannot_be_met(ds: FactoryDataset) -> None:
    report = make_split(ds.layout, ["beta"], positives=20, negatives=100)
    assert "test: only 12 auto-positive frames for a target of 20 (buildings beta)" in report.warnings
    assert "test: only 48 unlabelled frames to find 100 NO GO in (buildings beta)" in report.warnings
    assert not any(w.startswith("train: only") and "auto-positive" in w for w in report.warnings)  # 24 >= 20
    assert len(read_queue(ds.layout, "test", "candidates")) == 48  # the whole pool


def test_load_split_round_trips_and_requires_a_split(ds: FactoryDataset) -> None:
    with pytest.raises(SplitError, match="run `gonogo-data split` first"):
        load_split(ds.layout)
    info = make_split(ds.layout, ["gamma", "beta"], seed=2, positives=6, negatives=4).info
    assert load_split(ds.layout) == info
    doc = json.loads(ds.layout.split_json.read_text())
    assert doc["splits"]["test"]["buildings"] == ["beta", "gamma"]
    assert doc["splits"]["train"] == {"buildings": ["alpha"], "recordings": 1, "frames": 60, "auto_positive": 12,
                                      "unlabeled": 48, "near_duplicates": 0}
    with pytest.raises(SplitError, match="neither split"):
        split_of_building(info, "delta")


def test_check_split_current_detects_reingest(ds: FactoryDataset) -> None:
    info = make_split(ds.layout, ["beta"], positives=5, negatives=5).info
    check_split_current(ds.layout, info)
    make_dataset(ds.layout.root, buildings=("alpha", "beta", "gamma", "delta"), seed=0)  # a new building lands
    with pytest.raises(SplitError, match="delta were ingested after the split"):
        check_split_current(ds.layout, info)


def test_split_layout_paths_come_from_dataset_layout(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=5)
    layout = DatasetLayout(ds.layout.root)
    assert all((layout.root / f).exists() for f in SPLIT_FILES)
    assert layout.positives("test").exists() and layout.candidates("train").exists()


def test_make_split_replaces_an_unreadable_previous_split(ds: FactoryDataset) -> None:
    ds.layout.split_json.write_text("{not json")
    with pytest.raises(SplitError, match=r"unreadable split\.json"):
        load_split(ds.layout)
    report = make_split(ds.layout, ["beta"], positives=5, negatives=5)
    assert any("previous split unreadable and replaced" in w for w in report.warnings)
    assert load_split(ds.layout) == report.info


def test_make_split_without_val_is_written_as_before(ds: FactoryDataset) -> None:
    """No --val-buildings: format 1, the same keys and the same fingerprint recipe as before validation splits."""
    import hashlib

    from pipeline.curation.split_frames import unflipped_frames

    info = make_split(ds.layout, ["beta"], seed=3, positives=8, negatives=5).info
    doc = json.loads(ds.layout.split_json.read_text())
    assert doc["format_version"] == 1 and set(doc) == {"format_version", "tool_version", "test_buildings",
                                                       "train_buildings", "seed", "target_positives",
                                                       "target_negatives", "fingerprint", "splits"}
    assert set(doc["splits"]) == {"train", "test"} and info.splits == ("train", "test")
    assert info.val_buildings == () and info.calibration is None
    frames = unflipped_frames(ds.layout)
    rows = sorted(zip(*(frames.column(c).to_pylist() for c in ("frame_id", "building", "auto_label")), strict=True))
    old = {"format_version": 1, "test_buildings": ["beta"], "train_buildings": ["alpha", "gamma"], "seed": 3,
           "target_positives": 8, "target_negatives": 5, "frames": [list(r) for r in rows]}
    data = json.dumps(old, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()
    assert info.fingerprint == hashlib.sha256(data).hexdigest()
    assert not ds.layout.sets_dir("val").exists()


def test_make_split_with_val_buildings_holds_them_out(ds: FactoryDataset) -> None:
    report = make_split(ds.layout, ["gamma"], val_buildings=["beta"], positives=5, negatives=3, calibration=False)
    info = report.info
    assert (info.train_buildings, info.val_buildings, info.test_buildings) == (("alpha",), ("beta",), ("gamma",))
    assert [c.split for c in report.counts] == ["train", "val", "test"]
    assert "val   beta: 1 recordings, 60 frames, 12 auto-positive" in report.render()
    queues = {s: set(read_queue(ds.layout, s, "positives")) | set(read_queue(ds.layout, s, "candidates"))
              for s in ("train", "val", "test")}
    building = {f["frame_id"]: f["building"] for f in read_frames(ds.layout).to_pylist()}
    assert {building[f] for f in queues["val"]} == {"beta"} and {building[f] for f in queues["train"]} == {"alpha"}
    assert split_of_building(info, "beta") == "val"
    with pytest.raises(SplitError, match="in no split"):
        split_of_building(info, "delta")
    # a re-split without validation buildings drops the val queues and says so
    again = make_split(ds.layout, ["gamma"], positives=5, negatives=3)
    assert any("validation buildings beta -> (none)" in c for c in again.changes)
    assert not ds.layout.positives("val").exists() and not ds.layout.candidates("val").exists()
    with pytest.raises(SplitError, match="has no validation buildings"):
        read_queue(ds.layout, "val", "positives")


def test_make_split_refuses_a_building_in_test_and_val(ds: FactoryDataset) -> None:
    with pytest.raises(SplitError) as err:
        make_split(ds.layout, ["beta", "gamma"], val_buildings=["gamma"])
    assert str(err.value) == ("gamma: building(s) given as both test and validation buildings; put each building in "
                              "only one of --test-buildings and --val-buildings")
    with pytest.raises(SplitError, match=r"delta: unknown building\(s\) \(known: alpha, beta, gamma\)"):
        make_split(ds.layout, ["beta"], val_buildings=["delta"])
    with pytest.raises(SplitError, match=r"every building \(alpha, beta, gamma\) is a test and validation building"):
        make_split(ds.layout, ["beta"], val_buildings=["alpha", "gamma"])
    assert not ds.layout.split_json.exists()


def test_check_no_overlap_names_three_splits_with_val() -> None:
    frames = pa.table({"frame_id": ["r1:1:front", "r1:2:front"], "recording_id": ["r1", "r1"],
                       "building": ["beta", "gamma"]})
    with pytest.raises(SplitError, match=r"1 recording\(s\) would be in two of train, val and test"):
        check_no_overlap(frames, ["beta"], ["gamma"])
