"""recording_identity: content-derived, stable across moves and renames, changed by content changes."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.errors import SourceError
from pipeline.readers import SourceSpec, discover_sources, recording_identity
from pipeline.readers.identity import MIB
from tests.logfixtures import copy_log, corrupt, write_log


def _spec(path: Path) -> SourceSpec:
    specs, errors = discover_sources([path])
    assert errors == []
    return specs[0]


@pytest.mark.parametrize(
    ("fmt", "name"), [("rosbag1", "a.bag"), ("rosbag2-sqlite3", "b"), ("mcap", "c.mcap"), ("video", "d.avi")]
)
def test_recording_identity_survives_a_move_and_rename(tmp_path: Path, fmt: str, name: str) -> None:
    truth = write_log(tmp_path / "one" / name, fmt, n_frames=3, width=32, height=32)
    ident = recording_identity(_spec(truth.path))
    assert len(ident.recording_id) == 16 and int(ident.recording_id, 16) >= 0
    assert ident.fingerprint.startswith(ident.recording_id) and len(ident.fingerprint) == 64
    hashed = truth.storage_files[:1] if fmt == "video" else truth.storage_files  # a video's id: the video alone
    assert ident.size_bytes == sum(f.stat().st_size for f in hashed)
    new_name = ("renamed" + Path(name).suffix) if Path(name).suffix else name
    moved = tmp_path / "two" / "deeper" / new_name
    moved.parent.mkdir(parents=True)
    shutil.move(str(truth.path), moved)
    if fmt == "video":
        shutil.move(str(tmp_path / "one" / "d.odometry.csv"), moved.with_name("renamed.odometry.csv"))
    assert recording_identity(_spec(moved)) == ident


def test_recording_identity_changes_with_content(tmp_path: Path) -> None:
    a = write_log(tmp_path / "a.bag", "rosbag1", n_frames=3, width=32, height=32)
    b = write_log(tmp_path / "b.bag", "rosbag1", n_frames=4, width=32, height=32)
    ida, idb = recording_identity(_spec(a.path)), recording_identity(_spec(b.path))
    assert ida.recording_id != idb.recording_id
    c = copy_log(a.path, tmp_path / "c.bag")
    corrupt(c, 0.5, 16, seed=3)  # same size, a few bytes changed
    assert recording_identity(_spec(c)).recording_id != ida.recording_id


def test_recording_identity_large_file_hashes_both_ends(tmp_path: Path) -> None:
    big = tmp_path / "big.mcap"
    big.write_bytes(bytes(5 * MIB))
    base = recording_identity(SourceSpec(big, "mcap"))
    with big.open("r+b") as fh:
        fh.seek(5 * MIB - 10)
        fh.write(b"x")
    tail = recording_identity(SourceSpec(big, "mcap"))
    with big.open("r+b") as fh:
        fh.seek(10)
        fh.write(b"x")
    head = recording_identity(SourceSpec(big, "mcap"))
    assert len({base.recording_id, tail.recording_id, head.recording_id}) == 3


def test_recording_identity_ros2_folder_and_video_odometry(tmp_path: Path) -> None:
    bag = write_log(tmp_path / "bag", "rosbag2-mcap", n_frames=3, width=32, height=32)
    before = recording_identity(_spec(bag.path))
    meta = bag.path / "metadata.yaml"
    meta.write_text(meta.read_text() + "\n# edited\n")
    assert recording_identity(_spec(bag.path)) != before
    video = write_log(tmp_path / "v.avi", "video", n_frames=3, width=32, height=32)
    v_before = recording_identity(_spec(video.path))
    side = tmp_path / "v.odometry.csv"
    assert recording_identity(_spec(video.path)) == v_before  # deterministic
    side.write_text(side.read_text() + "99999.0,0,0,0,0,0\n")
    # a video's id hashes the video alone: correcting its odometry must not orphan its labels (contracts.md)
    assert recording_identity(_spec(video.path)) == v_before
    with video.path.open("ab") as fh:
        fh.write(b"x")
    assert recording_identity(_spec(video.path)) != v_before


def test_recording_identity_missing_file_is_source_error(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="is missing"):
        recording_identity(SourceSpec(tmp_path / "gone.bag", "rosbag1"))
