"""Live sources over logs: a bag or an MCAP file read as the stream of messages a robot would have received.

- **MCAP** (``.mcap``): one pass in file order (:class:`pipeline.readers.mcapstream.McapStream`), so a file still
  being written can be followed (``follow=True``) until it stops growing for ``idle_s``; a file cut short ends
  with what came before the cut. Topics are chosen as messages arrive: ``camera_topic`` / ``odom_topic``, else
  the first camera (Image, CompressedImage) and the first ``nav_msgs/Odometry`` topic with a message; messages of
  other such topics are counted and named in a warning.
- **Bags** (ROS1 ``.bag``, ROS2 bag folders, ``.db3``): the ingest's own readers (:func:`open_source`) and topic
  choice (:func:`choose_topics`); the motion topic is read first (it is small) and merged into the camera stream
  by log time, so each odometry message arrives when the recorder received it. Salvaged (truncated) bags end with
  what was recovered.

Camera messages are parsed by :func:`pipeline.readers.rawmsg.parse_camera` and motion messages by
:func:`pipeline.readers.motion.motion_record`, as ingest does. The ``map -> odom`` transforms of a ``/tf`` topic
(a localiser's correction) and the poses of a ``PoseWithCovarianceStamped`` topic (``/amcl_pose``; a bag's as
ingest picks it, an MCAP's the first seen) are passed on as
:class:`~costmap.live.localisation.LocalisationMessage` s, in arrival order too (:mod:`costmap.live.localisation`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

from costmap.live.localisation import LocalisationMessage
from costmap.live.messages import CameraMessage, Message, MotionMessage
from pipeline.errors import SourceError
from pipeline.ingest.topics import choose_topics
from pipeline.readers.base import CAMERA_TYPES, VIDEO_TYPE, MotionSeries
from pipeline.readers.common import typestore
from pipeline.readers.localisation import (
    POSE_COV_TYPE,
    TF_TYPE,
    PoseSeries,
    pose_topics,
    position_std,
    read_pose_topic,
    read_transforms,
    tf_topics,
)
from pipeline.readers.mcapstream import McapStream
from pipeline.readers.motion import MOTION_TYPES, ODOMETRY, motion_record
from pipeline.readers.rawmsg import MessageFormatError, parse_camera
from pipeline.readers.sources import open_source, spec_for

LIVE_CAMERA_TYPES = tuple(t for t in CAMERA_TYPES if t != VIDEO_TYPE)


class McapSource:
    """A live source over an MCAP file, optionally followed while it is written (see the module docstring)."""

    def __init__(self, path: Path, *, follow: bool = False, idle_s: float = 5.0, camera_topic: str | None = None,
                 odom_topic: str | None = None) -> None:
        self.path = Path(path)
        self.name = self.path.name
        self.warnings: list[str] = []
        self.follow, self.idle_s = follow, idle_s
        self.camera_topic, self.odom_topic = camera_topic, odom_topic
        self.ended = ""
        self._stream: McapStream | None = None

    def _choose(self, chosen: str | None, topic: str, ignored: dict[str, int]) -> str | None:
        if chosen is None:
            return topic
        if topic != chosen:
            ignored[topic] = ignored.get(topic, 0) + 1
        return chosen

    def messages(self) -> Iterator[Message]:
        if not self.follow and not self.path.exists():
            raise SourceError(self.path, "does not exist", "check the path")
        stream = McapStream(self.path, follow=self.follow, idle_s=self.idle_s)
        self._stream = stream
        cam, odom = self.camera_topic, self.odom_topic
        motion_types = MOTION_TYPES if self.odom_topic else (ODOMETRY,)
        ignored: dict[str, int] = {}
        bad_camera = bad_motion = index = 0
        t_read, w_read = time.perf_counter(), 0.0
        for m in stream:
            try:
                if m.msgtype in LIVE_CAMERA_TYPES:
                    cam = self._choose(cam, m.topic, ignored)
                    if m.topic != cam:
                        continue
                    try:
                        frame = parse_camera(m.data, m.msgtype, cdr=m.encoding == "cdr", index=index,
                                             log_time_ns=m.log_time_ns)
                    except MessageFormatError:
                        bad_camera += 1
                        continue
                    index += 1
                    read_s = time.perf_counter() - t_read - (stream.file.waited_s - w_read)  # not the wait for data
                    yield CameraMessage(m.topic, m.msgtype, frame, max(read_s, 0.0))
                elif m.msgtype in motion_types:
                    odom = self._choose(odom, m.topic, ignored)
                    if m.topic != odom:
                        continue
                    ts = typestore(m.encoding == "ros1")
                    try:
                        msg = (ts.deserialize_ros1(m.data, m.msgtype) if m.encoding == "ros1"
                               else ts.deserialize_cdr(m.data, m.msgtype))
                        hdr, vx, x, y, yaw, frame_id, child = motion_record(m.msgtype, msg)
                    except Exception:  # a damaged message is counted, not fatal, in a live stream
                        bad_motion += 1
                        continue
                    yield MotionMessage(m.topic, m.msgtype, m.log_time_ns, hdr, vx, x, y, yaw, frame_id, child)
                elif m.msgtype == TF_TYPE and m.topic == "/tf":
                    yield from _corrections(m.topic, m.log_time_ns, m.data, m.encoding)
                elif m.msgtype == POSE_COV_TYPE:
                    yield from _pose(m.topic, m.log_time_ns, m.data, m.encoding)
            finally:  # the next message's read time starts when this one is handled
                t_read, w_read = time.perf_counter(), stream.file.waited_s
        self.ended = stream.ended
        if stream.describe_end():
            self.warnings.append(stream.describe_end())
        if ignored:
            names = ", ".join(f"{t} ({n} msgs)" for t, n in sorted(ignored.items()))
            self.warnings.append(f"{self.path}: ignored other camera / odometry topics: {names}; choose with "
                                 "--camera-topic / --odom-topic")
        if bad_camera or bad_motion:
            self.warnings.append(f"{self.path}: skipped {bad_camera} camera and {bad_motion} odometry messages that "
                                 "could not be parsed")
        if stream.messages == 0 and not self.path.exists():
            raise SourceError(self.path, f"did not appear within {self.idle_s:g} s", "start the recorder first, or "
                              "raise --idle-timeout")


class BagSource:
    """A live source over a ROS1 bag, a ROS2 bag folder or a ``.db3``, through the ingest's readers."""

    def __init__(self, path: Path, *, camera_topic: str | None = None, odom_topic: str | None = None,
                 speed_source: str = "odometry") -> None:
        self.path = Path(path)
        self.name = self.path.name
        self.warnings: list[str] = []
        self.camera_topic, self.odom_topic, self.speed_source = camera_topic, odom_topic, speed_source
        self.ended = ""

    def messages(self) -> Iterator[Message]:
        with open_source(spec_for(self.path)) as reader:
            choice = choose_topics(self.path, reader.topics(), self.camera_topic, self.odom_topic,
                                   self.speed_source)
            motion = reader.read_motion(choice.motion.topic)
            mtype = choice.motion.msgtype
            tf = tf_topics(reader.topics())
            loc = read_transforms(reader, tf[0].topic, [("map", "odom")])[("map", "odom")] if tf else None
            j, n_loc = 0, len(loc) if loc is not None else 0
            amcl_topics = pose_topics(reader.topics())
            amcl = read_pose_topic(reader, amcl_topics[0].topic) if amcl_topics else None
            a, n_amcl = 0, len(amcl) if amcl is not None else 0
            k, n = 0, len(motion)
            frames = reader.iter_camera(choice.camera.topic)
            while True:
                t0 = time.perf_counter()
                try:
                    raw = next(frames)
                except StopIteration:
                    break
                read_s = time.perf_counter() - t0
                while k < n and int(motion.log_time_ns[k]) <= raw.log_time_ns:
                    yield self._motion(motion, mtype, k)
                    k += 1
                while loc is not None and j < n_loc and int(loc.log_time_ns[j]) <= raw.log_time_ns:
                    yield LocalisationMessage(tf[0].topic, int(loc.log_time_ns[j]), int(loc.header_stamp_ns[j]),
                                              float(loc.x[j]), float(loc.y[j]), float(loc.yaw[j]))
                    j += 1
                while amcl is not None and a < n_amcl and int(amcl.log_time_ns[a]) <= raw.log_time_ns:
                    yield _amcl_message(amcl, a)
                    a += 1
                yield CameraMessage(choice.camera.topic, choice.camera.msgtype, raw, read_s)
            while k < n:
                yield self._motion(motion, mtype, k)
                k += 1
            self.warnings.extend(reader.warnings)
        self.ended = "salvaged" if getattr(reader, "salvaged", False) else "end"

    @staticmethod
    def _motion(m: MotionSeries, msgtype: str, k: int) -> MotionMessage:
        return MotionMessage(m.topic, msgtype, int(m.log_time_ns[k]), int(m.header_stamp_ns[k]), float(m.vx[k]),
                             float(m.x[k]), float(m.y[k]), float(m.yaw[k]), m.frame_id, m.child_frame_id)


