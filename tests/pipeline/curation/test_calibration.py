# ruff: noqa: F811  (pytest fixtures imported from sets_fixtures are parameters here)
"""Calibration parts: drawn at split time, kept out of every queue and set, read without labels."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pytest

from pipeline.curation.calibration import CalibrationPlan, RecordingPart, plan_calibration
from pipeline.curation.ranking import import_queue_labels
from pipeline.curation.sets import calibration_frames, extend_candidates, materialise_sets, read_queue
from pipeline.curation.split import make_split
from pipeline.curation.split_frames import check_split_current, frame_roles, unflipped_frames
from pipeline.curation.split_info import load_split
from pipeline.errors import SplitError
from pipeline.labels import store as labels_module
from pipeline.labels.store import LabelStore, unflipped_id
from schemas.io import read_parquet
from schemas.tables import LABELED
from tests.factories import FactoryDataset, make_dataset
from tests.pipeline.sets_fixtures import (  # noqa: F401
    held,
    held_template,
    long,
    long_template,
    write_truth_csv,
)

GUARD_NS = 30 * 10**9


def _frames(recs: dict[str, tuple[str, int]], step_ns: int = 10**9) -> pa.Table:
    """Unflipped frames: per recording (building, number of frames), one a second."""
    rows = [(f"{r}:{i * step_ns}:front", r, b, i * step_ns) for r, (b, n) in recs.items() for i in range(n)]
    return pa.table({"frame_id": [x[0] for x in rows], "recording_id": [x[1] for x in rows],
                     "building": [x[2] for x in rows], "stamp_ns": pa.array([x[3] for x in rows], pa.int64())})


def _roles(ds: FactoryDataset) -> dict[str, str]:
    """Unflipped frame id -> calibration / guard / evaluation under the dataset's split."""
    frames = unflipped_frames(ds.layout)
    return dict(zip(frames.column("frame_id").to_pylist(), frame_roles(frames, load_split(ds.layout)), strict=True))


def _queues(ds: FactoryDataset, splits: tuple[str, ...] = ("val", "test")) -> set[str]:
    return {f for s in splits for k in ("positives", "candidates") for f in read_queue(ds.layout, s, k)}


def test_plan_calibration_takes_one_recording_in_four_at_least_one() -> None:
    recs = {f"{b}{i}": (b, 5) for b, n in (("two", 2), ("four", 4), ("five", 5), ("eight", 8)) for i in range(n)}
    split_of = {"two": "val", "four": "test", "five": "test", "eight": "test"}
    plan = plan_calibration(_frames(recs), split_of, seed=0)
    chosen = {b.building: b.calibration_recordings for b in plan.buildings}
    assert {b: len(c) for b, c in chosen.items()} == {"two": 1, "four": 1, "five": 1, "eight": 2}
    assert all(b.mode == "recordings" for b in plan.buildings)
    assert plan == plan_calibration(_frames(recs), split_of, seed=0)  # the same inputs, the same plan
    # a seeded choice: other seeds pick other recordings
    picks = {b.calibration_recordings for s in range(8) for b in plan_calibration(_frames(recs), split_of, seed=s)
             .buildings if b.building == "eight"}
    assert len(picks) > 1


def test_plan_calibration_takes_the_asked_count_of_recordings_and_leaves_one_for_evaluation() -> None:
    recs = {f"{b}{i}": (b, 5) for b, n in (("two", 2), ("four", 4), ("eight", 8)) for i in range(n)}
    recs["lone"] = ("solo", 201)
    split_of = {"two": "val", "four": "test", "eight": "test", "solo": "test"}
    default = plan_calibration(_frames(recs), split_of, seed=3)
    plan = plan_calibration(_frames(recs), split_of, seed=3, recordings=3)
    counts = {b.building: len(b.calibration_recordings) for b in plan.buildings}
    assert counts == {"two": 1, "four": 3, "eight": 3, "solo": 1}  # two keeps one recording for evaluation
    assert plan.building("solo") == default.building("solo")  # a lone recording still gives its head
    for b in plan.buildings:  # the same seeded order: the asked count extends the default's choice
        assert set(default.building(b.building).calibration_recordings) <= set(b.calibration_recordings)
        assert any(r.role == "evaluation" for r in b.recordings) or b.mode == "head"
    every = plan_calibration(_frames(recs), split_of, seed=3, recordings=100)
    assert {b.building: len(b.calibration_recordings) for b in every.buildings} == \
        {"two": 1, "four": 3, "eight": 7, "solo": 1}
    doc = plan.to_json()
    assert doc["calibration_recordings"] == 3 and CalibrationPlan.from_json(doc) == plan
    # a plan without the count writes no key, so a split made before the option keeps its fingerprint
    assert "calibration_recordings" not in default.to_json() and CalibrationPlan.from_json(default.to_json()) == default
    with pytest.raises(ValueError, match="< 1"):
        plan_calibration(_frames(recs), split_of, seed=3, recordings=0)


