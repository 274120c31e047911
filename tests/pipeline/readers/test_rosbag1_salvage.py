"""A ROS1 bag cut short, or left without its index, is read up to the damage by scanning its chunks.

The bags are real: written by rosbags' ROS1 writer (through :mod:`tests.logfixtures`) with its default 1 MiB
chunks, uncompressed, bz2 and lz4, 45 frames of 1280x720 JPEG, so each bag has three chunks and its index at the
end. Which messages must survive a cut is worked out independently of the scanner, from rosbags' own index of
the intact bag: a message survives when its whole record lies before the cut (uncompressed chunks).
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest
from rosbags.rosbag1 import Reader

from pipeline.errors import SourceError
from pipeline.readers import SourceSpec, decode_frame, open_source
from pipeline.readers.ros1scan import Ros1Scan
from tests.logfixtures import FixtureTruth, copy_log, corrupt, truncate, write_log

COMPRESSIONS = ("none", "bz2", "lz4")
SALVAGE = re.compile(r"salvaged (\d+) camera and (\d+) odometry messages \(and \d+ on other topics\) "
                     r"up to byte ([\d,]+) of ([\d,]+); the rest of the file is damaged: .+")


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FixtureTruth]:
    root = tmp_path_factory.mktemp("ros1")
    out = {}
    for comp in COMPRESSIONS:
        kwargs = {} if comp == "none" else {"compression": comp}
        out[comp] = write_log(root / comp / "walk.bag", "rosbag1", n_frames=45, fps=15.0, **kwargs)  # type: ignore[arg-type]
    return out


def _whole_before(bag: Path, cut: int, topic: str) -> int:
    """Messages of ``topic`` whose record ends at or before byte ``cut`` (uncompressed chunks), by rosbags' index."""
    data = bag.read_bytes()
    with Reader(bag) as reader:
        (conn,) = [c for c in reader.connections if c.topic == topic]
        n = 0
        for entry in reader.indexes[conn.id]:
            at = reader.chunks[entry.chunk_pos].datapos + entry.offset
            hlen = struct.unpack_from("<I", data, at)[0]
            dlen = struct.unpack_from("<I", data, at + 4 + hlen)[0]
            n += at + 8 + hlen + dlen <= cut
        return n


def _read(path: Path, truth: FixtureTruth) -> tuple[list[int], list[int], list[str]]:
    with open_source(SourceSpec(path, "rosbag1")) as reader:
        frames = list(reader.iter_camera(truth.camera_topic))
        for f in frames:
            decode_frame(f, source=path)
        motion = reader.read_motion(truth.odom_topic)
        counts = {t.topic: t.count for t in reader.topics()}
        assert counts[truth.camera_topic] == len(frames) and counts[truth.odom_topic] == len(motion)
        assert reader.format == "rosbag1"
        return [f.log_time_ns for f in frames], motion.log_time_ns.tolist(), list(reader.warnings)


@pytest.mark.parametrize("comp", COMPRESSIONS)
@pytest.mark.parametrize("fraction", [0.5, 0.9, 0.999])
def test_cut_ros1_bag_keeps_every_whole_message_before_the_cut(
    tmp_path: Path, bags: dict[str, FixtureTruth], comp: str, fraction: float
) -> None:
    truth = bags[comp]
    dst = copy_log(truth.path, tmp_path / "cut.bag")
    size = truncate(dst, fraction)
    frames, odom, warnings = _read(dst, truth)
    # a prefix of the log, in log-time order, frames and odometry alike
    assert frames == truth.frame_log_ns[: len(frames)].tolist()
    assert odom == truth.odom_log_ns[: len(odom)].tolist()
    (line,) = [w for w in warnings if "salvaged" in w]
    assert line.startswith(f"{dst}: salvaged ")
    m = SALVAGE.search(line)
    assert m, line
    n_cam, n_odom, upto, total = (int(g.replace(",", "")) for g in m.groups())
    assert (n_cam, n_odom, total) == (len(frames), len(odom), size) and upto <= size
    if comp == "none":  # exactly the messages wholly before the cut
        assert len(frames) == _whole_before(truth.path, size, truth.camera_topic)
        assert len(odom) == _whole_before(truth.path, size, truth.odom_topic)
    if comp != "bz2":  # bz2 decodes in whole 900 kB blocks, so a cut chunk may give nothing
        assert len(frames) >= int(truth.n_frames * fraction) - 3
    if fraction == 0.999:  # only the index was cut off
        assert len(frames) == truth.n_frames


def test_cut_inside_the_bag_header_is_refused_with_a_remedy(tmp_path: Path, bags: dict[str, FixtureTruth]) -> None:
    dst = copy_log(bags["none"].path, tmp_path / "stub.bag")
    with dst.open("r+b") as fh:
        fh.truncate(2000)
    with pytest.raises(SourceError) as info:
        _read(dst, bags["none"])
    text = str(info.value)
    assert text.startswith(f"{dst}: the file ends inside its ROS1 bag header (2,000 of the header's 4,109 bytes)")
    assert text.endswith("; re-copy the bag from where it was recorded, or re-record it"), text


def test_cut_inside_the_first_message_is_refused(tmp_path: Path, bags: dict[str, FixtureTruth]) -> None:
    dst = copy_log(bags["none"].path, tmp_path / "early.bag")
    with dst.open("r+b") as fh:
        fh.truncate(4109 + 300)  # inside chunk 1, before its first whole message
    with pytest.raises(SourceError, match=r"early\.bag: the bag has no usable index and no whole message before "
                                          r"its damage at byte 4,109 of 4,409 .*; re-copy the bag"):
        _read(dst, bags["none"])


def test_damaged_middle_chunk_ends_the_salvage_there(tmp_path: Path, bags: dict[str, FixtureTruth]) -> None:
    truth = bags["bz2"]  # bz2 checks each block's CRC (lz4 as rosbags writes it has no checksum)
    dst = copy_log(truth.path, tmp_path / "bitrot.bag")
    corrupt(dst, 0.55, n_bytes=64)  # inside chunk 2 of 3
    truncate(dst, 0.95)  # and the index gone, so the scan has to find the damage
    scan = Ros1Scan(dst)
    assert "chunk 2" in scan.damage and scan.read_up_to < dst.stat().st_size
    frames, _odom, warnings = _read(dst, truth)
    assert 0 < len(frames) < truth.n_frames * 0.75
    assert frames == truth.frame_log_ns[: len(frames)].tolist()
    assert any("salvaged" in w and "chunk 2" in w for w in warnings), warnings
