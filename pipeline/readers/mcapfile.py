"""Standalone MCAP files (ROS1 and ROS2 profiles) through the ``mcap`` package.

The profile comes from the MCAP header (``ros1``/``ros2``), else from the channels' message encoding
(``ros1``/``cdr``). Camera messages are parsed cheaply (:mod:`pipeline.readers.rawmsg`); motion messages are
deserialised with the rosbags Noetic/Humble typestores.

**Truncated files are salvaged, with a warning.** When the summary section or footer is missing or unreadable
(a recorder that was killed, a copy cut short), the file is streamed in file order with
``NonSeekingReader(log_time_order=False)``: counts come from one scan at open, messages are read until the first
damaged record, and the reader's ``warnings`` (and each camera/motion read) says how many messages were
recovered. Messages in file order are in log-time order for files written by one recorder; any that are not are
counted in the warning. The same salvage serves a ROS2 bag folder whose ``.mcap`` storage is truncated.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from pipeline.errors import SourceError
from pipeline.readers.base import CAMERA_TYPES, MotionSeries, RawFrame, TopicInfo
from pipeline.readers.common import describe, explain, guard, ros2_type_name, typestore
from pipeline.readers.motion import MOTION_TYPES, MotionRow, motion_record, motion_series
from pipeline.readers.rawmsg import MessageFormatError, parse_camera


@dataclass(frozen=True)
class _Channel:
    topic: str
    msgtype: str  # ROS2 form
    encoding: str  # ros1 | cdr


class McapReader:
    """A :class:`~pipeline.readers.base.LogReader` over one ``.mcap`` file (``format`` ``mcap-ros1``/``mcap-ros2``).

    Args:
        path: The ``.mcap`` file.
        display: The path named in messages and ``self.path`` (a ROS2 bag folder, when salvaging its storage).
        fmt: Force ``self.format`` (e.g. ``rosbag2-mcap`` for a bag folder's storage file).
    """

    def __init__(self, path: Path, *, display: Path | None = None, fmt: str | None = None) -> None:
        self.file = Path(path)
        self.path = Path(display) if display is not None else self.file
        self.format = fmt or "mcap"
        self.warnings: list[str] = []
        self.salvaged = False
        self._fh: IO[bytes] | None = None
        self._reader: Any = None
        self._channels: dict[int, _Channel] = {}
        self._counts: dict[int, int] = {}
        self._salvage_total = 0

    # --- opening --------------------------------------------------------------------------------------------

    def __enter__(self) -> McapReader:
        from mcap.reader import make_reader

        if not self.file.exists():
            raise SourceError(self.path, "does not exist", "check the path")
        if self.file.stat().st_size == 0:
            raise SourceError(self.path, "the file is empty", "re-copy or re-record it")
        self._fh = self.file.open("rb")
        try:
            self._reader = make_reader(self._fh)
            header = self._reader.get_header()
        except Exception as err:
            self.__exit__()
            raise SourceError(self.path, f"not an MCAP file ({describe(err)})", "pass a real .mcap log") from err
        profile = str(header.profile or "")
        summary = None
        try:
            summary = self._reader.get_summary()
        except Exception as err:  # a missing/damaged footer means: salvage
            self.warnings.append(f"{self.path}: no readable summary ({describe(err)}), probably truncated")
        if summary is not None and summary.statistics is not None and summary.channels:
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                self._channels[cid] = _Channel(
                    ch.topic, ros2_type_name(schema.name if schema else ""), str(ch.message_encoding)
                )
            self._counts = {int(k): int(v) for k, v in summary.statistics.channel_message_counts.items()}
        else:
            if summary is not None:
                self.warnings.append(f"{self.path}: the summary has no statistics; counting messages by a full scan")
            self._scan()
        encs = {c.encoding for c in self._channels.values()}
        if profile not in ("ros1", "ros2"):
            profile = "ros1" if encs == {"ros1"} else "ros2" if encs <= {"cdr"} and encs else profile
        if profile not in ("ros1", "ros2"):
            self.__exit__()
            raise SourceError(
                self.path,
                f"MCAP profile {profile or 'none'!r} with encodings {sorted(encs)}",
                "only ROS1 and ROS2 MCAP files are supported",
            )
        self.profile = profile
        if fmt_is_default(self.format):
            self.format = f"mcap-{profile}"
        return self

    def _stream(self) -> Iterator[tuple[Any, Any, Any]]:
        """Messages in file order from a fresh stream, stopping quietly at the first damaged record."""
        from mcap.reader import NonSeekingReader

        with self.file.open("rb") as fh:
            reader = NonSeekingReader(fh, record_size_limit=max(self.file.stat().st_size, 1024))
            it = reader.iter_messages(log_time_order=False)
            while True:
                try:
                    item = next(it)
                except StopIteration:
                    return
                except (Exception, struct.error) as err:  # the damaged tail ends the salvage
                    self._tail_error = describe(err)
                    return
                yield item

    _tail_error = ""

    def _scan(self) -> None:
        self.salvaged = True
        n = 0
        for schema, channel, _message in self._stream():
            if channel.id not in self._channels:
                self._channels[channel.id] = _Channel(
                    channel.topic, ros2_type_name(schema.name if schema else ""), str(channel.message_encoding)
                )
            self._counts[channel.id] = self._counts.get(channel.id, 0) + 1
            n += 1
        self._salvage_total = n
        if self._tail_error:
            self.warnings.append(f"{self.path}: salvaged {n} messages; the rest is unreadable ({self._tail_error})")
        if n == 0 and not self._channels:
            raise SourceError(
                self.path, "truncated MCAP with no readable message", "re-copy the file; `mcap recover` may rebuild it"
            )

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self._reader = None

    # --- LogReader --------------------------------------------------------------------------------------------

    def topics(self) -> list[TopicInfo]:
        """Every topic with its type (ROS2 form) and message count, sorted by topic name."""
        by_topic: dict[str, TopicInfo] = {}
        for cid, ch in self._channels.items():
            prev = by_topic.get(ch.topic)
            count = self._counts.get(cid, 0) + (prev.count if prev else 0)
            by_topic[ch.topic] = TopicInfo(topic=ch.topic, msgtype=ch.msgtype, count=count)
        return [by_topic[k] for k in sorted(by_topic)]

    def _check(self, topic: str, types: tuple[str, ...]) -> str:
        found = [c for c in self._channels.values() if c.topic == topic]
        if not found:
            known = ", ".join(t.topic for t in self.topics()) or "none"
            raise SourceError(self.path, f"no topic {topic}", f"topics in the log: {known}")
        if found[0].msgtype not in types:
            raise SourceError(
                self.path, f"topic {topic} is a {found[0].msgtype}", f"expected one of {', '.join(types)}"
            )
        return found[0].msgtype

    def _messages(self, topic: str) -> Iterator[tuple[_Channel, int, bytes]]:
        if self.salvaged:
            last, back = -1, 0
            for _schema, channel, message in self._stream():
                if channel.topic != topic:
                    continue
                if message.log_time < last:
                    back += 1
                last = max(last, message.log_time)
                yield self._channels[channel.id], int(message.log_time), message.data
            if back:
                self.warnings.append(f"{self.path}: {back} messages of {topic} were out of log-time order")
            return
        if self._fh is None:
            raise RuntimeError("use the reader inside a with block")
        for _schema, channel, message in self._reader.iter_messages(topics=[topic], log_time_order=True):
            yield self._channels[channel.id], int(message.log_time), message.data

    def iter_camera(self, topic: str) -> Iterator[RawFrame]:
        """Camera messages of ``topic`` in log-time order, undecoded (stamps parsed from the raw bytes)."""
        self._check(topic, CAMERA_TYPES)
        return guard(self.path, self._camera(topic), fmt=self.format, what=f"camera topic {topic}")

    def _camera(self, topic: str) -> Iterator[RawFrame]:
        for index, (ch, t_ns, data) in enumerate(self._messages(topic)):
            try:
                yield parse_camera(data, ch.msgtype, cdr=ch.encoding == "cdr", index=index, log_time_ns=t_ns)
            except MessageFormatError as err:
                raise SourceError(
                    self.path,
                    f"camera message {index} of {topic} cannot be parsed ({err})",
                    "the file is damaged; re-copy or re-record it",
                ) from err

    def read_motion(self, topic: str) -> MotionSeries:
        """The whole motion topic (Odometry, Twist or TwistStamped) as arrays sorted by log time."""
        msgtype = self._check(topic, MOTION_TYPES)
        rows = guard(self.path, self._motion(topic), fmt=self.format, what=f"motion topic {topic}")
        return motion_series(topic, msgtype, rows)

    def _motion(self, topic: str) -> Iterator[MotionRow]:
        for t_ns, msgtype, msg in self._deserialised(topic):
            yield (t_ns, *motion_record(msgtype, msg))

    def iter_messages(self, topic: str, types: tuple[str, ...]) -> Iterator[tuple[int, str, Any]]:
        """``(log_time_ns, msgtype, message)`` of ``topic`` deserialised, in log-time order (localisation topics)."""
        self._check(topic, types)
        return guard(self.path, self._deserialised(topic), fmt=self.format, what=f"topic {topic}")

    def _deserialised(self, topic: str) -> Iterator[tuple[int, str, Any]]:
        for ch, t_ns, data in self._messages(topic):
            ros1 = ch.encoding == "ros1"
            ts = typestore(ros1)
            try:
                msg = ts.deserialize_ros1(data, ch.msgtype) if ros1 else ts.deserialize_cdr(data, ch.msgtype)
            except Exception as err:
                raise explain(self.path, err, fmt=self.format, reading=f"a {ch.msgtype} message") from err
            yield t_ns, ch.msgtype, msg


def fmt_is_default(fmt: str) -> bool:
    """Whether the reader's format was not forced (plain ``mcap``)."""
    return fmt == "mcap"
