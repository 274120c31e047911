"""Shared pieces of the readers: typestores, type names, and turning library errors into SourceError."""

from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TypeVar

from pipeline.errors import SourceError

T = TypeVar("T")


@functools.cache
def typestore(ros1: bool) -> Any:
    """The rosbags typestore used where a log carries no (usable) definitions: Noetic or Humble (Noetic's with
    ``tf2_msgs/TFMessage`` added: rosbags' Noetic store lacks it)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return store


def ros2_type_name(name: str) -> str:
    """``sensor_msgs/Image`` -> ``sensor_msgs/msg/Image`` (ROS2 form, as rosbags and the contract use)."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def describe(err: BaseException) -> str:
    """A one-line description of a library error (its type when the message is empty)."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def explain(path: Path, err: BaseException, *, fmt: str, reading: str | None = None) -> SourceError:
    """Turn an error from rosbags/mcap/apsw/OS into a :class:`SourceError` with a hint.

    Args:
        path: The source named in the message.
        err: The error raised by the library.
        fmt: The source's format (``rosbag1``, ``rosbag2-sqlite3``, ``rosbag2-mcap``, ``mcap``, ``video``).
        reading: What was being read when it failed (``None``: while opening).
    """
    text = describe(err)
    low = text.lower()
    where = f"reading {reading} failed: " if reading else ""
    if isinstance(err, FileNotFoundError):
        return SourceError(
            path,
            f"{where}file not found ({err.filename or path})",
            "check the path; a ROS2 bag folder needs its metadata.yaml and storage files",
        )
    if isinstance(err, PermissionError):
        return SourceError(path, f"{where}permission denied", "make the file readable")
    if "seems to be empty" in low or "is empty" in low:
        return SourceError(path, f"{where}the file is empty", "re-copy or re-record it")
    if "not indexed" in low:
        return SourceError(
            path,
            f"{where}the bag is not indexed (the recorder was probably killed)",
            "run `rosbag reindex` on it, then ingest again",
        )
    if "index looks damaged" in low or ("rosbag1" in fmt and "index" in low):
        return SourceError(
            path,
            f"{where}bag index looks damaged, the file is probably truncated ({text})",
            "run `rosbag reindex` on it (or re-copy the file), then ingest again",
        )
    if "magic is invalid" in low and "end" not in low:
        return SourceError(
            path, f"{where}not a {fmt} file (its magic bytes are wrong)", "pass a real log, or re-copy this one"
        )
    if "malformed" in low or "corrupt" in low or "not a database" in low or "apsw" in type(err).__module__:
        return SourceError(
            path,
            f"{where}the sqlite3 storage is damaged ({text})",
            "re-copy it, or recover it with `sqlite3 FILE .recover`",
        )
    if "end magic" in low or "endoffile" in low or "unexpected end" in low:
        return SourceError(
            path,
            f"{where}the file ends early, it is probably truncated ({text})",
            "re-copy it; for MCAP, `mcap recover` can rebuild the summary",
        )
    if "no type definitions" in low:
        return SourceError(path, f"{where}the bag stores no message definitions", "convert it with a newer rosbag2")
    return SourceError(path, f"{where}{text}", "the log is damaged or not a supported format; re-copy or re-record it")


def guard(path: Path, it: Iterator[T], *, fmt: str, what: str) -> Iterator[T]:
    """Re-raise any library error of ``it`` as a :class:`SourceError` naming ``path`` and the messages read."""
    n = 0
    try:
        for item in it:
            yield item
            n += 1
    except SourceError:
        raise
    except Exception as err:  # the reader's edge: every library error becomes a SourceError
        raise explain(path, err, fmt=fmt, reading=f"{what} (after {n} messages)") from err
