"""Damaged input: every failure, on open or during iteration, is a SourceError naming the file with a remedy."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.errors import SourceError
from pipeline.readers import LogReader, SourceSpec, decode_frame, discover_sources, open_source
from pipeline.readers.base import CAMERA_TYPES, ODOMETRY_TYPES
from tests.logfixtures import FixtureTruth, copy_log, corrupt, storage_file, truncate, unindex_rosbag1, write_garbage
from tests.logfixtures import write_log as _write_log

FORMATS = {
    "rosbag1": ("rosbag1", "x.bag", {}),
    "rosbag1-bz2": ("rosbag1", "x.bag", {"compression": "bz2"}),
    "rosbag2-sqlite3": ("rosbag2-sqlite3", "x", {"image": "raw"}),
    "rosbag2-mcap": ("rosbag2-mcap", "x", {}),
    "mcap-ros2": ("mcap", "x.mcap", {"mcap_chunk_size": 20_000}),
    "mcap-ros1": ("mcap", "x.mcap", {"mcap_profile": "ros1", "mcap_chunk_size": 20_000}),
    "video-mp4": ("video", "x.mp4", {}),
    "video-avi": ("video", "x.avi", {}),
}


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FixtureTruth]:
    root = tmp_path_factory.mktemp("orig")
    return {
        key: _write_log(root / key / name, fmt, n_frames=24, width=96, height=64, **kwargs)  # type: ignore[arg-type]
        for key, (fmt, name, kwargs) in FORMATS.items()
    }


def _read_all(path: Path) -> tuple[int, int, list[str]]:
    """Open, read every camera frame (decoding them) and the motion; return counts and warnings."""
    specs, errors = discover_sources([path])
    if errors:
        raise errors[0]
    reader: LogReader
    with open_source(specs[0]) as reader:
        topics = reader.topics()
        cam = next(t for t in topics if t.msgtype in CAMERA_TYPES)
        n = 0
        for frame in reader.iter_camera(cam.topic):
            decode_frame(frame, source=path)
            n += 1
        motion = next(t for t in topics if t.msgtype in ODOMETRY_TYPES)
        m = len(reader.read_motion(motion.topic))
        return n, m, reader.warnings


@pytest.mark.parametrize("key", list(FORMATS))
@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.6, 0.97])
def test_truncated_logs_are_refused_or_salvaged(
    tmp_path: Path, originals: dict[str, FixtureTruth], key: str, fraction: float
) -> None:
    truth = originals[key]
    dst = copy_log(truth.path, tmp_path / truth.path.name)
    truncate(dst, fraction)
    try:
        n, _m, warnings = _read_all(dst)
    except SourceError as err:
        text = str(err)
        assert text.startswith(str(dst)), text  # names the file (or its bag folder)
        assert "; " in text and "\n" not in text
        if fraction == 0.0:
            assert "empty" in text or "cannot open" in text.lower()
        elif key.startswith("rosbag1"):  # salvage found no whole message (bz2 decodes whole 900 kB blocks only)
            assert "no whole message" in text and "re-copy the bag" in text
        elif key == "rosbag2-sqlite3":
            assert "sqlite3 storage is damaged" in text
        elif key.startswith("video"):
            assert "OpenCV cannot open this video" in text or "no frame could be decoded" in text
        else:
            assert "truncated MCAP" in text or "no readable message" in text
        return
    # salvaged (MCAP without its summary, a video cut short): fewer frames, each readable, and a warning
    assert 0 < n <= truth.n_frames
    if key.startswith(("mcap", "rosbag2-mcap")):
        assert any("no readable summary" in w for w in warnings)
    if key.startswith("rosbag1"):
        assert any(f"salvaged {n} camera" in w for w in warnings), warnings


def test_truncated_mcap_salvage_keeps_order_and_counts(tmp_path: Path, originals: dict[str, FixtureTruth]) -> None:
    truth = originals["mcap-ros2"]
    dst = copy_log(truth.path, tmp_path / "cut.mcap")
    truncate(dst, 0.6)
    spec = SourceSpec(dst, "mcap")
    with open_source(spec) as reader:
        counts = {t.topic: t.count for t in reader.topics()}
        frames = list(reader.iter_camera(truth.camera_topic))
        assert reader.format == "mcap-ros2"
        assert any("no readable summary" in w for w in reader.warnings)
    assert 0 < len(frames) == counts[truth.camera_topic] < truth.n_frames
    assert [f.log_time_ns for f in frames] == truth.frame_log_ns[: len(frames)].tolist()


def test_truncated_rosbag2_mcap_storage_is_salvaged(tmp_path: Path) -> None:
    truth = _write_log(tmp_path / "bag", "rosbag2-mcap", n_frames=30, width=64, height=64)
    truncate(truth.path, 0.999)
    with open_source(SourceSpec(truth.path, "rosbag2")) as reader:
        assert reader.format == "rosbag2-mcap" and reader.path == truth.path
        frames = list(reader.iter_camera(truth.camera_topic))
        assert reader.warnings
    assert 0 < len(frames) <= 30
    assert all(f.header_stamp_ns == s for f, s in zip(frames, truth.frame_stamp_ns, strict=False))


def test_unindexed_rosbag1_is_read_by_scanning_its_chunks(tmp_path: Path, originals: dict[str, FixtureTruth]) -> None:
    truth = originals["rosbag1"]
    dst = copy_log(truth.path, tmp_path / "killed.bag")
    unindex_rosbag1(dst)
    n, m, warnings = _read_all(dst)
    assert n == truth.n_frames and m == truth.odom_stamp_ns.shape[0]
    assert any("killed.bag: the bag has no usable index" in w and "by scanning all" in w for w in warnings), warnings


@pytest.mark.parametrize("name", ["g.bag", "g.mcap", "g.db3", "g.avi"])
@pytest.mark.parametrize("size", [0, 5000])
def test_garbage_and_empty_files_are_refused(tmp_path: Path, name: str, size: int) -> None:
    path = write_garbage(tmp_path / name, size)
    if name.endswith(".avi"):
        _write_log(tmp_path / "src.avi", "video", n_frames=2, width=16, height=16)
        (tmp_path / "src.odometry.csv").rename(tmp_path / "g.odometry.csv")
    with pytest.raises(SourceError) as info:
        _read_all(path)
    text = str(info.value)
    assert text.startswith(str(path))
    expected = {
        ".bag": "not a ROS1 bag",
        ".mcap": "not an MCAP file",
        ".db3": "not a sqlite3 database",
        ".avi": "OpenCV cannot open this video",
    }[path.suffix]
    assert ("empty" in text) if (size == 0 and path.suffix != ".avi") else (expected in text), text


def test_corrupt_sqlite_pages_fail_during_iteration_as_source_error(tmp_path: Path) -> None:
    big = _write_log(tmp_path / "big", "rosbag2-sqlite3", n_frames=40, width=320, height=180, image="raw")
    outcomes = []
    for i, offset in enumerate((0.3, 0.5, 0.9)):
        dst = copy_log(big.path, tmp_path / f"bag{i}")
        corrupt(dst, offset, 2000, seed=1)
        try:
            _read_all(dst)
            outcomes.append("read")
        except SourceError as err:
            assert str(err).startswith(str(dst)) and "sqlite3 storage is damaged" in str(err)
            outcomes.append("reading" if "reading" in str(err) else "open")
    assert "reading" in outcomes  # at least one failed mid-iteration (apsw.CorruptError), wrapped


def test_corrupt_chunks_fail_as_source_error(tmp_path: Path, originals: dict[str, FixtureTruth]) -> None:
    for key in ("rosbag1-bz2", "mcap-ros1"):
        dst = copy_log(originals[key].path, tmp_path / key / originals[key].path.name)
        corrupt(dst, 0.5, 3000, seed=2)
        with pytest.raises(SourceError) as info:
            _read_all(dst)
        assert str(info.value).startswith(str(dst))


def test_corrupt_jpeg_message_names_the_frame(tmp_path: Path) -> None:
    from simulator.writers import LogWriter

    path = tmp_path / "bad.bag"
    with LogWriter(path, "rosbag1") as w:
        w.write_camera_message(10, 5, b"\xff\xd8garbage", "jpeg")
    with open_source(SourceSpec(path, "rosbag1")) as reader:
        (frame,) = list(reader.iter_camera("/camera/image_raw/compressed"))
    with pytest.raises(SourceError, match=r"bad\.bag: camera frame 0: jpeg data \(9 bytes\) cannot be decoded"):
        decode_frame(frame, source=path)


def test_missing_storage_file_and_bad_metadata(tmp_path: Path) -> None:
    truth = _write_log(tmp_path / "bag", "rosbag2-sqlite3", n_frames=2, width=16, height=16)
    storage_file(truth.path).unlink()
    with pytest.raises(SourceError) as info:
        _read_all(truth.path)
    assert str(info.value).startswith(str(truth.path))
    other = _write_log(tmp_path / "bag2", "rosbag2-sqlite3", n_frames=2, width=16, height=16)
    (other.path / "metadata.yaml").write_text("::: not yaml [")
    with pytest.raises(SourceError, match="not a rosbag2 metadata file"):
        _read_all(other.path)


def test_log_without_camera_or_motion_has_no_such_topics(tmp_path: Path) -> None:
    truth = _write_log(tmp_path / "odom_only.bag", "rosbag1", n_frames=3, width=16, height=16, with_camera=False)
    with open_source(SourceSpec(truth.path, "rosbag1")) as reader:
        types = {t.msgtype for t in reader.topics()}
        assert not types & set(CAMERA_TYPES)
        with pytest.raises(SourceError, match="no topic /camera/image_raw/compressed"):
            list(reader.iter_camera("/camera/image_raw/compressed"))


def test_video_with_missing_odometry_file(tmp_path: Path) -> None:
    truth = _write_log(tmp_path / "v.avi", "video", n_frames=2, width=16, height=16)
    spec = SourceSpec(truth.path, "video", odometry=tmp_path / "nope.csv")
    with pytest.raises(SourceError, match=r"nope\.csv: odometry file does not exist"):
        open_source(spec).__enter__()
    spec = SourceSpec(truth.path, "video", odometry=None)
    with pytest.raises(SourceError, match="a video without odometry"):
        open_source(spec).__enter__()
    pose_only = _write_log(
        tmp_path / "cam.bag", "rosbag1", n_frames=2, width=16, height=16, with_odom=False, with_cmd_vel=False
    )
    spec = SourceSpec(truth.path, "video", odometry=pose_only.path)
    with pytest.raises(SourceError, match="no odometry or twist topic for the video"):
        open_source(spec).__enter__()
