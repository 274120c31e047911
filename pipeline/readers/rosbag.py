"""ROS1 bags, ROS2 bag folders (sqlite3 or MCAP storage) and bare ``.db3`` files, through rosbags' AnyReader.

Covers bz2/lz4 ROS1 chunks and zstd ROS2 compression (file, message or storage), and sqlite3 bags without type
definitions (Humble era: the Humble typestore is used). Camera messages are parsed cheaply
(:mod:`pipeline.readers.rawmsg`); motion messages are deserialised by rosbags. Every library error, on open or
during iteration, becomes a :class:`pipeline.errors.SourceError` naming the bag.

**A ROS1 bag without a usable index is salvaged, with a warning.** A ROS1 bag keeps its connection and
chunk-info records at the end of the file, and the bag header points at them; a recorder that was killed
(``index_pos`` 0) or a copy cut short has none. Such a bag is scanned in file order instead
(:class:`Ros1Scan`): the bag header record, then each chunk record (compression ``none``, ``bz2`` or ``lz4``,
the ones ROS and rosbags write) with the connection and message-data records inside it; index records are
skipped. Every whole message before the first damaged byte is kept, including those of a chunk cut short (an
``lz4``/``none`` chunk decodes up to its cut; a ``bz2`` chunk in whole 900 kB blocks), and messages are yielded
in log-time order, as the index would give them. The reader's ``warnings`` say how many camera and odometry
messages were recovered up to which byte. A file cut inside its 4,117-byte bag header holds no message and is
refused.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from pipeline.errors import SourceError
from pipeline.readers.base import CAMERA_TYPES, ODOMETRY_TYPES, MotionSeries, RawFrame, TopicInfo
from pipeline.readers.common import describe, explain, guard, ros2_type_name, typestore
from pipeline.readers.motion import MOTION_TYPES, MotionRow, motion_record, motion_series
from pipeline.readers.rawmsg import MessageFormatError, parse_camera

ROS1_MAGIC = b"#ROSBAG V2.0\n"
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


# --- ROS1 bags without a usable index ---------------------------------------------------------------------

_OP_MSGDATA, _OP_BAGHEADER, _OP_IDXDATA, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONNECTION = 2, 3, 4, 5, 6, 7
_HEADER_END = len(ROS1_MAGIC) + 4096  # the bag header record is padded to 4096 bytes after the magic line
_MAX_HEADER = 64 << 20  # a record header longer than this is garbage, not a real record
_FEED = 4 << 10  # bytes fed at a time when decoding a chunk that is cut short


class _DamagedError(Exception):
    """A record of the scanned file cannot be read; the text says why."""


@dataclasses.dataclass(frozen=True)
class ScanConnection:
    """A connection record found by :class:`Ros1Scan` (``msgtype`` in ROS2 form)."""

    id: int
    topic: str
    msgtype: str
    msgdef: str


@dataclasses.dataclass(frozen=True)
class ScanTopic:
    """A topic of a scanned bag, as rosbags' ``TopicInfo`` gives it (``msgtype``, ``msgcount``)."""

    msgtype: str
    msgcount: int


@dataclasses.dataclass(frozen=True)
class _Chunk:
    record_pos: int  # where the chunk record starts
    data_pos: int  # where its (compressed) data starts
    data_len: int  # bytes of data present in the file
    compression: str
    whole: bool


def _u32(buf: bytes, at: int = 0) -> int:
    return int.from_bytes(buf[at : at + 4], "little")


def _fields(buf: bytes) -> dict[str, bytes]:
    """The ``name=value`` fields of a record header."""
    out: dict[str, bytes] = {}
    pos, n = 0, len(buf)
    while pos < n:
        if pos + 4 > n:
            raise _DamagedError("a record header ends inside a field length")
        size = _u32(buf, pos)
        pos += 4
        if pos + size > n:
            raise _DamagedError("a record header field runs past its header")
        name, sep, value = buf[pos : pos + size].partition(b"=")
        if not sep:
            raise _DamagedError("a record header field has no '='")
        out[name.decode("latin-1")] = value
        pos += size
    return out


def _op(fields: dict[str, bytes]) -> int:
    op = fields.get("op", b"")
    if len(op) != 1:
        raise _DamagedError("a record without an op code")
    return op[0]