def test_split_calibration_recordings_through_the_split_and_its_check(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("alpha", "beta", "gamma", "delta"), recordings_per_building=3,
                      frames_per_recording=30)
    report = make_split(ds.layout, ["delta"], val_buildings=["gamma"], seed=0, positives=3, negatives=2,
                        calibration_recordings=2)
    info = report.info
    assert info.calibration is not None and info.calibration.recordings == 2
    assert {b.building: len(b.calibration_recordings) for b in info.calibration.buildings} == {"gamma": 2,
                                                                                              "delta": 2}
    assert json.loads(ds.layout.split_json.read_text())["calibration"]["calibration_recordings"] == 2
    assert report.render().count("(2 of 3 recordings given whole)") == 2  # val and test, one building each
    roles = _roles(ds)
    assert sum(r == "calibration" for r in roles.values()) == 2 * 2 * 30
    assert all(roles[f] == "evaluation" for f in _queues(ds))
    check_split_current(ds.layout, load_split(ds.layout))  # the plan is redrawn with the same count: current
    assert calibration_frames(ds.layout, "delta").num_rows == 2 * 5  # 5 auto-positives in 30 frames
    with pytest.raises(SplitError, match="no calibration part"):
        make_split(ds.layout, ["delta"], seed=0, calibration_recordings=2)
    with pytest.raises(SplitError, match="pass 1 or more"):
        make_split(ds.layout, ["delta"], val_buildings=["gamma"], seed=0, calibration_recordings=0)


def test_plan_calibration_lone_recording_gives_its_first_quarter_with_a_guard() -> None:
    plan = plan_calibration(_frames({"r": ("solo", 201)}), {"solo": "test"}, seed=0)
    (part,) = plan.buildings
    assert part.mode == "head" and part.recordings == (RecordingPart("r", "head", 20 * 10**9, 80 * 10**9),)
    roles = plan.roles(["r"] * 201, [i * 10**9 for i in range(201)])
    assert roles[:20] == ["calibration"] * 20 and roles[20:80] == ["guard"] * 60 and roles[80:] == ["evaluation"] * 121
    assert plan.roles(["other"], [0]) == ["evaluation"]  # a train recording
    assert CalibrationPlan.from_json(plan.to_json()) == plan


def test_split_calibration_frames_never_reach_a_queue(held: FactoryDataset) -> None:
    report = make_split(held.layout, ["delta"], val_buildings=["gamma"], seed=0, positives=5, negatives=3)
    info = report.info
    assert info.splits == ("train", "val", "test") and info.calibration is not None
    assert {b.building: (b.split, len(b.calibration_recordings)) for b in info.calibration.buildings} == \
        {"gamma": ("val", 1), "delta": ("test", 1)}
    roles = _roles(held)
    calibration = {f for f, r in roles.items() if r == "calibration"}
    assert len(calibration) == 2 * 60  # one whole recording of each held-out building
    for split in ("val", "test"):
        assert extend_candidates(held.layout, split, 10_000) > 0  # the whole pool of the split
    queued = _queues(held)
    assert queued and not {unflipped_id(f) for f in queued} & calibration
    assert all(roles[f] == "evaluation" for f in queued)
    # train keeps every frame of its buildings
    assert len(read_queue(held.layout, "train", "positives")) == 2 * 2 * 12


