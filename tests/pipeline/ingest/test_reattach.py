"""Hand labels survive every re-ingest: re-attached within half a sampling period, or a refusal that changes nothing.

Before: ``--fps 2`` after ``--fps 3`` silently detached 19 of 50 hand labels, and ``--time-offset 0.2`` on a
video changed all its frame ids.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pyarrow.parquet as pq

from pipeline.ingest.reattach import plan_reattach
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import frames_of, recordings_of, run_ingest


def _label(ds: Path, items: list[tuple[str, str]], who: str = "ann") -> LabelStore:
    store = LabelStore(DatasetLayout(ds).labels_db)
    for fid, label in items:
        store.add(fid, label, who, queue="train/candidates")
    return store


def _attached(ds: Path, store: LabelStore) -> dict[str, str]:
    ids = {r["frame_id"] for r in frames_of(ds)}
    return {e.frame_id: e.label for e in store.current() if e.frame_id in ids}


def test_fps_change_reattaches_every_hand_label(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=450, width=160, height=120)
    ds = tmp_path / "ds"
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds).exit_code == 0
    rows = frames_of(ds)
    labelled = [r["frame_id"] for r in rows[::2]][:50]  # 50 labels, every other frame: no two compete
    store = _label(ds, [(f, "no_go") for f in labelled])
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--fps", "2")
    assert res.exit_code == 0, res.output
    assert "re-attached" in res.stderr
    attached = _attached(ds, store)
    assert len(attached) >= 40 and set(attached.values()) == {"no_go"}  # neighbours may merge onto one frame
    moved = [e for e in store.events() if e.source == "reattach"]
    assert moved and all(e.annotator == "ann" and e.queue == "train/candidates" for e in moved)
    old_stamp = {r["frame_id"]: r["stamp_ns"] for r in rows}
    new_stamp = {r["frame_id"]: r["stamp_ns"] for r in frames_of(ds)}
    for e in moved:  # each moved label sits within half the new period (0.25 s) of a frame that had one
        assert min(abs(new_stamp[e.frame_id] - old_stamp[f]) for f in labelled) <= 250_000_000
    before = len(store.events())
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--fps", "2").exit_code == 0
    assert len(store.events()) == before  # up to date: nothing moves again


def test_labels_that_cannot_be_placed_refuse_the_reingest_and_change_nothing(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=150, width=160, height=120)
    ds = tmp_path / "ds"
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds).exit_code == 0
    rows = frames_of(ds)
    # two neighbours with different labels by one annotator: at 1 fps both are nearest the same new frame
    store = _label(ds, [(rows[3]["frame_id"], "go"), (rows[4]["frame_id"], "no_go")])
    layout = DatasetLayout(ds)
    before = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file() and "labels.sqlite" not in
              p.name and p.suffix != ".png"}
    images = sorted(layout.images_root.rglob("*.png"))
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--fps", "1")
    assert res.exit_code == 1
    assert "would detach 1 hand label(s)" in res.stderr and "--force" in res.stderr
    assert {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file() and "labels.sqlite" not in
            p.name and p.suffix != ".png"} == before
    assert sorted(layout.images_root.rglob("*.png")) == images  # the new images were taken back
    assert not [e for e in store.events() if e.source == "reattach"]
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--fps", "1", "--force")
    assert res.exit_code == 0, res.output
    assert "--force: 1 hand label(s) are detached" in res.stderr
    assert _attached(ds, store) == {rows[3]["frame_id"]: "go"}  # 1 s is a sample at 1 fps too: it stays
    assert store.count() == 2  # nothing deleted: the detached label (1.33 s) is still in the log


def test_plan_is_idempotent_when_the_label_is_already_on_its_new_frame(tmp_path: Path) -> None:
    store = LabelStore(tmp_path / "labels.sqlite")
    store.add("r:1000:front", "go", "ann")
    store.add("r:1100:front", "go", "ann")  # as a killed re-ingest left it: moved, not yet committed
    plan = plan_reattach(store, [("r:1000:front", 1000)], [("r:1100:front", 1100)], 500)
    assert plan.moves == () and plan.already == 1 and plan.unplaced == ()
    plan = plan_reattach(store, [("r:1000:front", 1000)], [("r:1900:front", 1900)], 500)
    assert plan.unplaced and "no new frame within" in plan.unplaced[0].reason


def test_video_time_offset_and_a_corrected_odometry_file_keep_every_frame_id(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "hall" / "clip.mp4", "video", n_frames=60, width=320, height=240)
    ds = tmp_path / "ds"
    assert run_ingest(truth.path, "--dataset", ds).exit_code == 0
    (rec,) = recordings_of(ds)
    ids = [r["frame_id"] for r in frames_of(ds)]
    store = _label(ds, [(ids[2], "no_go"), (ids[5], "go")])
    res = run_ingest(truth.path, "--dataset", ds, "--time-offset", "0.2")
    assert res.exit_code == 0, res.output
    assert [r["frame_id"] for r in frames_of(ds)] == ids  # the presentation time names a video frame
    odo = tmp_path / "hall" / "clip.odometry.csv"
    lines = odo.read_text().splitlines()
    odo.write_text("\n".join(lines[:-3]) + "\n")  # a corrected (trimmed) odometry file
    res = run_ingest(truth.path, "--dataset", ds, "--time-offset", "0.2")
    assert res.exit_code == 0, res.output
    assert "up to date" not in res.stdout  # the new odometry is read ...
    (rec2,) = recordings_of(ds)
    assert rec2["recording_id"] == rec["recording_id"]  # ... under the same id
    assert [r["frame_id"] for r in frames_of(ds)] == ids
    assert _attached(ds, store) == {ids[2]: "no_go", ids[5]: "go"}
    assert not [e for e in store.events() if e.source == "reattach"]


def test_one_log_under_two_buildings_is_an_error(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=30, width=160, height=120)
    (tmp_path / "beta").mkdir()
    shutil.copy(tmp_path / "alpha" / "a.bag", tmp_path / "beta" / "a.bag")
    ds = tmp_path / "ds"
    res = run_ingest(tmp_path / "alpha" / "a.bag", tmp_path / "beta" / "a.bag", "--dataset", ds)
    assert res.exit_code == 1
    assert "which is in building 'alpha', not 'beta'" in res.stderr and "--building alpha" in res.stderr
    (rec,) = recordings_of(ds)
    assert rec["building"] == "alpha"
    assert set(pq.read_table(DatasetLayout(ds).frames_part(rec["recording_id"])).column("building").to_pylist()) \
        == {"alpha"}


def test_a_dataset_from_the_older_sampling_is_reingested_with_its_labels_reattached(tmp_path: Path) -> None:
    import json

    import pyarrow as pa

    from schemas.io import read_parquet, write_parquet
    from schemas.tables import FRAMES, RECORDINGS

    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=150, width=160, height=120)
    ds = tmp_path / "ds"
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds).exit_code == 0
    layout = DatasetLayout(ds)
    (rec,) = recordings_of(ds)
    rid = rec["recording_id"]
    # make it look like the older grid sampler's output: every sample one camera frame (67 ms) later, and no
    # algorithm version among the parameters
    part = read_parquet(FRAMES, layout.frames_part(rid)).to_pylist()
    for r in part:
        r["stamp_ns"] += 66_666_667
        fid = r["frame_id"].split(":")
        r["frame_id"] = ":".join([fid[0], str(int(fid[1]) + 66_666_667), *fid[2:]])
    write_parquet(FRAMES, FRAMES.from_rows(part, layout.frames_part(rid)), layout.frames_part(rid))
    params = json.loads(rec["params"])
    params.pop("algorithm")
    rec["params"] = json.dumps(params, sort_keys=True)
    write_parquet(RECORDINGS, RECORDINGS.from_rows([rec], layout.recordings), layout.recordings)
    old_ids = [r["frame_id"] for r in part if not r["flipped"]]
    store = _label(ds, [(old_ids[k], "go" if k % 3 else "no_go") for k in range(20)])
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds)
    assert res.exit_code == 0, res.output
    assert "ingested by an older ingest" in res.stderr and "re-attached 20 hand label(s)" in res.stderr
    attached = _attached(ds, store)
    assert len(attached) == 20 and sorted(attached.values()) == sorted("go" if k % 3 else "no_go" for k in range(20))
    assert pa.array(list(attached)).to_pylist() == [r["frame_id"] for r in frames_of(ds)][:20]
