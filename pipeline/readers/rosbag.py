"""ROS1 bags, ROS2 bag folders (sqlite3 or MCAP storage) and bare ``.db3`` files, through rosbags' AnyReader.

Covers bz2/lz4 ROS1 chunks and zstd ROS2 compression (file, message or storage), and sqlite3 bags without type
definitions (Humble era: the Humble typestore is used). Camera messages are parsed cheaply
(:mod:`pipeline.readers.rawmsg`); motion messages are deserialised by rosbags. Every library error, on open or
during iteration, becomes a :class:`pipeline.errors.SourceError` naming the bag.

**A ROS1 bag without a usable index is salvaged, with a warning.** A ROS1 bag keeps its connection and
chunk-info records at the end of the file, and the bag header points at them; a recorder that was killed
(``index_pos`` 0) or a copy cut short has none. Such a bag is scanned in file order instead
(:class:`pipeline.readers.ros1scan.Ros1Scan`): the bag header record, then each chunk record (compression
``none``, ``bz2`` or ``lz4``,
the ones ROS and rosbags write) with the connection and message-data records inside it; index records are
skipped. Every whole message before the first damaged byte is kept, including those of a chunk cut short (an
``lz4``/``none`` chunk decodes up to its cut; a ``bz2`` chunk in whole 900 kB blocks), and messages are yielded
in log-time order, as the index would give them. The reader's ``warnings`` say how many camera and odometry
messages were recovered up to which byte. A file cut inside its 4,117-byte bag header holds no message and is
refused.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from pipeline.errors import SourceError
from pipeline.readers.base import CAMERA_TYPES, MotionSeries, RawFrame, TopicInfo
from pipeline.readers.common import explain, guard, typestore
from pipeline.readers.motion import MOTION_TYPES, MotionRow, motion_record, motion_series
from pipeline.readers.rawmsg import MessageFormatError, parse_camera
from pipeline.readers.ros1scan import ROS1_MAGIC, Ros1Scan

SQLITE_MAGIC = b"SQLite format 3\x00"
MCAP_MAGIC = b"\x89MCAP0\r\n"


def rosbag_format(path: Path) -> str:
    """``rosbag1``, ``rosbag2-sqlite3`` or ``rosbag2-mcap`` for a ``.bag``, ``.db3`` or ROS2 bag folder."""
    if path.is_dir():
        meta = path / "metadata.yaml"
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))
            ident = str(info["rosbag2_bagfile_information"]["storage_identifier"])
        except FileNotFoundError as err:
            raise SourceError(
                path,
                "a ROS2 bag folder without metadata.yaml",
                "copy the bag's metadata.yaml back, or ingest its .db3/.mcap files directly",
            ) from err
        except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
            raise SourceError(
                meta, f"not a rosbag2 metadata file ({type(err).__name__}: {err})", "restore the bag's metadata.yaml"
            ) from err
        return "rosbag2-mcap" if ident == "mcap" else "rosbag2-sqlite3"
    if path.suffix == ".db3":
        return "rosbag2-sqlite3"
    return "rosbag1"


class RosbagReader:
    """A :class:`~pipeline.readers.base.LogReader` over one ROS1 bag, ROS2 bag folder or bare ``.db3``."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.format = rosbag_format(self.path)
        self.warnings: list[str] = []
        self.salvaged = False
        self._reader: Any = None

    def __enter__(self) -> RosbagReader:
        from rosbags.highlevel import AnyReader

        if not self.path.exists():
            raise SourceError(self.path, "does not exist", "check the path")
        self._check_magic()
        try:
            reader = AnyReader([self.path], default_typestore=typestore(False))
            reader.open()
        except Exception as err:  # rosbags, apsw and OS errors all become SourceError here
            if self.format != "rosbag1" or isinstance(err, OSError) or "index" not in str(err).lower():
                raise explain(self.path, err, fmt=self.format) from err
            self._reader = Ros1Scan(self.path)  # not indexed, or the index is cut off: scan the chunks
            self.salvaged = True
            self.warnings.append(f"{self.path}: {self._reader.summary()}")
            return self
        self._reader = reader
        return self

    def _check_magic(self) -> None:
        """Refuse empty files and files of another kind before rosbags does, with a clearer message."""
        if self.path.is_dir():
            files = sorted(p for p in self.path.iterdir() if p.suffix in (".db3", ".mcap"))
            expected = SQLITE_MAGIC if self.format == "rosbag2-sqlite3" else MCAP_MAGIC
        else:
            files = [self.path]
            expected = ROS1_MAGIC if self.format == "rosbag1" else SQLITE_MAGIC
        for f in files:
            try:
                with f.open("rb") as fh:
                    head = fh.read(len(expected))
            except OSError as err:
                raise SourceError(f, f"cannot be read ({err.strerror})", "check the file's permissions") from err
            if not head:
                raise SourceError(
                    self.path,
                    f"{f.name} is empty" if f != self.path else "the file is empty",
                    "re-copy or re-record it",
                )
            if head != expected:
                kind = {ROS1_MAGIC: "ROS1 bag", SQLITE_MAGIC: "sqlite3 database", MCAP_MAGIC: "MCAP file"}[expected]
                what = f"{f.name} is not a {kind}" if f != self.path else f"not a {kind}"
                raise SourceError(self.path, f"{what} (its first bytes are wrong)", "pass a real log, or re-copy it")

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            with contextlib.suppress(Exception):  # closing a damaged bag must not hide the first error
                self._reader.close()
            self._reader = None

    @property
    def _r(self) -> Any:
        if self._reader is None:
            raise RuntimeError("use the reader inside a with block")
        return self._reader

    def topics(self) -> list[TopicInfo]:
        """Every topic with its type (ROS2 form) and message count, sorted by topic name."""
        out = []
        for name, info in sorted(self._r.topics.items()):
            out.append(TopicInfo(topic=name, msgtype=str(info.msgtype), count=int(info.msgcount or 0)))
        return out

    def _connections(self, topic: str, types: tuple[str, ...]) -> list[Any]:
        conns = [c for c in self._r.connections if c.topic == topic]
        if not conns:
            known = ", ".join(t.topic for t in self.topics()) or "none"
            raise SourceError(self.path, f"no topic {topic}", f"topics in the log: {known}")
        bad = [c.msgtype for c in conns if c.msgtype not in types]
        if bad:
            raise SourceError(self.path, f"topic {topic} is a {bad[0]}", f"expected one of {', '.join(types)}")
        return conns

    def iter_camera(self, topic: str) -> Iterator[RawFrame]:
        """Camera messages of ``topic`` in log-time order, undecoded (stamps parsed from the raw bytes)."""
        conns = self._connections(topic, CAMERA_TYPES)
        return guard(self.path, self._camera(conns), fmt=self.format, what=f"camera topic {topic}")

    def _camera(self, conns: list[Any]) -> Iterator[RawFrame]:
        ros1 = self.format == "rosbag1"
        for index, (conn, t_ns, raw) in enumerate(self._r.messages(connections=conns)):
            cdr = not ros1 and getattr(conn.ext, "serialization_format", "cdr") == "cdr"
            try:
                yield parse_camera(raw, conn.msgtype, cdr=cdr, index=index, log_time_ns=int(t_ns))
            except MessageFormatError as err:
                yield self._camera_slow(conn, int(t_ns), raw, index, err)

    def _camera_slow(self, conn: Any, t_ns: int, raw: Any, index: int, cause: Exception) -> RawFrame:
        """Full deserialisation, for a message the cheap parser refused (e.g. a non-standard definition)."""
        try:
            msg = self._r.deserialize(raw, conn.msgtype)
        except Exception as err:
            raise SourceError(
                self.path,
                f"camera message {index} cannot be parsed ({cause}; {err})",
                "the bag is damaged; re-record or re-copy it",
            ) from err
        st = msg.header.stamp
        stamp = int(st.sec) * 1_000_000_000 + int(st.nanosec)
        header = stamp if stamp > 0 else None
        data = bytes(memoryview(msg.data).cast("B"))
        if conn.msgtype.endswith("CompressedImage"):
            from pipeline.readers.decode import compressed_kind

            return RawFrame(
                index=index,
                log_time_ns=t_ns,
                header_stamp_ns=header,
                encoding=compressed_kind(msg.format) or "jpeg",
                data=data,
            )
        return RawFrame(
            index=index,
            log_time_ns=t_ns,
            header_stamp_ns=header,
            encoding=str(msg.encoding),
            data=data,
            width=int(msg.width),
            height=int(msg.height),
            step=int(msg.step),
            is_bigendian=bool(msg.is_bigendian),
        )

    def read_motion(self, topic: str) -> MotionSeries:
        """The whole motion topic (Odometry, Twist or TwistStamped) as arrays sorted by log time."""
        conns = self._connections(topic, MOTION_TYPES)
        msgtype = conns[0].msgtype
        rows = guard(self.path, self._motion(conns), fmt=self.format, what=f"motion topic {topic}")
        return motion_series(topic, msgtype, rows)

    def _motion(self, conns: list[Any]) -> Iterator[MotionRow]:
        for conn, t_ns, raw in self._r.messages(connections=conns):
            yield (int(t_ns), *motion_record(conn.msgtype, self._r.deserialize(raw, conn.msgtype)))

    def iter_messages(self, topic: str, types: tuple[str, ...]) -> Iterator[tuple[int, str, Any]]:
        """``(log_time_ns, msgtype, message)`` of ``topic`` deserialised, in log-time order (localisation topics)."""
        conns = self._connections(topic, types)
        return guard(self.path, self._deserialised(conns), fmt=self.format, what=f"topic {topic}")

    def _deserialised(self, conns: list[Any]) -> Iterator[tuple[int, str, Any]]:
        for conn, t_ns, raw in self._r.messages(connections=conns):
            yield int(t_ns), str(conn.msgtype), self._r.deserialize(raw, conn.msgtype)