def _amcl_message(s: PoseSeries, a: int) -> LocalisationMessage:
    std = float(s.std_xy[a]) if s.std_xy is not None else math.nan
    return LocalisationMessage(s.source, int(s.log_time_ns[a]), int(s.header_stamp_ns[a]), float(s.x[a]),
                               float(s.y[a]), float(s.yaw[a]), kind="amcl", std_xy=std)


def _pose(topic: str, log_time_ns: int, data: bytes, encoding: str) -> Iterator[LocalisationMessage]:
    """The robot's map pose of one serialised ``PoseWithCovarianceStamped`` (a damaged one gives none)."""
    ts = typestore(encoding == "ros1")
    try:
        msg = (ts.deserialize_ros1(data, POSE_COV_TYPE) if encoding == "ros1"
               else ts.deserialize_cdr(data, POSE_COV_TYPE))
        st, p = msg.header.stamp, msg.pose.pose
        q = p.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        values = (float(p.position.x), float(p.position.y), float(yaw))
        std = position_std(msg.pose.covariance)
    except Exception:  # a damaged pose is dropped in a live stream, as damaged odometry is
        return
    if all(math.isfinite(v) for v in values):
        yield LocalisationMessage(topic, log_time_ns, int(st.sec) * 1_000_000_000 + int(st.nanosec), *values,
                                  kind="amcl", std_xy=std)


