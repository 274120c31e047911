"""The labelling app's data layer on real datasets (factory Parquet + PNG, and a real ingested ROS1 bag)."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from labeling_app import data
from pipeline.dataset.images import load_frame_image
from pipeline.dataset.manifest import read_frames
from pipeline.errors import DatasetError
from pipeline.ingest.engine import IngestParams, ingest_paths
from pipeline.labels.store import LabelEvent
from tests.factories import FactoryDataset
from tests.logfixtures import write_log


def test_upscale_is_nearest_neighbour() -> None:
    img = np.arange(2 * 2 * 3, dtype=np.uint8).reshape(2, 2, 3)
    big = data.upscale(img, 4)
    assert big.shape == (8, 8, 3)
    assert (big[:4, :4] == img[0, 0]).all() and (big[4:, 4:] == img[1, 1]).all()
    assert set(np.unique(big)) == set(np.unique(img))  # no blended values


def test_build_manifest_unflipped_neighbours_and_trace(dataset: FactoryDataset) -> None:
    m = data.build_manifest(dataset.layout)
    assert len(m) == 180 and not any(str(f).endswith(":flip") for f in m.frame_ids)
    assert not m.columns["speed_mps"].flags.writeable  # shared between sessions: read-only
    frames = read_frames(dataset.layout).to_pylist()
    by_index = {(r["recording_id"], r["sample_index"]): r["frame_id"] for r in frames if not r["flipped"]}
    rec = "rec01000000"
    info = data.frame_info(m, by_index[(rec, 30)])
    assert info is not None
    assert info.previous == by_index[(rec, 29)] and info.next == by_index[(rec, 31)]
    assert info.building == "beta" and info.recording is not None and info.recording.name == "rec0.bag"
    assert info.trace.window == (25, 33) and info.trace.v_th == pytest.approx(0.3)
    assert info.trace.sample_index.tolist() == list(range(30 - data.TRACE_HALF_WIDTH, 30 + data.TRACE_HALF_WIDTH + 1))
    assert info.t_rel_s == pytest.approx(10.0, abs=1e-6)
    edge = data.frame_info(m, by_index[(rec, 0)])
    assert edge is not None and edge.previous is None and edge.trace.sample_index[0] == 0
    assert data.frame_info(m, "nope:1:front") is None


def test_image_cache_refuses_escaping_path_and_caches(dataset: FactoryDataset) -> None:
    cache = data.ImageCache(dataset.layout.root)
    m = data.build_manifest(dataset.layout)
    path = data.image_path_of(m, str(m.frame_ids[0]))
    assert path is not None
    res = cache.get(path)
    assert res.image is not None and res.image.shape == (128, 128, 3) and res.width(4) == 512
    assert res.png is not None and res.png.startswith(b"\x89PNG")  # the 128 px PNG; the browser enlarges it
    assert np.array_equal(cv2.cvtColor(cv2.imdecode(np.frombuffer(res.png, np.uint8), cv2.IMREAD_COLOR),
                                       cv2.COLOR_BGR2RGB), load_frame_image(dataset.layout, path))
    assert cache.get(path) is res
    bad = cache.get("../../etc/passwd")
    assert bad.png is None and bad.error is not None and "path escapes the dataset directory" in bad.error
    missing = cache.get("images/none.png")
    assert missing.png is None and missing.error is not None and "missing or unreadable" in missing.error
    info = data.frame_info(m, str(m.frame_ids[0]))
    assert info is not None
    trace = cache.trace(info)
    assert trace.startswith(b"\x89PNG") and cache.trace(info) is trace


def _ev(fid: str, label: str) -> LabelEvent:
    return LabelEvent(1, fid, label, "ann", "2026-01-01T00:00:00+00:00", "app", "train/positives")


def test_positives_review_queue_replaces_rejected() -> None:
    order = [f"f{i}" for i in range(10)]
    assert data.positives_review_queue(order, 3, {}) == ["f0", "f1", "f2"]
    mine = {"f1": _ev("f1", "no_go"), "f2": _ev("f2", "unsure"), "f0": _ev("f0", "go")}
    assert data.positives_review_queue(order, 3, mine) == ["f0", "f1", "f2", "f3", "f4"]
    assert data.positives_review_queue(order[:2], 3, {}) == ["f0", "f1"]


def test_open_layout_errors(tmp_path: Path, dataset: FactoryDataset) -> None:
    with pytest.raises(DatasetError, match="no such directory"):
        data.open_layout(tmp_path / "missing")
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="not a directory"):
        data.open_layout(tmp_path / "file")
    assert data.open_layout(dataset.layout.root).root == dataset.layout.root


def test_labels_signature_changes_with_each_label(dataset: FactoryDataset) -> None:
    from tests.labeling_app.conftest import store_of

    store = store_of(dataset)
    before = data.labels_signature(dataset.layout)
    store.add("a:1:front", "go", "ann")
    after = data.labels_signature(dataset.layout)
    assert after != before


def test_source_frame_from_the_original_log(tmp_path: Path) -> None:
    logs = tmp_path / "logs" / "hall"
    logs.mkdir(parents=True)
    write_log(logs / "rec.bag", "rosbag1", n_frames=30, width=320, height=240)
    ingest_paths([tmp_path / "logs"], tmp_path / "ds", IngestParams(camera="plain", workers=1))
    from schemas.layout import DatasetLayout

    m = data.build_manifest(DatasetLayout(tmp_path / "ds"))
    info = data.frame_info(m, str(m.frame_ids[1]))
    assert info is not None
    got = data.source_frame(m, info)
    assert got.error is None and got.image is not None and got.image.shape == (240, 320, 3)
    # a log replaced by other content since ingest is not shown
    shutil.move(logs / "rec.bag", tmp_path / "kept.bag")
    write_log(logs / "rec.bag", "rosbag1", n_frames=31, width=320, height=240)
    changed = data.source_frame(m, info)
    assert changed.image is None and changed.error is not None and "changed since ingest" in changed.error
    (logs / "rec.bag").unlink()
    gone = data.source_frame(m, info)
    assert gone.image is None and gone.error is not None and "source log not found" in gone.error


def test_source_frame_relative_path_next_to_the_dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    (work / "logs" / "hall").mkdir(parents=True)
    write_log(work / "logs" / "hall" / "rec.bag", "rosbag1", n_frames=30, width=320, height=240)
    monkeypatch.chdir(work)
    ingest_paths([Path("logs")], Path("ds"), IngestParams(camera="plain", workers=1))  # a relative path is kept
    from schemas.layout import DatasetLayout

    m = data.build_manifest(DatasetLayout(work / "ds"))
    info = data.frame_info(m, str(m.frame_ids[0]))
    assert info is not None and info.recording is not None and not Path(info.recording.path).is_absolute()
    monkeypatch.chdir(tmp_path)  # the app runs elsewhere: the log is found next to the dataset
    got = data.source_frame(m, info, work / "ds")
    assert got.error is None and got.image is not None
    assert data.source_frame(m, info).error is not None  # without the dataset root it is not found


def test_split_progress_matches_dataset_status(dataset: FactoryDataset) -> None:
    from pipeline.curation.sets import read_queue
    from pipeline.curation.status import dataset_status
    from tests.labeling_app.conftest import store_of

    layout = dataset.layout
    store = store_of(dataset)
    cand, pos = read_queue(layout, "train", "candidates"), read_queue(layout, "train", "positives")
    store.add_many([(cand[0], "no_go"), (cand[1], "go"), (cand[2], "no_go"), (cand[3], "unsure"),
                    (pos[0], "no_go"), (pos[1], "go")], "ann", source="app")
    store.add_many([(cand[0], "no_go"), (cand[1], "no_go"), (cand[2], "no_go")], "bea", source="app")
    store.add_many([(cand[0], "go")], "cy", source="app")
    m = data.build_manifest(layout)
    split = data.SplitView(frozenset({"gamma"}), frozenset({"alpha", "beta"}), 5, 3, 0)
    index = data.split_index.__wrapped__("r", (), ("", 0, 0), m, split)  # type: ignore[attr-defined]
    for name in ("train", "test"):
        got = data.split_progress(index, split, name, store.events(), store.current(), read_queue(layout, name,
                                  "positives"), read_queue(layout, name, "candidates"))
        want = dataset_status(layout)["splits"][name]  # type: ignore[index]
        assert (got.primary, got.hand_go, got.hand_no_go, got.unsure, got.positives_selected,
                got.rejected_positives, got.candidates_remaining, got.kappa, got.kappa_with, got.overlap) == \
            (want["primary_annotator"], want["hand_go"], want["hand_no_go"], want["unsure"],
             want["positives_selected"], want["rejected_positives"], want["candidates_remaining"], want["kappa"],
             want["kappa_with"], want["overlap"])
        assert got.negatives == want["negatives_selected"]
    train = data.split_progress(index, split, "train", store.events(), store.current(), pos, cand)
    assert train.primary == "ann" and train.negatives == 2 and train.rejected_positives == 1


def test_split_index_keeps_calibration_parts_out_and_matches_status(val_dataset: FactoryDataset) -> None:
    from pipeline.curation.sets import read_queue, split_frame_ids
    from pipeline.curation.status import dataset_status
    from tests.labeling_app.conftest import store_of

    layout = val_dataset.layout
    view = data.load_split_view.__wrapped__(str(layout.root), ("", 0, 0))  # type: ignore[attr-defined]
    assert view.splits == ("train", "val", "test") and view.of_building("gamma") == "val"
    m = data.build_manifest(layout)
    index = data.split_index.__wrapped__("r", (), ("", 0, 0), m, view)  # type: ignore[attr-defined]
    for name in view.splits:
        assert index.frames[name] == split_frame_ids(layout, name)  # the evaluation part only
    assert len(index.frames["val"]) == 60 and len(index.frames["train"]) == 240
    store = store_of(val_dataset)
    cand, pos = read_queue(layout, "val", "candidates"), read_queue(layout, "val", "positives")
    store.add_many([(cand[0], "no_go"), (cand[1], "go"), (pos[0], "unsure")], "ann", source="app")
    got = data.split_progress(index, view, "val", store.events(), store.current(), pos, cand)
    want = dataset_status(layout)["splits"]["val"]  # type: ignore[index]
    assert (got.primary, got.hand_go, got.hand_no_go, got.unsure, got.positives_selected, got.rejected_positives,
            got.candidates_remaining) == (want["primary_annotator"], want["hand_go"], want["hand_no_go"],
                                          want["unsure"], want["positives_selected"], want["rejected_positives"],
                                          want["candidates_remaining"])


def test_render_trace_marks_window_threshold_and_frame(dataset: FactoryDataset) -> None:
    m = data.build_manifest(dataset.layout)
    info = data.frame_info(m, str(m.frame_ids[30]))
    assert info is not None
    img = data.render_trace(info.trace)
    assert img.shape == (data.TRACE_SIZE[1], data.TRACE_SIZE[0], 3) and img.dtype == np.uint8
    colours = {tuple(int(v) for v in c) for c in img.reshape(-1, 3)}
    assert {(214, 230, 250), (214, 39, 40), (255, 127, 14)} <= colours  # window, v_th, this frame
    nan = data.SpeedTrace(np.arange(5), np.full(5, np.nan), 2, (-3, 5), float("nan"))
    assert data.render_trace(nan).shape == img.shape  # unknown speed still draws (axes only)
