"""`gonogo-data ingest` through the real CLI: the closing summary line, and ROS1 bags cut short.

Every log here is real, written by :mod:`tests.logfixtures` (rosbags' writers, the mcap writer) into tmp_path.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from pipeline.cli import app
from pipeline.dataset.manifest import read_frames
from schemas.layout import DatasetLayout
from tests.logfixtures import FixtureTruth, copy_log, truncate, write_garbage, write_log


def _ingest(*args: object) -> Result:
    return CliRunner(env={"COLUMNS": "200"}).invoke(app, ["ingest", *(str(a) for a in args)])


def _counts(dataset: Path) -> tuple[int, int]:
    """(unflipped frames, auto-positive unflipped frames) in the dataset."""
    rows = [r for r in read_frames(DatasetLayout(dataset)).to_pylist() if not r["flipped"]]
    return len(rows), sum(r["auto_label"] == "positive" for r in rows)


def _summary(res: Result) -> str:
    lines = [line for line in res.stdout.splitlines() if line.startswith("summary:")]
    assert len(lines) == 1, res.stdout
    assert res.stdout.splitlines()[-1] == lines[0]  # the last line on the terminal
    return lines[0]


def test_every_ingest_ends_with_one_summary_line(tmp_path: Path) -> None:
    logs = tmp_path / "logs" / "alpha"
    write_log(logs / "a.bag", "rosbag1", n_frames=60, width=160, height=120)
    write_log(logs / "b.mcap", "mcap", n_frames=45, width=160, height=120, speed_profile=lambda t: 0.1 + 0.2 * t)
    bad = write_garbage(logs / "garbage.bag")
    ds = tmp_path / "ds"

    res = _ingest(tmp_path / "logs", "--dataset", ds)
    assert res.exit_code == 1
    assert any(line.startswith(f"error: {bad}: ") for line in res.stderr.splitlines())
    frames, positives = _counts(ds)
    assert 0 < positives < frames
    assert _summary(res) == f"summary: 2 ingested, 1 failed; {frames:,} frames, {positives:,} positive"

    res = _ingest(tmp_path / "logs", "--dataset", ds, "--v-th", "0.65")  # only the labels change
    assert res.exit_code == 1
    frames, relabelled_positives = _counts(ds)
    assert relabelled_positives != positives
    assert _summary(res) == f"summary: 2 relabelled, 1 failed; {frames:,} frames, {relabelled_positives:,} positive"

    bad.unlink()
    res = _ingest(tmp_path / "logs", "--dataset", ds, "--v-th", "0.65")
    assert res.exit_code == 0, res.output
    assert _summary(res) == f"summary: 2 up to date; {frames:,} frames, {relabelled_positives:,} positive"

    write_log(logs / "c.bag", "rosbag1", n_frames=30, width=160, height=120)
    res = _ingest(tmp_path / "logs", "--dataset", ds, "--v-th", "0.65", "--dry-run")
    assert res.exit_code == 0, res.output
    assert re.fullmatch(r"summary: 1 would ingest, 2 up to date; about [\d,]+ frames", _summary(res))


def test_ingest_json_is_one_object_a_script_can_read(tmp_path: Path) -> None:
    logs = tmp_path / "logs" / "alpha"
    write_log(logs / "a.bag", "rosbag1", n_frames=60, width=160, height=120)
    bad = write_garbage(logs / "garbage.bag")
    ds = tmp_path / "ds"
    res = _ingest(tmp_path / "logs", "-d", ds, "--json")
    assert res.exit_code == 1
    doc = json.loads(res.stdout)  # stdout is the JSON alone; errors stay on stderr
    assert any(line.startswith(f"error: {bad}: ") for line in res.stderr.splitlines())
    by_path = {Path(s["path"]).name: s for s in doc["sources"]}
    good = by_path["a.bag"]
    frames, positives = _counts(ds)
    assert good["status"] == "ingested" and good["frames"] == frames and good["positives"] == positives
    assert good["building"] == "alpha" and good["recording_id"] and good["time_base"]
    assert by_path["garbage.bag"]["status"] == "failed" and by_path["garbage.bag"]["error"]
    assert doc["summary"] == {"statuses": {"failed": 1, "ingested": 1}, "frames": frames, "positives": positives,
                              "estimate": False}
    dry = json.loads(_ingest(tmp_path / "logs" / "alpha" / "a.bag", "-d", ds, "--dry-run", "--json").stdout)
    assert dry["sources"][0]["status"] == "up to date" and dry["summary"]["statuses"] == {"up to date": 1}


def test_a_dry_run_shows_the_duration_and_each_topics_messages_and_rate(tmp_path: Path) -> None:
    log = write_log(tmp_path / "alpha" / "c.bag", "rosbag1", n_frames=60, width=160, height=120)
    res = _ingest(tmp_path / "alpha" / "c.bag", "-d", tmp_path / "ds", "--dry-run", "--json")
    assert res.exit_code == 0, res.output
    source = json.loads(res.stdout)["sources"][0]
    assert source["status"] == "would ingest" and source["duration_s"] > 0
    topics = {t: (kind, n) for t, kind, n in source["topics"]}
    camera_kind, camera_n = topics[source["camera_topic"]]
    assert camera_kind.startswith("sensor_msgs/msg/") and camera_n == 60
    line = _ingest(log.path, "-d", tmp_path / "ds", "--dry-run").stdout.splitlines()[0]
    assert f"; duration {source['duration_s']:.1f} s; topics: " in line
    assert f"{source['camera_topic']} ({camera_kind}) 60 messages {60 / source['duration_s']:.1f} Hz" in line
    assert not (tmp_path / "ds").exists()


def test_an_ingest_where_everything_fails_still_ends_with_its_summary(tmp_path: Path) -> None:
    res = _ingest(write_garbage(tmp_path / "alpha" / "g.mcap"), tmp_path / "missing.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 1
    assert _summary(res) == "summary: 2 failed; 0 frames, 0 positive"


# --- ROS1 bags cut short --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[FixtureTruth, list[int]]:
    """A 45-frame 1280x720 JPEG bag (three 1 MiB chunks) and the stamps an intact ingest samples from it."""
    root = tmp_path_factory.mktemp("walk")
    truth = write_log(root / "alpha" / "walk.bag", "rosbag1", n_frames=45, fps=15.0)
    res = _ingest(truth.path, "--dataset", root / "ds", "--no-preview")
    assert res.exit_code == 0, res.output
    rows = [r for r in read_frames(DatasetLayout(root / "ds")).to_pylist() if not r["flipped"]]
    return truth, sorted(r["stamp_ns"] for r in rows)


@pytest.mark.parametrize("fraction", [0.5, 0.9, 0.999])
def test_a_cut_ros1_bag_ingests_the_frames_before_the_cut(
    tmp_path: Path, walk: tuple[FixtureTruth, list[int]], fraction: float
) -> None:
    truth, intact = walk
    cut = copy_log(truth.path, tmp_path / "alpha" / "walk.bag")
    size = truncate(cut, fraction)
    res = _ingest(cut, "--dataset", tmp_path / "ds", "--no-preview")
    assert res.exit_code == 0, res.output
    warning = [line for line in res.stderr.splitlines() if "salvaged" in line]
    assert len(warning) == 1, res.stderr
    m = re.fullmatch(rf"warning: {re.escape(str(cut))}: salvaged (\d+) camera and (\d+) odometry messages .* up to "
                     rf"byte [\d,]+ of {size:,}; the rest of the file is damaged: .+", warning[0])
    assert m, warning[0]
    n_camera = int(m.group(1))
    last_camera = int(truth.frame_stamp_ns[n_camera - 1])
    rows = [r for r in read_frames(DatasetLayout(tmp_path / "ds")).to_pylist() if not r["flipped"]]
    stamps = sorted(r["stamp_ns"] for r in rows)
    # the same sampled frames as the intact bag up to the last camera message before the cut; the next grid slot
    # may take that message too, when it is within half a sampling period of the slot
    before = [s for s in intact if s <= last_camera]
    assert stamps[: len(before)] == before and len(stamps) - len(before) in (0, 1)
    if len(stamps) > len(before):
        assert stamps[-1] == last_camera and intact[len(before)] - last_camera < 1e9 / 3 / 2
    assert _summary(res).startswith(f"summary: 1 ingested; {len(stamps):,} frames, ")
    if fraction == 0.999:  # only the index was lost
        assert stamps == intact