def _corrections(topic: str, log_time_ns: int, data: bytes, encoding: str) -> Iterator[LocalisationMessage]:
    """The ``map -> odom`` transforms of one serialised ``TFMessage`` (a damaged one gives none)."""
    ts = typestore(encoding == "ros1")
    try:
        msg = ts.deserialize_ros1(data, TF_TYPE) if encoding == "ros1" else ts.deserialize_cdr(data, TF_TYPE)
    except Exception:  # a damaged transform is dropped in a live stream, as damaged odometry is
        return
    for tr in msg.transforms:
        if tr.header.frame_id.lstrip("/") == "map" and tr.child_frame_id.lstrip("/") == "odom":
            st = tr.header.stamp
            q, t = tr.transform.rotation, tr.transform.translation
            yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
            yield LocalisationMessage(topic, log_time_ns, int(st.sec) * 1_000_000_000 + int(st.nanosec),
                                      float(t.x), float(t.y), float(yaw))


def open_live_source(path: Path, *, follow: bool = False, idle_s: float = 5.0, camera_topic: str | None = None,
                     odom_topic: str | None = None, speed_source: str = "odometry") -> McapSource | BagSource:
    """The live source for a log path (``.mcap``: :class:`McapSource`; bags: :class:`BagSource`).

    Raises:
        SourceError: not a bag or MCAP file; ``follow`` asked for a bag (only MCAP files can be followed).
    """
    path = Path(path)
    if path.suffix.lower() == ".mcap":
        return McapSource(path, follow=follow, idle_s=idle_s, camera_topic=camera_topic, odom_topic=odom_topic)
    if follow:
        raise SourceError(path, "only an MCAP file can be followed while it is written",
                          "record to MCAP (ros2 bag record -s mcap: follow its .mcap file), or drop --follow")
    if not path.exists():
        raise SourceError(path, "does not exist", "check the path")
    return BagSource(path, camera_topic=camera_topic, odom_topic=odom_topic, speed_source=speed_source)

