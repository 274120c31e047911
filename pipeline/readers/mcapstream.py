"""One pass over an MCAP file in file order, optionally following it while a recorder still writes it.

:class:`GrowingFile` hands the ``mcap`` package's :class:`~mcap.stream_reader.StreamReader` whole reads only: a read
waits until the bytes it asks for are in the file, and ends the stream (an empty read) once the file has not grown
for ``idle_s`` seconds (``follow``), or at once (a finished file). A recorder writes a chunk at a time, so data
reaches the file chunk by chunk (small chunks: sooner). The stream ends cleanly at the footer; a file that stops
growing inside a record (a recorder killed, a copy cut short) ends with what was read before that record, and
:attr:`McapStream.ended` says so.

Messages are yielded raw (:class:`StreamMessage`), with the topic, the message type in ROS2 form and the encoding
(``ros1`` / ``cdr``), for the same message-level decoders the readers use (:mod:`pipeline.readers.rawmsg`,
:mod:`pipeline.readers.motion`).
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, cast

from pipeline.errors import SourceError
from pipeline.readers.common import describe, ros2_type_name

POLL_S = 0.02


class GrowingFile:
    """A read-only file whose reads return exactly the bytes asked for, waiting for a writer if need be.

    Args:
        path: the file (in ``follow`` mode it may not exist yet: it is waited for up to ``idle_s``).
        follow: wait for more data; else a read past the end ends the stream at once.
        idle_s: in ``follow`` mode, end the stream when the file has not grown for this long.
    """

    def __init__(self, path: Path, follow: bool = False, idle_s: float = 5.0) -> None:
        self.path = Path(path)
        self.follow = follow
        self.idle_s = float(idle_s)
        self.pos = 0
        self.short_tail = 0  # bytes at the end that did not make a whole read (an unfinished record)
        self.waited_s = 0.0  # time spent waiting for a writer
        self._fd: int | None = None
        self._size = -1
        self._grew_at = time.monotonic()

    def _open(self) -> int | None:
        if self._fd is None:
            try:
                self._fd = os.open(self.path, os.O_RDONLY)
            except FileNotFoundError:
                return None
        return self._fd

    def read(self, n: int = -1) -> bytes:
        """``n`` bytes from the current position, or ``b""`` at the end of the stream."""
        while True:
            fd = self._open()
            size = os.fstat(fd).st_size if fd is not None else 0
            if size != self._size:
                self._size, self._grew_at = size, time.monotonic()
            want = size - self.pos if n < 0 else n
            if fd is not None and want >= 0 and size - self.pos >= want:
                data = os.pread(fd, want, self.pos)
                self.pos += len(data)
                return data
            if not self.follow or time.monotonic() - self._grew_at >= self.idle_s:
                self.short_tail = max(size - self.pos, 0)
                return b""
            t0 = time.perf_counter()
            time.sleep(POLL_S)
            self.waited_s += time.perf_counter() - t0

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


@dataclass(frozen=True)
class StreamMessage:
    """One MCAP message as stored: topic, type (ROS2 form), encoding (``ros1`` / ``cdr``), log time and bytes."""

    topic: str
    msgtype: str
    encoding: str
    log_time_ns: int
    data: bytes


class McapStream:
    """Iterate the messages of an MCAP file in file order (see the module docstring).

    After iterating, ``ended`` says how the stream ended: ``footer`` (a complete file), ``idle`` (followed until it
    stopped growing, at a record boundary), ``truncated`` (it stopped inside a record) or ``damaged`` (a record
    could not be read; ``error`` says why).
    """

    def __init__(self, path: Path, *, follow: bool = False, idle_s: float = 5.0) -> None:
        self.path = Path(path)
        self.file = GrowingFile(self.path, follow=follow, idle_s=idle_s)
        self.ended = ""
        self.error = ""
        self.messages = 0

    def __iter__(self) -> Iterator[StreamMessage]:
        from mcap.exceptions import EndOfFile, McapError
        from mcap.records import Channel, Footer, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str, str]] = {}
        reader = StreamReader(cast(IO[bytes], self.file), record_size_limit=1 << 31)
        records: Iterator[Any] = iter(reader.records)
        try:
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    self.ended = self.ended or "footer"
                    return
                except EndOfFile:
                    self.ended = "truncated" if self.file.short_tail else "idle"
                    return
                except (McapError, struct.error, ValueError, UnicodeDecodeError) as err:
                    if self.messages == 0 and self.file.pos <= 8:
                        raise SourceError(self.path, f"not an MCAP file ({describe(err)})",
                                          "pass a real .mcap log") from err
                    self.ended, self.error = "damaged", describe(err)
                    return
                if isinstance(record, Schema):
                    schemas[record.id] = ros2_type_name(record.name)
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ""),
                                           str(record.message_encoding))
                elif isinstance(record, Message):
                    topic, msgtype, encoding = channels.get(record.channel_id, ("", "", ""))
                    self.messages += 1
                    yield StreamMessage(topic, msgtype, encoding, int(record.log_time), bytes(record.data))
                elif isinstance(record, Footer):
                    self.ended = "footer"
        finally:
            self.file.close()

    def describe_end(self) -> str:
        """One line on how the stream ended (for warnings)."""
        if self.ended == "truncated":
            return (f"{self.path}: the stream stopped inside a record ({self.file.short_tail} bytes of an "
                    f"unfinished record left) after {self.messages} messages; kept what came before")
        if self.ended == "damaged":
            return f"{self.path}: a damaged record after {self.messages} messages ({self.error}); kept what came before"
        if self.ended == "idle":
            return f"{self.path}: the file stopped growing after {self.messages} messages, without its footer"
        return ""
