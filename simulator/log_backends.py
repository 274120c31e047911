"""The writers' back ends, one per kind of log: ROS messages built with a rosbags typestore, rosbag1 / rosbag2
through rosbags, a standalone MCAP through ``mcap``, and a cv2 video with its odometry sidecar. Each streams one
message at a time to disk; :class:`simulator.writers.LogWriter` picks one and is their only user."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from simulator.log_samples import (
    COMPRESSED_TYPE,
    DEFAULT_CSV_HEADER,
    IMAGE_TYPE,
    ODOMETRY_TYPE,
    POSE_COV_TYPE,
    TF_DEFINITION,
    TF_TYPE,
    TUM_SUFFIX,
    TWIST_TYPE,
    VIDEO_SUFFIXES,
    CameraSample,
    OdomSample,
    PoseSample,
    TfSample,
    TwistSample,
    WriterError,
)


def quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class RosMessages:
    """Builds ROS messages with a rosbags typestore (ROS1 or ROS2) and serialises them."""

    def __init__(self, ros1: bool) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ros1 = ros1
        self.ts: Any = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if TF_TYPE not in self.ts.types:  # Noetic's store lacks tf2_msgs: its one-line definition
            from rosbags.typesys import get_types_from_msg

            self.ts.register(get_types_from_msg(TF_DEFINITION, TF_TYPE))
        self.T: Any = self.ts.types
        self._has_seq = ros1  # a ROS1 Header has seq, a ROS2 one does not
        self._seq: dict[str, int] = {}

    def serialize(self, msg: object, msgtype: str) -> bytes:
        if self.ros1:
            return bytes(self.ts.serialize_ros1(msg, msgtype))
        return bytes(self.ts.serialize_cdr(msg, msgtype))

    def msgdef(self, msgtype: str) -> str:
        text, _ = self.ts.generate_msgdef(msgtype, ros_version=1 if self.ros1 else 2)
        return str(text)

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        T = self.T
        stamp = T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9))
        if self._has_seq:
            seq = self._seq.get(frame_id, 0)
            self._seq[frame_id] = seq + 1
            return T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def image(self, stamp_ns: int, data: bytes, encoding: str, width: int, height: int, step: int) -> bytes:
        msg = self.T[IMAGE_TYPE](
            header=self.header(stamp_ns, "camera"),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=np.frombuffer(data, np.uint8),
        )
        return self.serialize(msg, IMAGE_TYPE)

    def compressed(self, stamp_ns: int, data: bytes, fmt: str) -> bytes:
        msg = self.T[COMPRESSED_TYPE](
            header=self.header(stamp_ns, "camera"), format=fmt, data=np.frombuffer(data, np.uint8)
        )
        return self.serialize(msg, COMPRESSED_TYPE)

    def odometry(self, s: OdomSample) -> bytes:
        T = self.T
        V3, P, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
        qx, qy, qz, qw = quat_from_yaw(float(s.yaw))
        twist = T["geometry_msgs/msg/Twist"](
            linear=V3(x=float(s.vx), y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=float(s.wz))
        )
        msg = T[ODOMETRY_TYPE](
            header=self.header(s.stamp_ns, "odom"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=P(x=float(s.x), y=float(s.y), z=0.0), orientation=Q(x=qx, y=qy, z=qz, w=qw)
                ),
                covariance=np.zeros(36),
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )
        return self.serialize(msg, ODOMETRY_TYPE)

    def tf(self, s: TfSample) -> bytes:
        T = self.T
        qx, qy, qz, qw = quat_from_yaw(float(s.yaw))
        transform = T["geometry_msgs/msg/TransformStamped"](
            header=self.header(s.stamp_ns, s.parent),
            child_frame_id=s.child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=float(s.x), y=float(s.y), z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
        )
        return self.serialize(T[TF_TYPE](transforms=[transform]), TF_TYPE)

    def pose(self, s: PoseSample) -> bytes:
        T = self.T
        qx, qy, qz, qw = quat_from_yaw(float(s.yaw))
        cov = np.zeros(36)
        cov[0] = cov[7] = s.std_xy_m**2
        cov[35] = s.std_yaw_rad**2
        msg = T[POSE_COV_TYPE](
            header=self.header(s.stamp_ns, s.frame),
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=float(s.x), y=float(s.y), z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
                ),
                covariance=cov,
            ),
        )
        return self.serialize(msg, POSE_COV_TYPE)

    def twist(self, s: TwistSample) -> bytes:
        V3 = self.T["geometry_msgs/msg/Vector3"]
        msg = self.T[TWIST_TYPE](linear=V3(x=float(s.vx), y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=float(s.wz)))
        return self.serialize(msg, TWIST_TYPE)


class BagBackend:
    """rosbag1 / rosbag2 through rosbags writers."""

    def __init__(self, path: Path, fmt: str, compression: str | None, ros1: bool) -> None:
        self.msgs = RosMessages(ros1)
        self._conns: dict[str, Any] = {}
        if ros1:
            from rosbags.rosbag1 import Writer as Writer1

            self.writer: Any = Writer1(path)
            if compression is not None:
                choices = {"bz2": Writer1.CompressionFormat.BZ2, "lz4": Writer1.CompressionFormat.LZ4}
                if compression not in choices:
                    raise WriterError(path, f"unknown rosbag1 compression {compression!r}", "use bz2 or lz4")
                self.writer.set_compression(choices[compression])
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2
            from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

            plugin = StoragePlugin.MCAP if fmt == "rosbag2-mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
            if compression is not None:
                modes = {
                    "zstd": CompressionMode.MESSAGE,
                    "zstd-message": CompressionMode.MESSAGE,
                    "zstd-file": CompressionMode.FILE,
                    "zstd-storage": CompressionMode.STORAGE,
                }
                if compression not in modes:
                    raise WriterError(
                        path, f"unknown rosbag2 compression {compression!r}", "use zstd, zstd-file or zstd-storage"
                    )
                self.writer.set_compression(modes[compression], CompressionFormat.ZSTD)
        self.writer.open()

    def connection(self, topic: str, msgtype: str) -> Any:
        if topic not in self._conns:
            self._conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.msgs.ts)
        return self._conns[topic]

    def write(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        self.writer.write(self.connection(topic, msgtype), int(log_time_ns), data)

    def close(self) -> None:
        self.writer.close()


class McapBackend:
    """Standalone MCAP via ``mcap.writer.Writer`` with ROS1 or ROS2 schemas."""

    def __init__(self, path: Path, profile: str, compression: str | None, chunk_size: int) -> None:
        from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
        from mcap.writer import CompressionType, Writer

        if profile not in ("ros1", "ros2"):
            raise WriterError(path, f"unknown MCAP profile {profile!r}", "use ros1 or ros2")
        comp = {
            None: CompressionType.NONE,
            "none": CompressionType.NONE,
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
        }
        if compression not in comp:
            raise WriterError(path, f"unknown MCAP compression {compression!r}", "use zstd, lz4 or leave it out")
        self.ros1 = profile == "ros1"
        self.msgs = RosMessages(self.ros1)
        self._file: IO[bytes] = path.open("xb")
        self.writer: Any = Writer(self._file, compression=comp[compression], chunk_size=int(chunk_size))
        self.writer.start(profile=Profile.ROS1 if self.ros1 else Profile.ROS2, library="gonogo-data simulator")
        self._schema_encoding = SchemaEncoding.ROS1 if self.ros1 else SchemaEncoding.ROS2
        self._message_encoding = MessageEncoding.ROS1 if self.ros1 else MessageEncoding.CDR
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}

    def channel(self, topic: str, msgtype: str) -> int:
        if topic not in self._channels:
            name = msgtype.replace("/msg/", "/") if self.ros1 else msgtype
            schema_id = self.writer.register_schema(
                name=name, encoding=self._schema_encoding, data=self.msgs.msgdef(msgtype).encode()
            )
            self._channels[topic] = self.writer.register_channel(
                topic=topic, message_encoding=self._message_encoding, schema_id=schema_id
            )
        return self._channels[topic]

    def write(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        channel_id = self.channel(topic, msgtype)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self.writer.add_message(
            channel_id=channel_id, log_time=int(log_time_ns), data=data, publish_time=int(log_time_ns), sequence=seq
        )

    def close(self) -> None:
        try:
            self.writer.finish()
        finally:
            self._file.close()


class VideoBackend:
    """A cv2 video plus its odometry sidecar (CSV or ROS1 bag)."""

    def __init__(self, path: Path, fps: float, odometry: str, odom_topic: str, cmd_vel_topic: str | None) -> None:
        fourcc = VIDEO_SUFFIXES.get(path.suffix.lower())
        if fourcc is None:
            raise WriterError(path, "video must end in .mp4 or .avi", "name the file NAME.mp4 or NAME.avi")
        if odometry not in ("csv", "bag"):
            raise WriterError(path, f"unknown video odometry sidecar {odometry!r}", "use csv or bag")
        self.path, self.fps, self.fourcc = path, fps, fourcc
        self.sidecar = path.with_name(f"{path.stem}.odometry.{odometry}")
        for side in (self.sidecar, path.with_name(f"{path.stem}{TUM_SUFFIX}")):
            if side.exists():
                raise WriterError(side, "exists already, not overwriting", "remove it or choose another name")
        self._video: Any = None
        self._size: tuple[int, int] | None = None
        self.first_stamp_ns: int | None = None
        self.frames = 0
        self.odom_topic, self.cmd_vel_topic = odom_topic, cmd_vel_topic
        self._pending: OdomSample | None = None  # last odometry before the first frame
        self._started = False  # whether the sidecar has its first row (at the first frame's stamp)
        self._early_cmd: list[TwistSample] = []
        self._csv_file: IO[str] | None = None
        self._csv: Any = None
        self._bag: BagBackend | None = None
        self.tum = path.with_name(f"{path.stem}{TUM_SUFFIX}")
        self._tum_file: IO[str] | None = None
        if odometry == "csv":
            self._csv_file = self.sidecar.open("x", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(DEFAULT_CSV_HEADER)
        else:
            self._bag = BagBackend(self.sidecar, "rosbag1", None, ros1=True)

    def write_frame(self, s: CameraSample) -> None:
        img = np.ascontiguousarray(s.image_bgr, dtype=np.uint8)
        h, w = img.shape[:2]
        if self._video is None:
            self._size = (w, h)
            self._video = cv2.VideoWriter(str(self.path), cv2.VideoWriter.fourcc(*self.fourcc), self.fps, (w, h))
            if not self._video.isOpened():
                raise WriterError(self.path, f"cv2 cannot write {self.fourcc} video", "use .avi (MJPG) or .mp4 (mp4v)")
            self.first_stamp_ns = int(s.stamp_ns)
        if (w, h) != self._size:
            raise WriterError(
                self.path, f"frame {self.frames} is {w}x{h}, not {self._size}", "keep one frame size per video"
            )
        self._video.write(img)
        self.frames += 1

    def write_odom(self, s: OdomSample) -> None:
        t0 = self.first_stamp_ns
        if not self._started:
            if t0 is None or s.stamp_ns < t0:
                self._pending = s  # only the latest odometry before the first frame matters
                return
            if s.stamp_ns > t0:
                self._emit_odom(interpolate(self._pending, s, t0) if self._pending is not None else restamp(s, t0))
            self._started = True
            self._pending = None
        self._emit_odom(s)

    def _emit_odom(self, s: OdomSample) -> None:
        if self._csv is not None:
            self._csv.writerow(
                [
                    seconds_text(s.stamp_ns),
                    repr(float(s.vx)),
                    repr(float(s.wz)),
                    repr(float(s.x)),
                    repr(float(s.y)),
                    repr(float(s.yaw)),
                ]
            )
        elif self._bag is not None:
            self._bag.write(self.odom_topic, ODOMETRY_TYPE, s.stamp_ns, self._bag.msgs.odometry(s))

    def write_pose(self, s: PoseSample) -> None:
        """A TUM row (``t x y z qx qy qz qw``) of the localisation sidecar; created at the first pose."""
        if self._tum_file is None:
            self._tum_file = self.tum.open("x", newline="")
            self._tum_file.write("# timestamp x y z qx qy qz qw (map frame; odometry clock)\n")
        qx, qy, qz, qw = quat_from_yaw(float(s.yaw))
        values = " ".join(repr(float(v)) for v in (s.x, s.y, 0.0, qx, qy, qz, qw))
        self._tum_file.write(f"{seconds_text(int(s.stamp_ns))} {values}\n")

    def write_cmd_vel(self, s: TwistSample) -> None:
        if self._bag is not None and self.cmd_vel_topic is not None:
            self._bag.write(self.cmd_vel_topic, TWIST_TYPE, s.log_time_ns, self._bag.msgs.twist(s))

    def close(self) -> None:
        try:
            if not self._started and self._pending is not None:
                t0 = self.first_stamp_ns
                self._emit_odom(self._pending if t0 is None else restamp(self._pending, t0))
            if self._video is not None:
                self._video.release()
        finally:
            if self._tum_file is not None:
                self._tum_file.close()
            if self._csv_file is not None:
                self._csv_file.close()
            if self._bag is not None:
                self._bag.close()


def seconds_text(ns: int) -> str:
    """Exact decimal seconds of a nanosecond time (no float rounding): ``1700000000.033333333``."""
    sign = "-" if ns < 0 else ""
    q, r = divmod(abs(int(ns)), 1_000_000_000)
    return f"{sign}{q}.{r:09d}"


def restamp(s: OdomSample, stamp_ns: int) -> OdomSample:
    return OdomSample(log_time_ns=s.log_time_ns, stamp_ns=stamp_ns, x=s.x, y=s.y, yaw=s.yaw, vx=s.vx, wz=s.wz)


def interpolate(a: OdomSample, b: OdomSample, stamp_ns: int) -> OdomSample:
    """Odometry linearly interpolated between ``a`` and ``b`` at ``stamp_ns`` (yaw along the shorter arc)."""
    f = (stamp_ns - a.stamp_ns) / (b.stamp_ns - a.stamp_ns)
    dyaw = math.atan2(math.sin(b.yaw - a.yaw), math.cos(b.yaw - a.yaw))
    return OdomSample(
        log_time_ns=round(a.log_time_ns + f * (b.log_time_ns - a.log_time_ns)),
        stamp_ns=stamp_ns,
        x=a.x + f * (b.x - a.x),
        y=a.y + f * (b.y - a.y),
        yaw=a.yaw + f * dyaw,
        vx=a.vx + f * (b.vx - a.vx),
        wz=a.wz + f * (b.wz - a.wz),
    )
