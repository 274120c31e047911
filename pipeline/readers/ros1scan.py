"""Reading a ROS1 bag without a usable index, chunk by chunk, up to the first damaged byte.

A ROS1 bag keeps its connection and chunk-info records at the end of the file, and the bag header points at them;
a recorder that was killed (``index_pos`` 0) or a copy cut short has none. :class:`Ros1Scan` reads such a bag in
file order instead (see :mod:`pipeline.readers.rosbag`, which falls back to it): the bag header record, then each
chunk record (``none``, ``bz2`` or ``lz4``) with the connection and message-data records inside it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pipeline.errors import SourceError
from pipeline.readers.base import CAMERA_TYPES, ODOMETRY_TYPES
from pipeline.readers.common import describe, ros2_type_name, typestore

ROS1_MAGIC = b"#ROSBAG V2.0\n"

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
