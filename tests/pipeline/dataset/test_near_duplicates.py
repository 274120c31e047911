"""Near-duplicate frames: the grouping rule, its column at ingest, and what split, sets and status do with it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from pipeline.curation.sets import extend_candidates, materialise_sets, read_queue
from pipeline.curation.split import make_split
from pipeline.curation.status import dataset_status
from pipeline.dataset.near_duplicates import (
    PIXEL_TOLERANCE,
    distinct_views,
    near_duplicate_groups,
    representatives,
)
from pipeline.labels.store import LabelStore
from schemas.io import read_parquet, write_parquet
from schemas.tables import FRAMES, LABELED
from tests.factories import make_dataset
from tests.logfixtures import fixture_frame, write_log
from tests.pipeline.ingest.conftest import frames_of, run_ingest

RNG = np.random.default_rng(0)
BASE = RNG.integers(80, 170, (64, 64, 3)).astype(np.uint8)


def _shifted(level: float) -> npt.NDArray[np.uint8]:
    return np.clip(BASE.astype(np.float64) + level, 0, 255).astype(np.uint8)


def test_a_still_robot_facing_an_unchanged_view_is_one_group_with_the_first_frame_as_representative() -> None:
    images = [_shifted(0), _shifted(1), _shifted(0.5), _shifted(1.5)]
    groups = near_duplicate_groups([10, 11, 12, 13], [0.0, 0.0, 0.01, -0.02], lambda k: images[k])
    assert groups.tolist() == [10, 10, 10, 10]


def test_moving_frames_unknown_speeds_and_sampling_gaps_never_group() -> None:
    same = [BASE] * 6
    calls: list[int] = []

    def image(k: int) -> npt.NDArray[np.uint8]:
        calls.append(k)
        return same[k]

    groups = near_duplicate_groups([0, 1, 2, 3, 5, 6], [0.5, 0.0, np.nan, 0.0, 0.0, 0.0], image)
    # 0 moves; 1 still (own group); 2 unknown speed; 3 still after an unknown one: own group; 5 after a gap: own
    # group; 6 joins 5
    assert groups.tolist() == [0, 1, 2, 3, 5, 5]
    assert 0 not in calls and 2 not in calls  # images are read only where the robot is still


def test_a_view_that_drifts_past_the_tolerance_from_its_representative_starts_a_new_group() -> None:
    assert PIXEL_TOLERANCE == 3.0
    step = 2.0  # each frame within tolerance (3 grey levels) of the one before, not of the first
    images = [_shifted(i * step) for i in range(4)]
    groups = near_duplicate_groups([0, 1, 2, 3], [0.0] * 4, lambda k: images[k])
    assert groups.tolist() == [0, 0, 2, 2]


def test_representatives_and_distinct_views_of_a_frames_table() -> None:
    t = pa.table({"recording_id": ["a", "a", "a", "b", "b"], "sample_index": pa.array([0, 1, 2, 0, 1], pa.int32()),
                  "view_group": pa.array([0, 0, 2, None, 0], pa.int32())})
    kept, collapsed = representatives(t)
    assert collapsed == 2 and kept.column("sample_index").to_pylist() == [0, 2, 0]
    assert distinct_views(t) == 3
    old = t.drop_columns(["view_group"])  # a dataset ingested before the column keeps every frame
    assert representatives(old) == (old, 0)


def test_ingest_groups_the_frames_of_a_stop_in_front_of_an_obstacle(tmp_path: Path) -> None:
    """A real bag: the robot drives, stops for 3 s in front of an unchanged view, drives on."""
    still = (2.0, 5.0)

    def speed(t: float) -> float:
        return 0.0 if still[0] - 0.5 <= t <= still[1] + 0.5 else 0.6

    def frame(i: int, w: int, h: int) -> npt.NDArray[np.uint8]:
        t = i / 15.0
        return fixture_frame(30 if still[0] - 0.5 <= t <= still[1] + 0.5 else i, w, h)

    write_log(tmp_path / "hall" / "stop.bag", "rosbag1", n_frames=120, fps=15.0, width=160, height=120,
              speed_profile=speed, frame_fn=frame)
    res = run_ingest(tmp_path / "hall" / "stop.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = frames_of(tmp_path / "ds")
    assert all(r["view_group"] is not None for r in rows)
    grouped = [r for r in rows if r["view_group"] != r["sample_index"]]
    stopped = [r for r in rows if still[0] <= (r["stamp_ns"] - rows[0]["stamp_ns"]) / 1e9 <= still[1]]
    assert len(grouped) >= len(stopped) - 2 >= 6  # the stop's frames after its first collapse into it
    assert len({r["view_group"] for r in grouped}) == 1
    moving = [r for r in rows if abs(r["speed_mps"]) > 0.3]
    assert all(r["view_group"] == r["sample_index"] for r in moving)
    part = read_parquet(FRAMES, next((tmp_path / "ds" / "frames").glob("*.parquet"))).to_pylist()
    twins = {r["frame_id"].removesuffix(":flip"): r["view_group"] for r in part if r["flipped"]}
    assert all(twins[r["frame_id"]] == r["view_group"] for r in part if not r["flipped"])


def _group_unlabeled(ds_root: Path, recording: str, first: int, n: int) -> list[str]:
    """Mark frames first+1 .. first+n-1 of a recording as repeats of frame ``first`` (as ingest would for a stop);
    returns the collapsed unflipped ids."""
    path = ds_root / "frames" / f"{recording}.parquet"
    rows = read_parquet(FRAMES, path).to_pylist()
    out = []
    for r in rows:
        r["view_group"] = first if first <= r["sample_index"] < first + n else r["sample_index"]
        if first < r["sample_index"] < first + n and not r["flipped"]:
            out.append(r["frame_id"])
    write_parquet(FRAMES, FRAMES.from_rows(rows, path), path)
    return out


def test_split_sets_and_status_keep_one_frame_per_view_and_count_what_they_collapsed(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", frames_per_recording=48)
    rec = "rec00000000"  # alpha's recording: frames 12-23 are a stop (unlabelled)
    collapsed = _group_unlabeled(ds.layout.root, rec, 12, 12)
    assert len(collapsed) == 11
    report = make_split(ds.layout, ["gamma"], seed=0, positives=5, negatives=40)
    doc = json.loads(ds.layout.split_json.read_text())
    assert doc["splits"]["train"]["near_duplicates"] == 11 and doc["splits"]["test"]["near_duplicates"] == 0
    assert "11 near-duplicate frames collapsed into the view they repeat" in report.render()
    assert extend_candidates(ds.layout, "train", 10) >= 0  # the queue grows along the collapsed seeded order
    queue = set(read_queue(ds.layout, "train", "candidates"))
    assert not queue & set(collapsed)
    assert f"{rec}:" in " ".join(queue)  # the representative and the rest of the recording stay
    # a hand label on a collapsed frame is reported, not silently used or lost
    LabelStore(ds.layout.labels_db).add_many([(collapsed[0], "no_go"), *[(f, "no_go") for f in sorted(queue)[:3]]],
                                             "ann")
    sets = materialise_sets(ds.layout)
    assert any("1 hand-labelled frame(s) repeat another frame's view" in w for w in sets.warnings)
    labeled = read_parquet(LABELED, ds.layout.labeled("train")).column("frame_id").to_pylist()
    assert collapsed[0] not in labeled
    status = dataset_status(ds.layout)
    assert status["splits"]["train"]["near_duplicates"] == 11  # type: ignore[index]
