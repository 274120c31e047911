"""Bad sources: one error line each, exit code 1, every other source still ingested."""

from __future__ import annotations

from pathlib import Path

import cv2

from simulator.writers import CameraSample, LogWriter, OdomSample
from tests.logfixtures import T0_NS, fixture_frame, truncate, write_garbage, write_log
from tests.pipeline.ingest.conftest import frames_of, recordings_of, run_ingest

S = 1_000_000_000


def _error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error: ")]


def test_ingest_bad_sources_fail_alone(tmp_path: Path) -> None:
    good = write_log(tmp_path / "alpha" / "good.bag", "rosbag1", n_frames=30, width=160, height=120)
    cut = write_log(tmp_path / "alpha" / "cut.bag", "rosbag1", n_frames=30, width=160, height=120)
    truncate(cut.path, 0.02)  # inside its 4,109-byte bag header: nothing to salvage (a later cut is salvaged)
    nocam = write_log(tmp_path / "alpha" / "nocam.bag", "rosbag1", n_frames=30, width=160, height=120,
                      with_camera=False)
    nomotion = write_log(tmp_path / "alpha" / "nomotion.mcap", "mcap", n_frames=30, width=160, height=120,
                         with_odom=False, with_cmd_vel=False)
    garbage = write_garbage(tmp_path / "alpha" / "garbage.bag")
    res = run_ingest(cut.path, good.path, nocam.path, nomotion.path, garbage, tmp_path / "missing.bag",
                     "--dataset", tmp_path / "ds")
    assert res.exit_code == 1
    errors = _error_lines(res.stderr)
    assert len(errors) == 5, res.stderr
    by_file = {name: [e for e in errors if name in e] for name in
               ("cut.bag", "nocam.bag", "nomotion.mcap", "garbage.bag", "missing.bag")}
    assert all(len(v) == 1 for v in by_file.values()), by_file
    assert "the file ends inside its ROS1 bag header" in by_file["cut.bag"][0]
    assert "no camera topic" in by_file["nocam.bag"][0]
    assert "no motion topic" in by_file["nomotion.mcap"][0]
    assert "does not exist" in by_file["missing.bag"][0]
    assert all("; " in e for e in errors)  # <thing>: <problem>; <what to do>
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["name"] == "good.bag"
    assert "good.bag: ingested" in res.stdout


def test_ingest_corrupt_image_is_skipped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "alpha" / "bad_frame.bag"
    with LogWriter(path, "rosbag1") as w:
        for k in range(-15, 200):
            t = T0_NS + k * S // 30
            w.write_odom(OdomSample(t + 1000, t, 0.5 * k / 30, 0.0, 0.0, 0.5, 0.0))
        for i in range(90):
            t = T0_NS + i * S // 15
            if i == 15:  # the frame chosen for slot 3
                w.write_camera_message(t + 2000, t, b"\xff\xd8\xff\xe0 definitely not a jpeg", "jpeg")
            else:
                data = cv2.imencode(".jpg", fixture_frame(i, 160, 120))[1].tobytes()
                w.write_camera_message(t + 2000, t, data, "jpeg")
    res = run_ingest(path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    assert "warning: " in res.stderr and "1 of 19 sampled camera frames could not be decoded" in res.stderr
    slots = [r["sample_index"] for r in frames_of(tmp_path / "ds")]
    assert 3 not in slots and len(slots) == 18
    assert all(r["auto_label"] == "unlabeled" for r in frames_of(tmp_path / "ds") if 0 <= r["sample_index"] <= 8)


def test_ingest_nothing_to_ingest_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    res = run_ingest(tmp_path / "empty", "--dataset", tmp_path / "ds")
    assert res.exit_code == 1 and "no logs found" in res.stderr
    write_log(tmp_path / "a" / "x.bag", "rosbag1", n_frames=10, width=160, height=120)
    res = run_ingest(tmp_path / "a" / "x.bag", "--dataset", tmp_path / "ds", "--camera-topic", "/odom")
    assert res.exit_code == 1 and "is a nav_msgs/msg/Odometry, not a camera topic" in res.stderr
    assert CameraSample  # the writers' API this file relies on