def _record(buf: bytes, at: int) -> tuple[dict[str, bytes], int, int]:
    """``(fields, data_start, data_len)`` of the record at ``at`` of ``buf``; the data may run past ``buf``."""
    if at + 4 > len(buf):
        raise _DamagedError("the data ends inside a record's header length")
    hlen = _u32(buf, at)
    if hlen > _MAX_HEADER or at + 8 + hlen > len(buf):
        raise _DamagedError("the data ends inside a record header")
    fields = _fields(buf[at + 4 : at + 4 + hlen])
    return fields, at + 8 + hlen, _u32(buf, at + 4 + hlen)


def _decompress(compression: str, data: bytes) -> bytes:
    if compression == "none":
        return data
    if compression == "bz2":
        import bz2

        return bz2.decompress(data)
    import lz4.frame  # type: ignore[import-untyped]

    return bytes(lz4.frame.decompress(data))


def _decompress_prefix(compression: str, data: bytes) -> tuple[bytes, list[tuple[int, int]]]:
    """Decode as much of a chunk's data as its first bytes allow.

    Returns the decoded bytes and marks ``(input bytes fed, output bytes so far)``, which map a position in the
    output back to the file.
    """
    if compression == "none":
        return data, [(len(data), len(data))]
    dec: Any
    if compression == "bz2":
        import bz2

        dec = bz2.BZ2Decompressor()
    else:
        import lz4.frame

        dec = lz4.frame.LZ4FrameDecompressor()
    out = bytearray()
    marks: list[tuple[int, int]] = []
    for start in range(0, len(data), _FEED):
        try:
            out += dec.decompress(data[start : start + _FEED])
        except (OSError, RuntimeError, EOFError, ValueError):
            break
        marks.append((min(start + _FEED, len(data)), len(out)))
    return bytes(out), marks