def test_calibration_frames_are_apart_from_every_labelled_test_frame(long: FactoryDataset, tmp_path: Path) -> None:
    """The head of a lone recording: every calibration frame is over the guard away from every set frame, and
    rejected positives are replaced from the evaluation part only."""
    make_split(long.layout, ["gamma"], val_buildings=["beta"], seed=0, positives=40, negatives=10)
    truth = write_truth_csv(long, tmp_path / "truth_labels.csv")
    for split in ("train", "val", "test"):
        import_queue_labels(long.layout, truth, annotator="sim", queue=split)
    store = LabelStore(long.layout.labels_db)
    for split in ("val", "test"):
        for f in read_queue(long.layout, split, "positives")[:5]:
            store.add(f, "no_go", "sim")  # rejected: the next of the seeded order takes each place
    materialise_sets(long.layout)
    frames = unflipped_frames(long.layout)
    roles_before = _roles(long)
    where = dict(zip(frames.column("frame_id").to_pylist(),
                     zip(frames.column("recording_id").to_pylist(), frames.column("stamp_ns").to_pylist(),
                         strict=True), strict=True))
    for split, building in (("val", "beta"), ("test", "gamma")):
        labelled = read_parquet(LABELED, long.layout.labeled(split)).to_pylist()
        assert sum(r["role"] == "positive" for r in labelled) == 40 and sum(r["role"] == "negative"
                                                                            for r in labelled) == 10
        cal = calibration_frames(long.layout, building)
        assert cal.num_rows == 12  # the 60 frames before 20 s hold 12 auto-positives
        part = calibration_frames(long.layout, building, auto_positives_only=False)
        assert part.num_rows == 60  # every frame of the part, GO or not, and still only the part
        assert set(cal.column("frame_id").to_pylist()) < set(part.column("frame_id").to_pylist())
        assert all(roles_before[f] == "calibration" for f in part.column("frame_id").to_pylist())
        for c_rec, c_stamp in zip(cal.column("recording_id").to_pylist(), cal.column("stamp_ns").to_pylist(),
                                  strict=True):
            for row in labelled:
                rec, stamp = where[row["frame_id"]]
                assert rec != c_rec or abs(stamp - c_stamp) > GUARD_NS
    roles = _roles(long)
    assert not {f for f in _queues(long) if roles[f] != "evaluation"}


def test_calibration_frames_read_no_label(long: FactoryDataset, monkeypatch: pytest.MonkeyPatch) -> None:
    make_split(long.layout, ["gamma"], val_buildings=["beta"], seed=0, positives=10, negatives=5)
    before = {b: calibration_frames(long.layout, b) for b in ("beta", "gamma")}
    # labels on every frame, calibration frames included: the result stays the same
    store = LabelStore(long.layout.labels_db)
    store.add_many([(f, "no_go") for f in sorted(long.truth)], "ann", source="import")
    assert {b: calibration_frames(long.layout, b) for b in ("beta", "gamma")} == before
    # an empty label store, and a label store that cannot even be opened
    long.layout.labels_db.unlink()
    LabelStore(long.layout.labels_db)
    assert {b: calibration_frames(long.layout, b) for b in ("beta", "gamma")} == before

    def refuse(*_: object, **__: object) -> None:
        raise AssertionError("calibration opened the label store")

    monkeypatch.setattr(labels_module.LabelStore, "__init__", refuse)
    assert {b: calibration_frames(long.layout, b) for b in ("beta", "gamma")} == before


def test_calibration_frames_are_the_auto_positives_of_the_part(held: FactoryDataset) -> None:
    info = make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3).info
    assert info.calibration is not None
    part = info.calibration.building("gamma")
    assert part is not None
    frames = calibration_frames(held.layout, "gamma")
    assert frames.column_names == ["frame_id", "recording_id", "building", "stamp_ns", "image_path", "flipped"]
    assert set(frames.column("recording_id").to_pylist()) == set(part.calibration_recordings)
    assert frames.num_rows == 12 and not any(frames.column("flipped").to_pylist())
    twins = calibration_frames(held.layout, "gamma", flipped_twins=True)
    assert twins.num_rows == 24 and {unflipped_id(f) for f in twins.column("frame_id").to_pylist()} == \
        set(frames.column("frame_id").to_pylist())
    auto = {r["frame_id"]: r["auto_label"] for r in unflipped_frames(held.layout).to_pylist()}
    assert all(auto[f] == "positive" for f in frames.column("frame_id").to_pylist())


