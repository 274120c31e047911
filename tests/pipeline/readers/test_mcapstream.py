"""One pass over an MCAP file in file order: complete, cut short, damaged, and followed while it grows."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from pipeline.errors import SourceError
from pipeline.readers.mcapstream import GrowingFile, McapStream
from tests.logfixtures import truncate, write_garbage, write_log


def test_stream_yields_every_message_of_a_complete_file(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "a.mcap", "mcap", n_frames=12, fps=15.0)
    stream = McapStream(truth.path)
    msgs = list(stream)
    camera = [m for m in msgs if m.topic == truth.camera_topic]
    odom = [m for m in msgs if m.topic == truth.odom_topic]
    assert stream.ended == "footer" and stream.describe_end() == ""
    assert len(camera) == 12 and len(odom) == len(truth.odom_log_ns)
    assert camera[0].msgtype == "sensor_msgs/msg/CompressedImage" and camera[0].encoding == "cdr"
    assert [m.log_time_ns for m in camera] == truth.frame_log_ns.tolist()


def test_stream_of_a_cut_file_ends_cleanly_with_what_came_before(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "a.mcap", "mcap", n_frames=40, fps=15.0, mcap_chunk_size=64_000)
    full = sum(1 for _ in McapStream(truth.path))
    truncate(truth.path, 0.5)
    stream = McapStream(truth.path)
    n = sum(1 for _ in stream)
    assert 0 < n < full
    assert stream.ended == "truncated" and "stopped inside a record" in stream.describe_end()


def test_stream_refuses_a_file_that_is_not_mcap(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="not an MCAP file"):
        list(McapStream(write_garbage(tmp_path / "x.mcap")))


def test_growing_file_waits_for_whole_reads_and_ends_when_idle(tmp_path: Path) -> None:
    path = tmp_path / "grow.bin"

    def writer() -> None:
        with path.open("wb") as fh:
            for _ in range(3):
                fh.write(b"abcd")
                fh.flush()
                time.sleep(0.15)
            fh.write(b"xy")  # half of a read: never returned

    t = threading.Thread(target=writer)
    t.start()
    f = GrowingFile(path, follow=True, idle_s=0.6)
    got = [f.read(4) for _ in range(4)]
    t.join()
    assert got == [b"abcd", b"abcd", b"abcd", b""]
    assert f.short_tail == 2 and f.waited_s > 0
    f.close()
    assert GrowingFile(path).read(4) == b"abcd"  # not following: the file as it is
