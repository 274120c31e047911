# ruff: noqa: F811  (pytest fixtures imported from sets_fixtures are parameters here)
"""Label import / export: both key kinds, round trips, --queue walks, problems reported by value."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.curation.queues import CANDIDATE_FACTOR
from pipeline.curation.ranking import import_queue_labels
from pipeline.curation.sets import materialise_sets, read_queue
from pipeline.curation.split import make_split
from pipeline.curation.split_frames import seeded_order
from pipeline.dataset.manifest import read_recordings
from pipeline.errors import LabelError
from pipeline.labels.io import export_labels, import_labels
from pipeline.labels.resolve import normalise_label
from pipeline.labels.store import LabelStore
from schemas.io import read_parquet
from schemas.tables import LABEL_EXPORT, LABELED
from tests.factories import FactoryDataset
from tests.pipeline.sets_fixtures import (  # noqa: F401
    ds,
    held,
    held_template,
    template,
    truth_label,
    write_truth_csv,
)


def _write_csv(path: Path, header: list[str], rows: Sequence[Sequence[object]]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def test_normalise_label_accepts_documented_spellings() -> None:
    assert [normalise_label(v) for v in ("GO", " no-go ", "nogo", "No Go", "no_go", "?", "Unsure", "retract")] == \
        ["go", "no_go", "no_go", "no_go", "no_go", "unsure", "unsure", "retract"]
    assert [normalise_label(v) for v in ("1", "0", "yes", "")] == [None] * 4


def test_import_by_frame_id_then_export_round_trip_csv(ds: FactoryDataset, tmp_path: Path) -> None:
    ids = sorted(ds.truth)[:20]
    rows = [[f + (":flip" if i % 4 == 0 else ""), truth_label(ds.truth[f]).upper()] for i, f in enumerate(ids)]
    src = _write_csv(tmp_path / "in.csv", ["frame_id", "label"], rows)
    report = import_labels(ds.layout, src, annotator="ann")
    assert (report.rows, report.matched, report.written, report.problems) == (20, 20, 20, ())
    current = {e.frame_id: e.label for e in LabelStore(ds.layout.labels_db).current("ann")}
    assert current == {f: truth_label(ds.truth[f]) for f in ids}  # flips attach to the unflipped frame
    assert all(e.source == "import" for e in LabelStore(ds.layout.labels_db).events())

    out = tmp_path / "out.csv"
    assert export_labels(ds.layout, out) == 20
    exported = list(csv.DictReader(out.open()))
    assert list(exported[0]) == LABEL_EXPORT.names
    assert {r["frame_id"]: r["label"] for r in exported} == current

    # the export imports back into a fresh dataset as it was (annotator from the file)
    other = tmp_path / "other"
    import shutil

    shutil.copytree(ds.layout.root, other, ignore=shutil.ignore_patterns("labels.sqlite*"))
    from schemas.layout import DatasetLayout

    again = import_labels(DatasetLayout(other), out)
    assert again.written == 20
    assert {(e.frame_id, e.label, e.annotator) for e in LabelStore(DatasetLayout(other).labels_db).current()} == \
        {(f, lab, "ann") for f, lab in current.items()}


def test_import_is_idempotent(ds: FactoryDataset, tmp_path: Path) -> None:
    ids = sorted(ds.truth)[:5]
    src = _write_csv(tmp_path / "in.csv", ["frame_id", "label"], [[f, "go"] for f in ids])
    assert import_labels(ds.layout, src, annotator="ann").written == 5
    second = import_labels(ds.layout, src, annotator="ann")
    assert (second.written, second.unchanged) == (0, 5)
    assert LabelStore(ds.layout.labels_db).count() == 5


def test_import_by_recording_and_stamp_matches_nearest_sampled_frame(ds: FactoryDataset, tmp_path: Path) -> None:
    src = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    report = import_labels(ds.layout, src, annotator="sim")
    n = len(ds.truth)
    assert report.rows == 5 * n
    # every sampled frame got its own (nearest) row; in-between camera rows lost to the nearer one
    assert report.frames == n and report.written == n
    current = {e.frame_id: e.label for e in LabelStore(ds.layout.labels_db).current("sim")}
    assert current == {f: truth_label(t) for f, t in ds.truth.items()}
    # rows past the last sampled frame of each recording (> half a period away) are reported, not dropped
    (problem,) = report.problems
    assert problem.count == 2 * 3 and "no sampled frame within half a sampling period" in problem.what
    assert problem.examples[0].startswith("rec0.bag@")
    assert report.superseded == report.matched - n


def test_import_by_recording_id_and_parquet(ds: FactoryDataset, tmp_path: Path) -> None:
    fid = sorted(ds.truth)[3]
    rec, stamp, _ = fid.split(":")
    path = tmp_path / "labels.parquet"
    pq.write_table(pa.table({"recording_id": [rec, rec], "stamp_ns": [int(stamp) - 40_000_000, int(stamp) + 10**12],
                             "label": ["nogo", "go"], "annotator": ["zoe", "zoe"]}), path)
    report = import_labels(ds.layout, path)
    assert report.written == 1 and report.problems[0].count == 1
    assert LabelStore(ds.layout.labels_db).current_for("zoe")[fid].label == "no_go"


def test_import_by_ingest_path_key(ds: FactoryDataset, tmp_path: Path) -> None:
    recs = read_recordings(ds.layout).to_pylist()
    fid = next(f for f in sorted(ds.truth) if f.startswith(recs[1]["recording_id"]))
    stamp = int(fid.split(":")[1])
    src = _write_csv(tmp_path / "in.csv", ["recording", "stamp_ns", "label"], [[recs[1]["path"], stamp, "go"]])
    assert import_labels(ds.layout, src, annotator="ann").written == 1
    assert fid in LabelStore(ds.layout.labels_db).current_for("ann")


def test_import_reports_unknown_keys_and_bad_labels_by_value(ds: FactoryDataset, tmp_path: Path) -> None:
    good = sorted(ds.truth)[0]
    src = _write_csv(tmp_path / "in.csv", ["frame_id", "recording", "stamp_ns", "label"], [
        [good, "", "", "go"],
        ["nope:1:front", "", "", "go"],
        ["", "missing.bag", "123", "go"],
        ["", "rec0.bag", "abc", "go"],
        [good, "", "", "1"],
        [good, "", "", "maybe"],
    ])
    report = import_labels(ds.layout, src, annotator="ann")
    assert report.written == 1
    found = {p.what: (p.count, p.examples) for p in report.problems}
    assert found["with an unknown frame_id"] == (1, ("nope:1:front",))
    assert found["with an unknown recording"] == (1, ("missing.bag",))
    assert found["with a bad stamp_ns (an integer in ns)"] == (1, ("rec0.bag@abc",))
    assert found["with a bad label (accepted: go, no_go/nogo/no-go, unsure, retract)"] == (2, ("1", "maybe"))
    assert any("nope:1:front" in w for w in report.problem_lines())
    with pytest.raises(LabelError, match="nothing was imported"):
        import_labels(ds.layout, src, annotator="bob", strict=True)
    assert "bob" not in LabelStore(ds.layout.labels_db).annotators()


def test_import_refuses_files_without_keys_or_matches(ds: FactoryDataset, tmp_path: Path) -> None:
    with pytest.raises(LabelError, match="no `label` column"):
        import_labels(ds.layout, _write_csv(tmp_path / "a.csv", ["frame_id", "lab"], [["x", "go"]]), annotator="a")
    with pytest.raises(LabelError, match="no key columns"):
        import_labels(ds.layout, _write_csv(tmp_path / "b.csv", ["stamp_ns", "label"], [[1, "go"]]), annotator="a")
    with pytest.raises(LabelError, match="no row matched"):
        import_labels(ds.layout, _write_csv(tmp_path / "c.csv", ["frame_id", "label"], [["x", "go"]]), annotator="a")
    with pytest.raises(LabelError, match="label file not found"):
        import_labels(ds.layout, tmp_path / "missing.csv", annotator="a")
    with pytest.raises(LabelError, match="unknown label file type"):
        (tmp_path / "d.txt").write_text("{}")  # .json is Label Studio's export now
        import_labels(ds.layout, tmp_path / "d.txt", annotator="a")
    with pytest.raises(LabelError, match="no annotator given and the file has no `annotator` column"):
        import_labels(ds.layout, _write_csv(tmp_path / "e.csv", ["frame_id", "label"], [["x", "go"]]))
    ok = sorted(ds.truth)[0]
    report = import_labels(ds.layout, _write_csv(tmp_path / "f.csv", ["frame_id", "label", "annotator"],
                                                 [[ok, "go", "ann"], [ok, "go", ""]]))
    assert report.written == 1 and report.problems[0].what.startswith("without an annotator")


def test_import_queue_walks_candidates_until_target(ds: FactoryDataset, tmp_path: Path) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=4)
    src = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    report = import_queue_labels(ds.layout, src, annotator="sim", queue="train")
    queue = read_queue(ds.layout, "train", "candidates")
    walked = queue[: report.queue_walked]
    current = LabelStore(ds.layout.labels_db).current_for("sim")
    assert set(current) == set(walked)  # only queue frames, in order
    assert all(e.queue == "train/candidates" for e in current.values())
    assert {f: e.label for f, e in current.items()} == {f: truth_label(ds.truth[f]) for f in walked}
    assert report.negatives == 4 and sum(not ds.truth[f] for f in walked) == 4
    assert not ds.truth[walked[-1]]  # stopped right at the 4th NO GO
    assert report.unused > 0  # other frames of the file were not applied
    # running it again changes nothing; the test split is untouched
    again = import_queue_labels(ds.layout, src, annotator="sim", queue="train")
    assert again.written == 0 and again.negatives == 4
    materialise_sets(ds.layout)
    neg = [r for r in read_parquet(LABELED, ds.layout.labeled("train")).to_pylist() if r["role"] == "negative"]
    assert len(neg) == 4


def test_import_queue_extends_the_queue_when_needed(ds: FactoryDataset, tmp_path: Path) -> None:
    info = make_split(ds.layout, ["beta"], positives=5, negatives=2).info
    initial = read_queue(ds.layout, "train", "candidates")
    assert len(initial) == CANDIDATE_FACTOR * 2
    pool = [f for f in sorted(ds.truth) if not f.startswith("rec01")]
    order = [f for f in seeded_order(pool, info.seed, "candidates") if f not in
             set(read_queue(ds.layout, "train", "positives"))]
    # a file where the only NO GO frames lie beyond the initial queue (ranks 10 and 13)
    rows = [[f, "no_go" if i in (10, 13) else "go"] for i, f in enumerate(order)]
    src = _write_csv(tmp_path / "in.csv", ["frame_id", "label"], rows)
    report = import_queue_labels(ds.layout, src, annotator="ann", queue="train")
    assert report.negatives == 2 and report.queue_walked == 14
    assert report.queue_extended >= 14 - len(initial)
    queue = read_queue(ds.layout, "train", "candidates")
    assert queue[: len(initial)] == initial and len(queue) >= 14
    assert set(LabelStore(ds.layout.labels_db).current_for("ann")) == set(queue[:14])


def test_import_queue_warns_when_the_pool_is_exhausted(ds: FactoryDataset, tmp_path: Path) -> None:
    make_split(ds.layout, ["beta"], positives=5, negatives=40)
    src = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    report = import_queue_labels(ds.layout, src, annotator="sim", queue="test")
    nogo_in_pool = sum(not t for f, t in ds.truth.items() if f.startswith("rec01")
                       and f in set(read_queue(ds.layout, "test", "candidates")))
    assert report.queue_walked == 48 == len(read_queue(ds.layout, "test", "candidates"))
    assert report.negatives == nogo_in_pool < 40
    assert any(f"{nogo_in_pool} NO GO found for a target of 40" in w for w in report.warnings)


def test_import_queue_val_labels_only_the_val_queue(held: FactoryDataset, tmp_path: Path) -> None:
    make_split(held.layout, ["delta"], val_buildings=["gamma"], positives=5, negatives=3)
    src = write_truth_csv(held, tmp_path / "truth_labels.csv")
    report = import_queue_labels(held.layout, src, annotator="sim", queue="val")
    assert report.queue == "val" and report.negatives == 3 and "queue val/candidates" in report.render()
    current = LabelStore(held.layout.labels_db).current_for("sim")
    queue = read_queue(held.layout, "val", "candidates")
    assert set(current) == set(queue[: report.queue_walked])
    assert all(e.queue == "val/candidates" for e in current.values())
    assert {f.split(":")[0][:5] for f in current} == {"rec02"}  # gamma's recordings only
    materialise_sets(held.layout)
    rows = read_parquet(LABELED, held.layout.labeled("val")).to_pylist()
    assert sum(r["role"] == "negative" for r in rows) == 3 and {r["building"] for r in rows} == {"gamma"}


def test_import_queue_needs_split_and_annotator(ds: FactoryDataset, tmp_path: Path) -> None:
    src = write_truth_csv(ds, tmp_path / "truth_labels.csv")
    from pipeline.errors import SplitError

    with pytest.raises(SplitError, match="run `gonogo-data split` first"):
        import_queue_labels(ds.layout, src, annotator="sim", queue="train")
    with pytest.raises(LabelError, match="labelled by one annotator"):
        import_queue_labels(ds.layout, src, annotator=None, queue="train")


def test_export_events_parquet_includes_retracts(ds: FactoryDataset, tmp_path: Path) -> None:
    store = LabelStore(ds.layout.labels_db)
    a, b = sorted(ds.truth)[:2]
    store.add(a, "go", "ann")
    store.add(b, "no_go", "ann", queue="test/candidates")
    store.undo_last("ann")
    out = tmp_path / "events.parquet"
    assert export_labels(ds.layout, out, events=True) == 3
    table = read_parquet(LABEL_EXPORT, out)
    assert table.column("label").to_pylist() == ["go", "no_go", "retract"]
    assert table.column("queue").to_pylist() == [None, "test/candidates", "test/candidates"]
    assert export_labels(ds.layout, tmp_path / "current.parquet") == 1
    # replaying the event log gives the same current labels
    fresh = tmp_path / "fresh"
    import shutil

    shutil.copytree(ds.layout.root, fresh, ignore=shutil.ignore_patterns("labels.sqlite*"))
    from schemas.layout import DatasetLayout

    import_labels(DatasetLayout(fresh), out)
    assert {e.frame_id for e in LabelStore(DatasetLayout(fresh).labels_db).current()} == {a}
    with pytest.raises(LabelError, match="unknown output type"):
        export_labels(ds.layout, tmp_path / "x.txt")