def test_calibration_frames_refuse_with_a_clear_error(held: FactoryDataset) -> None:
    make_split(held.layout, ["delta"], positives=5, negatives=3)  # no validation building: no calibration
    with pytest.raises(SplitError, match="this split has no calibration parts"):
        calibration_frames(held.layout, "delta")
    make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3)
    with pytest.raises(SplitError, match=r"not a validation or test building of the split \(those are: delta, "
                       r"gamma\); pass one of them"):
        calibration_frames(held.layout, "alpha")
    make_dataset(held.layout.root, buildings=("alpha", "beta", "gamma", "delta"), recordings_per_building=3)
    with pytest.raises(SplitError, match="changed since the split"):
        calibration_frames(held.layout, "delta")


def test_split_json_records_and_fingerprints_the_calibration(held: FactoryDataset) -> None:
    info = make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3).info
    doc = json.loads(held.layout.split_json.read_text())
    assert doc["format_version"] == 2 and doc["val_buildings"] == ["gamma"]
    cal = doc["calibration"]
    assert cal["guard_s"] == 30.0 and set(cal["buildings"]) == {"gamma", "delta"}
    assert cal["counts"]["gamma"] == {"calibration_frames": 60, "calibration_auto_positive": 12, "guard_frames": 0}
    assert doc["splits"]["val"]["calibration_frames"] == 60 and doc["splits"]["val"]["frames"] == 120
    assert load_split(held.layout) == info
    fingerprints = {info.fingerprint}
    for kwargs in ({"calibration": False}, {"guard_s": 45.0}, {"seed": 1}):
        fingerprints.add(make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3,
                                    **kwargs).info.fingerprint)  # type: ignore[arg-type]
    fingerprints.add(make_split(held.layout, ["delta"], val_buildings=["beta"], positives=5,
                                negatives=3).info.fingerprint)
    assert len(fingerprints) == 5
    # an edited plan is refused
    make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3)
    doc = json.loads(held.layout.split_json.read_text())
    doc["calibration"]["buildings"]["gamma"]["recordings"][0]["role"] = "evaluation"
    doc["calibration"]["buildings"]["gamma"]["recordings"][1]["role"] = "evaluation"
    held.layout.split_json.write_text(json.dumps(doc))
    with pytest.raises(SplitError, match="does not match its fingerprint"):
        load_split(held.layout)


def test_check_split_current_sees_a_new_recording_of_a_held_out_building(held: FactoryDataset) -> None:
    info = make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3).info
    check_split_current(held.layout, info)
    make_dataset(held.layout.root, buildings=("alpha", "beta", "gamma", "delta"), recordings_per_building=3)
    with pytest.raises(SplitError, match="the dataset's frames changed since the split"):
        check_split_current(held.layout, info)


def test_calibration_option_overrides_the_default(held: FactoryDataset) -> None:
    info = make_split(held.layout, ["delta"], positives=5, negatives=3, calibration=True).info
    assert info.splits == ("train", "test") and info.calibration is not None
    assert [b.building for b in info.calibration.buildings] == ["delta"]
    assert not _queues(held, ("test",)) & {f for f, r in _roles(held).items() if r == "calibration"}
    info = make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3,
                      calibration=False).info
    assert info.calibration is None and info.splits == ("train", "val", "test")
    assert json.loads(held.layout.split_json.read_text())["format_version"] == 2
    assert len(read_queue(held.layout, "val", "positives")) == 24  # every auto-positive of gamma


def test_make_split_refuses_a_guard_below_30_s(held: FactoryDataset) -> None:
    with pytest.raises(SplitError, match=r"a guard of 10 s is below the protocol's 30 s; pass 30 or more"):
        make_split(held.layout, ["delta"], val_buildings=["gamma"], guard_s=10.0)
    assert not held.layout.split_json.exists()
