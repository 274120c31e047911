"""Content-derived identity of a recording (``recording_id``), cheap on large logs.

The fingerprint is the SHA-256 over, for each storage file in a fixed order: its size and the SHA-256 of its
first and last MiB (the whole file when smaller than 2 MiB). Storage files are: the file itself (``.bag``,
``.db3``, ``.mcap``); for a ROS2 bag folder, ``metadata.yaml`` and the storage files it lists (in its order;
every ``.db3``/``.mcap`` in the folder by name when it lists none); for a video, the video alone: its odometry
file and ``--time-offset`` change its speeds and labels, never its id (the ingest keeps a digest of the odometry
file among the recording's parameters, so a corrected file is re-ingested).
File names and paths are **not** hashed, so a moved or renamed log keeps its id; any change to the content at
either end, or to the size, gives a new one. The first and last MiB hold a log's header and its index/summary
(or the last messages), which change whenever messages are added or changed. ``recording_id`` is the first 16
hex digits of the fingerprint.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from pipeline.errors import SourceError

if TYPE_CHECKING:
    from pipeline.readers.sources import SourceSpec

MIB = 1 << 20


@dataclass(frozen=True)
class RecordingIdentity:
    """``recording_id`` (16 hex digits), the full ``fingerprint`` (64 hex) and the total ``size_bytes``."""

    recording_id: str
    fingerprint: str
    size_bytes: int


def storage_files(spec: SourceSpec) -> list[Path]:
    """The files whose content identifies ``spec``, in their fixed order.

    Raises:
        SourceError: A file is missing.
    """
    path = spec.path
    if spec.kind == "video":
        files = [path]
    elif path.is_dir():
        meta = path / "metadata.yaml"
        listed: list[str] = []
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))
            listed = [str(p) for p in info["rosbag2_bagfile_information"].get("relative_file_paths") or []]
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
            listed = []
        stored = [path / p for p in listed if (path / p).exists()]
        if not stored:
            stored = sorted(p for p in path.iterdir() if p.suffix in (".db3", ".mcap", ".zstd"))
        files = [meta, *stored]
    else:
        files = [path]
    for f in files:
        if not f.is_file():
            raise SourceError(f, "is missing", "check the path; a ROS2 bag folder needs metadata.yaml and its storage")
    return files


def content_digest(path: Path) -> str:
    """Hex digest of one file's size and first and last MiB (as the fingerprint hashes it).

    Raises:
        SourceError: the file cannot be read.
    """
    try:
        size, digest = _file_digest(path)
    except OSError as err:
        raise SourceError(path, f"cannot be read ({err.strerror})", "check the file's permissions") from err
    return hashlib.sha256(size.to_bytes(8, "little") + digest).hexdigest()[:16]


def _file_digest(path: Path) -> tuple[int, bytes]:
    size = path.stat().st_size
    h = hashlib.sha256()
    with path.open("rb") as fh:
        if size <= 2 * MIB:
            h.update(fh.read())
        else:
            h.update(fh.read(MIB))
            fh.seek(size - MIB)
            h.update(fh.read(MIB))
    return size, h.digest()


def recording_identity(spec: SourceSpec) -> RecordingIdentity:
    """The content-derived identity of a source (see the module notes).

    Raises:
        SourceError: A storage file is missing or unreadable.
    """
    files = storage_files(spec)
    total = hashlib.sha256(b"gonogo-recording-v1")
    size_total = 0
    for f in files:
        try:
            size, digest = _file_digest(f)
        except OSError as err:
            raise SourceError(f, f"cannot be read ({err.strerror})", "check the file's permissions") from err
        total.update(size.to_bytes(8, "little"))
        total.update(digest)
        size_total += size
    fp = total.hexdigest()
    return RecordingIdentity(recording_id=fp[:16], fingerprint=fp, size_bytes=size_total)
