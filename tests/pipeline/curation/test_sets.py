# ruff: noqa: F811  (pytest fixtures imported from sets_fixtures are parameters here)
"""Materialised sets: positives with rejections replaced, hand NO GO negatives, gan_pool, fingerprints, queues."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest

from pipeline.curation.sets import (
    extend_candidates,
    labels_fingerprint,
    materialise_sets,
    overlap_queue,
    primary_annotator,
    read_queue,
)
from pipeline.curation.split import make_split
from pipeline.curation.split_frames import seeded_order
from pipeline.dataset.manifest import read_frames
from pipeline.errors import SplitError
from pipeline.labels.store import LabelStore
from schemas.io import read_parquet
from schemas.tables import GAN_POOL, LABELED
from tests.factories import FactoryDataset
from tests.pipeline.sets_fixtures import ds, held, held_template, template  # noqa: F401


def _label_queue(ds: FactoryDataset, split: str, annotator: str, n: int) -> list[str]:
    store = LabelStore(ds.layout.labels_db)
    queue = read_queue(ds.layout, split, "candidates")[:n]
    for f in queue:
        store.add(f, "go" if ds.truth[f] else "no_go", annotator, queue=f"{split}/candidates")
    return queue


def test_materialise_sets_replaces_rejected_positives(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=6, negatives=3)
    order = read_queue(ds.layout, "train", "positives")
    store = LabelStore(ds.layout.labels_db)
    store.add(order[1], "no_go", "ann", queue="train/positives")
    store.add(order[3], "unsure", "ann", queue="train/positives")
    store.add(order[0], "go", "ann", queue="train/positives")
    store.add(order[4], "no_go", "other")  # not the primary annotator: does not reject
    report = materialise_sets(ds.layout)
    rows = read_parquet(LABELED, ds.layout.labeled("train")).to_pylist()
    pos = [r for r in rows if r["role"] == "positive"]
    assert [r["frame_id"] for r in pos] == [order[i] for i in (0, 2, 4, 5, 6, 7)]
    assert all(r["label"] == "go" for r in pos)
    assert pos[0]["annotator"] == "ann" and pos[1]["annotator"] is None  # reviewed vs unreviewed
    train = next(s for s in report.splits if s.split == "train")
    assert (train.positives, train.rejected_positives, train.reviewed_positives) == (6, 2, 1)


def test_materialise_sets_negatives_are_primary_no_go_candidates(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=4, negatives=3)
    labelled = _label_queue(ds, "train", "ann", 12)
    nogo = [f for f in labelled if not ds.truth[f]]
    assert len(nogo) >= 3
    store = LabelStore(ds.layout.labels_db)
    extra = [f for f in read_queue(ds.layout, "train", "candidates") if f not in labelled][:3]
    for f in extra:
        store.add(f, "no_go", "bob")  # a second annotator's NO GO do not count for the primary's set
    materialise_sets(ds.layout)
    rows = read_parquet(LABELED, ds.layout.labeled("train")).to_pylist()
    neg = [r for r in rows if r["role"] == "negative"]
    assert [r["frame_id"] for r in neg] == nogo[:3]  # queue order, hand go skipped
    assert all(r["label"] == "no_go" and r["annotator"] == "ann" for r in neg)
    frames = {f["frame_id"]: f for f in read_frames(ds.layout).to_pylist()}
    for r in neg:
        assert frames[r["frame_id"]]["auto_label"] == "unlabeled"
        assert r["image_path"] == frames[r["frame_id"]]["image_path"]
        assert r["stamp_ns"] == frames[r["frame_id"]]["stamp_ns"]


def test_materialise_sets_annotator_option_uses_their_labels(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=4, negatives=2)
    _label_queue(ds, "train", "ann", 12)
    queue = read_queue(ds.layout, "train", "candidates")
    store = LabelStore(ds.layout.labels_db)
    store.add(queue[-1], "no_go", "bob")
    report = materialise_sets(ds.layout, annotator="bob")
    neg = [r for r in read_parquet(LABELED, ds.layout.labeled("train")).to_pylist() if r["role"] == "negative"]
    assert [r["frame_id"] for r in neg] == [queue[-1]]
    assert report.splits[0].annotator == "bob"
    assert any("train: 1 hand NO GO for a target of 2 (annotator bob)" in w for w in report.warnings)
    with pytest.raises(SplitError, match="annotator has no labels"):
        materialise_sets(ds.layout, annotator="nobody")


def test_materialise_sets_gan_pool_is_every_train_auto_positive_with_twins(ds: FactoryDataset) -> None:
    info = make_split(ds.layout, ["beta"], positives=4, negatives=2).info
    materialise_sets(ds.layout)
    pool = read_parquet(GAN_POOL, ds.layout.gan_pool).to_pylist()
    expected = {f["frame_id"] for f in read_frames(ds.layout).to_pylist()
                if f["building"] in ("alpha", "gamma") and f["auto_label"] == "positive"}
    assert {r["frame_id"] for r in pool} == expected and len(pool) == 2 * 24
    assert sum(r["flipped"] for r in pool) == 24
    assert all(r["frame_id"].endswith(":flip") == r["flipped"] for r in pool)
    assert {r["split_fingerprint"] for r in pool} == {info.fingerprint}
    test_ids = {f["frame_id"] for f in read_parquet(LABELED, ds.layout.labeled("test")).to_pylist()}
    assert not test_ids & {r["frame_id"].removesuffix(":flip") for r in pool}


def test_materialise_sets_records_fingerprints_and_is_deterministic(ds: FactoryDataset) -> None:
    info = make_split(ds.layout, ["beta"], positives=4, negatives=2).info
    _label_queue(ds, "train", "ann", 10)
    first = materialise_sets(ds.layout)
    data = ds.layout.labeled("train").read_bytes()
    second = materialise_sets(ds.layout)
    assert ds.layout.labeled("train").read_bytes() == data
    assert first == second
    table = pq.read_table(ds.layout.labeled("train"))
    assert set(table.column("split_fingerprint").to_pylist()) == {info.fingerprint}
    labels = {e.frame_id: e.label for e in LabelStore(ds.layout.labels_db).current("ann")}
    assert set(table.column("labels_fingerprint").to_pylist()) == {labels_fingerprint("ann", labels)}
    doc = json.loads(ds.layout.sets_json.read_text())
    assert doc["split_fingerprint"] == info.fingerprint
    assert doc["splits"]["train"]["labels_fingerprint"] == labels_fingerprint("ann", labels)
    assert doc["splits"]["test"]["annotator"] is None and doc["gan_pool_frames"] == 48
    # a new label changes the label snapshot fingerprint
    LabelStore(ds.layout.labels_db).add(read_queue(ds.layout, "train", "candidates")[-1], "no_go", "ann")
    third = materialise_sets(ds.layout)
    assert third.splits[0].labels_fingerprint != first.splits[0].labels_fingerprint


def test_materialise_sets_refuses_stale_split_and_missing_split(ds: FactoryDataset) -> None:
    with pytest.raises(SplitError, match="run `gonogo-data split` first"):
        materialise_sets(ds.layout)
    make_split(ds.layout, ["beta"], positives=4, negatives=2)
    from tests.factories import make_dataset

    make_dataset(ds.layout.root, buildings=("alpha", "beta", "gamma"), frames_per_recording=48)
    with pytest.raises(SplitError, match="changed since the split"):
        materialise_sets(ds.layout)


def test_resplit_removes_stale_sets(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=4, negatives=2)
    materialise_sets(ds.layout)
    report = make_split(ds.layout, ["gamma"], positives=4, negatives=2)
    assert not ds.layout.labeled("train").exists() and not ds.layout.sets_json.exists()
    assert any("run `gonogo-data sets`" in c for c in report.changes)


def test_extend_candidates_grows_the_seeded_prefix(ds: FactoryDataset) -> None:
    info = make_split(ds.layout, ["beta"], seed=5, positives=4, negatives=2).info
    before = read_queue(ds.layout, "test", "candidates")
    assert extend_candidates(ds.layout, "test", 7) == 7
    after = read_queue(ds.layout, "test", "candidates")
    unl = [f["frame_id"] for f in read_frames(ds.layout).to_pylist()
           if f["building"] == "beta" and not f["flipped"] and f["auto_label"] == "unlabeled"]
    assert after[: len(before)] == before and after == seeded_order(unl, info.seed, "candidates")[: len(after)]
    assert extend_candidates(ds.layout, "test", 1000) == 48 - len(after)
    assert extend_candidates(ds.layout, "test", 5) == 0


def test_primary_annotator_is_first_to_label_the_split(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=4, negatives=2)
    assert primary_annotator(ds.layout, "train") is None
    store = LabelStore(ds.layout.labels_db)
    test_q, train_q = read_queue(ds.layout, "test", "candidates"), read_queue(ds.layout, "train", "candidates")
    store.add(test_q[0], "go", "bob")
    store.add(train_q[0], "retract", "carl")  # a retract is not a label
    store.add(train_q[0], "no_go", "ann")
    store.add(train_q[1], "no_go", "bob")
    assert primary_annotator(ds.layout, "train") == "ann"
    assert primary_annotator(ds.layout, "test") == "bob"


def test_overlap_queue_draws_others_frames_not_yet_labelled(ds: FactoryDataset) -> None:
    make_split(ds.layout, ["beta"], positives=4, negatives=10)
    labelled = _label_queue(ds, "train", "ann", 20)
    q = overlap_queue(ds.layout, "train", "bob", size=8, seed=1)
    assert len(q) == 8 and set(q) <= set(labelled)
    assert q == overlap_queue(ds.layout, "train", "bob", size=8, seed=1)  # seeded
    assert q != overlap_queue(ds.layout, "train", "bob", size=8, seed=2)
    store = LabelStore(ds.layout.labels_db)
    store.add(q[0], "go", "bob")
    store.add(q[1], "no_go", "bob")
    assert overlap_queue(ds.layout, "train", "bob", size=8, seed=1) == q[2:]  # shrinks as bob works
    assert overlap_queue(ds.layout, "test", "bob") == []


def test_materialise_sets_writes_the_val_set(held: FactoryDataset) -> None:
    make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3)
    store = LabelStore(held.layout.labels_db)
    assert extend_candidates(held.layout, "val", 100) > 0
    for f in read_queue(held.layout, "val", "candidates"):
        store.add(f, "go" if held.truth[f] else "no_go", "ann")
    report = materialise_sets(held.layout)
    assert [s.split for s in report.splits] == ["train", "val", "test"]
    rows = read_parquet(LABELED, held.layout.labeled("val")).to_pylist()
    assert [r["role"] for r in rows] == ["positive"] * 5 + ["negative"] * 3
    assert {r["building"] for r in rows} == {"gamma"}
    doc = json.loads(held.layout.sets_json.read_text())
    assert set(doc["splits"]) == {"train", "val", "test"} and doc["splits"]["val"]["annotator"] == "ann"
    # the val set leaves with the validation buildings
    make_split(held.layout, ["delta"], positives=5, negatives=3)
    materialise_sets(held.layout)
    assert not held.layout.labeled("val").exists()