class Ros1Scan:
    """A ROS1 bag read by scanning its records in file order (see the module notes).

    Offers what :class:`RosbagReader` uses of rosbags' ``AnyReader``: ``connections``, ``topics``,
    ``messages(connections=...)`` and ``deserialize``.

    Raises:
        SourceError: the file is cut inside its bag header, is encrypted, or holds no readable message.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.size = self.path.stat().st_size
        self.connections: list[ScanConnection] = []
        self._conns: dict[int, ScanConnection] = {}
        self._chunks: list[_Chunk] = []
        self._tail: bytes = b""  # the decoded part of a chunk cut short (always the last chunk)
        # per message: (log time ns, chunk number, data offset in the decoded chunk, data length, connection id)
        self._entries: list[tuple[int, int, int, int, int]] = []
        self.read_up_to = 0  # messages come from the bytes before this offset
        self.damage = ""  # why the scan stopped before the end of the file ("" when it did not)
        self.unknown_connection = 0  # messages whose connection record was never found (dropped)
        self._typestore: Any = None
        self._scan()

    # --- the scan --------------------------------------------------------------------------------------------

    def _scan(self) -> None:
        with self.path.open("rb") as fh:
            head = fh.read(_HEADER_END + 8)
            try:
                fields, data_at, data_len = _record(head, len(ROS1_MAGIC))
                if _op(fields) != _OP_BAGHEADER:
                    raise _DamagedError("its first record is not a bag header")
            except _DamagedError as err:
                raise self._header_error(str(err)) from err
            if fields.get("encryptor"):
                raise SourceError(self.path, f"the bag is encrypted ({fields['encryptor'].decode('latin-1')})",
                                  "decrypt it with ROS's `rosbag decrypt`, then ingest the decrypted copy")
            pos = data_at + data_len
            if pos > self.size:
                raise self._header_error("the file ends inside the header's padding")
            self.read_up_to = pos
            while pos < self.size:
                try:
                    pos = self._top_record(fh, pos)
                except _DamagedError as err:
                    self.damage = str(err)
                    break
                self.read_up_to = pos
        known = set(self._conns)
        kept = [e for e in self._entries if e[4] in known]
        self.unknown_connection = len(self._entries) - len(kept)
        self._entries = sorted(kept)
        if not self._entries:
            where = (f"before its damage at byte {self.read_up_to:,} of {self.size:,} ({self.damage})"
                     if self.damage else f"in its {self.size:,} bytes")
            raise SourceError(self.path, f"the bag has no usable index and no whole message {where}",
                              "re-copy the bag from where it was recorded, or re-record it")

    def _header_error(self, why: str) -> SourceError:
        if self.size < _HEADER_END:
            problem = (f"the file ends inside its ROS1 bag header ({self.size:,} of the header's {_HEADER_END:,} "
                       "bytes), so it holds no message")
        else:
            problem = f"its ROS1 bag header is damaged ({why}), so no message can be found"
        return SourceError(self.path, problem, "re-copy the bag from where it was recorded, or re-record it")

    def _top_record(self, fh: Any, pos: int) -> int:
        """Read the record at ``pos`` of the file; returns where the next one starts."""
        fh.seek(pos)
        head = fh.read(4)
        if len(head) < 4:
            raise _DamagedError("the file ends inside a record's header length")
        hlen = _u32(head)
        if hlen > _MAX_HEADER or pos + 8 + hlen > self.size:
            raise _DamagedError(f"the file ends inside the header of the record at byte {pos:,}")
        fields = _fields(fh.read(hlen))
        data_len = _u32(fh.read(4))
        op = _op(fields)
        data_at = pos + 8 + hlen
        present = min(data_len, self.size - data_at)
        if op == _OP_CHUNK:
            compression = fields.get("compression", b"none").decode("latin-1")
            if compression not in ("none", "bz2", "lz4"):
                raise _DamagedError(f"chunk {len(self._chunks) + 1} has compression {compression!r}, which ROS1 does "
                               "not define")
            self._chunk(fh, _Chunk(pos, data_at, present, compression, present == data_len))
        elif op == _OP_CONNECTION:
            if present < data_len:
                raise _DamagedError(f"the file ends inside the connection record at byte {pos:,}")
            self._connection(fields, fh.read(data_len))
        elif op in (_OP_IDXDATA, _OP_CHUNK_INFO):
            if present < data_len:
                raise _DamagedError(f"the file ends inside the index record at byte {pos:,}")
        else:
            raise _DamagedError(f"an unexpected record (op {op}) at byte {pos:,}")
        return data_at + data_len

    def _chunk(self, fh: Any, chunk: _Chunk) -> None:
        number = len(self._chunks)
        fh.seek(chunk.data_pos)
        data = fh.read(chunk.data_len)
        marks: list[tuple[int, int]] = []
        why = ""
        if chunk.whole:
            try:
                raw = _decompress(chunk.compression, data)
            except Exception as err:  # bz2/lz4 errors: keep what decodes before the damage, then stop
                why = f"chunk {number + 1} at byte {chunk.record_pos:,} cannot be decoded ({describe(err)})"
                chunk = dataclasses.replace(chunk, whole=False)
        if not chunk.whole:
            raw, marks = _decompress_prefix(chunk.compression, data)
            self._tail = raw
            why = why or f"the file ends inside chunk {number + 1}, which starts at byte {chunk.record_pos:,}"
        end, inner = self._chunk_records(raw, number)
        self._chunks.append(chunk)
        why = why or inner
        if not why:
            return
        if not end:
            self.read_up_to = chunk.record_pos
        elif chunk.compression == "none":
            self.read_up_to = chunk.data_pos + end
        else:  # the first input position whose output holds the last whole record
            self.read_up_to = chunk.data_pos + next((i for i, o in marks if o >= end), chunk.data_len)
        raise _DamagedError(why)

    def _chunk_records(self, raw: bytes, number: int) -> tuple[int, str]:
        """Index the messages of one decoded chunk; returns the end of its last whole record and what stopped it."""
        at = 0
        while at < len(raw):
            try:
                fields, data_at, data_len = _record(raw, at)
                if data_at + data_len > len(raw):
                    raise _DamagedError("a record runs past the chunk's data")
                op = _op(fields)
                if op == _OP_MSGDATA:
                    t = fields.get("time", b"")
                    if len(t) != 8 or len(fields.get("conn", b"")) != 4:
                        raise _DamagedError("a message record without its time or connection")
                    t_ns = _u32(t) * 1_000_000_000 + _u32(t, 4)
                    self._entries.append((t_ns, number, data_at, data_len, _u32(fields["conn"])))
                elif op == _OP_CONNECTION:
                    self._connection(fields, raw[data_at : data_at + data_len])
                else:
                    raise _DamagedError(f"an unexpected record (op {op}) inside a chunk")
            except _DamagedError as err:
                return at, f"chunk {number + 1} is damaged inside ({err})"
            at = data_at + data_len
        return at, ""

    def _connection(self, fields: dict[str, bytes], data: bytes) -> None:
        conn = fields.get("conn", b"")
        if len(conn) != 4:
            raise _DamagedError("a connection record without its id")
        cid = _u32(conn)
        if cid in self._conns:
            return
        info = _fields(data)
        topic = fields.get("topic", info.get("topic", b"")).decode("utf-8", "replace")
        found = ScanConnection(
            id=cid,
            topic=topic if topic.startswith("/") else f"/{topic}",
            msgtype=ros2_type_name(info.get("type", b"").decode("utf-8", "replace")),
            msgdef=info.get("message_definition", b"").decode("utf-8", "replace"),
        )
        self._conns[cid] = found
        self.connections.append(found)

    # --- what RosbagReader uses ------------------------------------------------------------------------------

    @property
    def chunks(self) -> int:
        """Chunks read, whole or in part."""
        return len(self._chunks)

    @property
    def topics(self) -> dict[str, ScanTopic]:
        """Topic name -> type and message count."""
        counts: dict[int, int] = {}
        for e in self._entries:
            counts[e[4]] = counts.get(e[4], 0) + 1
        out: dict[str, ScanTopic] = {}
        for c in self.connections:
            prev = out.get(c.topic)
            out[c.topic] = ScanTopic(prev.msgtype if prev else c.msgtype, counts.get(c.id, 0) +
                                     (prev.msgcount if prev else 0))
        return out

    def messages(self, connections: list[ScanConnection]) -> Iterator[tuple[ScanConnection, int, bytes]]:
        """``(connection, log time ns, raw ROS1 message)`` of ``connections`` in log-time order."""
        wanted = {c.id for c in connections}
        cached: tuple[int, bytes] = (-1, b"")
        with self.path.open("rb") as fh:
            for t_ns, number, at, length, cid in self._entries:
                if cid not in wanted:
                    continue
                if cached[0] != number:
                    cached = (number, self._decoded(fh, number))
                yield self._conns[cid], t_ns, cached[1][at : at + length]

    def _decoded(self, fh: Any, number: int) -> bytes:
        chunk = self._chunks[number]
        if not chunk.whole:
            return self._tail
        fh.seek(chunk.data_pos)
        return _decompress(chunk.compression, fh.read(chunk.data_len))

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """A message deserialised with the bag's own definitions (Noetic's where they cannot be parsed)."""
        if self._typestore is None:
            self._typestore = self._make_typestore()
        return self._typestore.deserialize_ros1(raw, msgtype)

    def _make_typestore(self) -> Any:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        try:
            types: dict[str, Any] = {}
            for c in self.connections:
                if c.msgdef:
                    types.update(get_types_from_msg(c.msgdef, c.msgtype))
            store = get_typestore(Stores.EMPTY)
            store.register(types)
        except Exception:  # an unparsable definition: the standard Noetic types serve
            return typestore(True)
        return store

    def close(self) -> None:
        """Nothing to release (every read opens the file anew)."""

    def summary(self) -> str:
        """The salvage warning: what was recovered, up to which byte, and why the rest was not."""
        kinds = {"camera": 0, "odometry": 0, "other": 0}
        for topic in self.topics.values():
            kind = ("camera" if topic.msgtype in CAMERA_TYPES else
                    "odometry" if topic.msgtype in ODOMETRY_TYPES else "other")
            kinds[kind] += topic.msgcount
        other = f" (and {kinds['other']} on other topics)" if kinds["other"] else ""
        dropped = (f"; {self.unknown_connection} messages without a connection record were dropped"
                   if self.unknown_connection else "")
        got = f"{kinds['camera']} camera and {kinds['odometry']} odometry messages{other}"
        if not self.damage:
            return (f"the bag has no usable index (its recorder was killed, or the copy ends at a record "
                    f"boundary); read {got} by scanning all {self.chunks} chunks{dropped}")
        return (f"salvaged {got} up to byte {self.read_up_to:,} of {self.size:,}; the rest of the file is damaged: "
                f"{self.damage}{dropped}")
