"""Generic robot-log writers: one API for every input `gonogo-data ingest` reads.

A :class:`LogWriter` streams camera frames, odometry and cmd_vel into one of :data:`LOG_FORMATS`:

- ``rosbag1``: a ROS1 ``.bag`` (rosbags ``Writer1``; ``compression="bz2"`` or ``"lz4"`` chunks),
- ``rosbag2-sqlite3`` / ``rosbag2-mcap``: a ROS2 bag folder (rosbags ``Writer2``, format version 9;
  ``compression="zstd"`` = per-message zstd, ``"zstd-file"`` = whole storage file, ``"zstd-storage"`` =
  the storage plugin's own compression),
- ``mcap``: a standalone ``.mcap`` written with the ``mcap`` package, ROS2 profile (``ros2msg`` schemas,
  CDR messages) or ROS1 profile (``ros1msg`` schemas, ROS1 messages); ``compression`` ``None``/``"zstd"``/``"lz4"``
  chunk compression,
- ``video``: an ``.mp4`` (cv2 ``mp4v``) or ``.avi`` (``MJPG``) plus the odometry sidecar next to it:
  ``<stem>.odometry.csv`` with the default columns ``time,vx,wz,x,y,yaw`` (time in seconds on the odometry
  clock, i.e. odometry header stamps), or with ``video_odometry="bag"`` a ROS1 ``<stem>.odometry.bag``.
  The video itself carries no time: a reader places its first frame at the odometry's first row, so the
  sidecar starts exactly at the first video frame's stamp (odometry before it is dropped and one row is
  interpolated at that instant). Frames are spaced ``1/video_fps`` apart whatever their stamps.

Localisation (:meth:`LogWriter.write_tf`, :meth:`LogWriter.write_pose`): ``/tf`` as ``tf2_msgs/TFMessage`` (one
transform per message: ``map -> odom`` from a localiser, ``odom -> base_link`` from the odometry) and
``/amcl_pose`` as ``geometry_msgs/PoseWithCovarianceStamped`` in the ``map`` frame. A video has no topics: its
poses go to a TUM trajectory ``<stem>.localisation.tum`` beside it (``t x y z qx qy qz qw``, ``t`` in seconds on the
odometry clock, like the odometry CSV) and its transforms are not written.

Camera frames are ``sensor_msgs/CompressedImage`` (``image="jpeg"`` or ``"png"``) or ``sensor_msgs/Image``
(``image="raw"`` = ``bgr8``, or any encoding of :data:`RAW_ENCODINGS`, converted from the BGR input).
Header stamps and log (receive) times are written exactly as given; a stamp of 0 writes a zero header.
Nothing is held in memory beyond one message: the writers stream to disk.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np
import numpy.typing as npt

from schemas.errors import GoNoGoError

LOG_FORMATS = ("rosbag1", "rosbag2-sqlite3", "rosbag2-mcap", "mcap", "video")

#: ``sensor_msgs/Image`` encodings the writer can produce from a BGR frame (``raw`` means ``bgr8``).
RAW_ENCODINGS = (
    "bgr8",
    "rgb8",
    "bgra8",
    "rgba8",
    "mono8",
    "mono16",
    "yuv422",
    "yuv422_yuy2",
    "bayer_rggb8",
    "bayer_bggr8",
    "bayer_gbrg8",
    "bayer_grbg8",
)
COMPRESSED_FORMATS = ("jpeg", "png")
VIDEO_SUFFIXES = {".mp4": "mp4v", ".avi": "MJPG"}

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TWIST_TYPE = "geometry_msgs/msg/Twist"
TF_TYPE = "tf2_msgs/msg/TFMessage"
POSE_COV_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TUM_SUFFIX = ".localisation.tum"
TF_DEFINITION = "geometry_msgs/TransformStamped[] transforms"  # tf2_msgs/TFMessage (ROS1 md5 94810edd...)

DEFAULT_CSV_HEADER = ("time", "vx", "wz", "x", "y", "yaw")


class WriterError(GoNoGoError):
    """A log cannot be written (existing path, bad option, bad frame)."""


@dataclass(frozen=True)
class CameraSample:
    """One camera frame: ``image_bgr`` is HxWx3 uint8 (BGR, as OpenCV)."""

    log_time_ns: int
    stamp_ns: int
    image_bgr: npt.NDArray[np.uint8]


@dataclass(frozen=True)
class OdomSample:
    """One odometry message: pose (x, y, yaw) in the odometry frame and body twist (vx, wz)."""

    log_time_ns: int
    stamp_ns: int
    x: float
    y: float
    yaw: float
    vx: float
    wz: float


@dataclass(frozen=True)
class TwistSample:
    """One cmd_vel message (``geometry_msgs/Twist``: no header, ``stamp_ns`` is not written)."""

    log_time_ns: int
    stamp_ns: int
    vx: float
    wz: float


@dataclass(frozen=True)
class TfSample:
    """One transform ``parent -> child`` (a ``tf2_msgs/TFMessage`` with one ``TransformStamped``)."""

    log_time_ns: int
    stamp_ns: int
    parent: str
    child: str
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class PoseSample:
    """One localisation pose (``geometry_msgs/PoseWithCovarianceStamped``): pose in ``frame``, std devs."""

    log_time_ns: int
    stamp_ns: int
    x: float
    y: float
    yaw: float
    frame: str = "map"
    std_xy_m: float = 0.05
    std_yaw_rad: float = 0.02


def bgr_to_encoding(image_bgr: npt.NDArray[np.uint8], encoding: str) -> tuple[bytes, int]:
    """Convert a BGR frame to the pixel bytes of a ``sensor_msgs/Image`` encoding.

    Args:
        image_bgr: HxWx3 uint8 BGR image (W even for the yuv422 encodings, H and W even for bayer).
        encoding: One of :data:`RAW_ENCODINGS`.

    Returns:
        ``(data, step)``: the row-major pixel bytes and the row length in bytes.

    Raises:
        WriterError: Unknown encoding or a shape the encoding cannot hold.
    """
    img = np.ascontiguousarray(image_bgr, dtype=np.uint8)
    h, w = img.shape[:2]
    if encoding == "bgr8":
        out: npt.NDArray[Any] = img
    elif encoding == "rgb8":
        out = img[..., ::-1]
    elif encoding == "bgra8":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
    elif encoding == "rgba8":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2RGBA)
    elif encoding == "mono8":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif encoding == "mono16":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype("<u2") * 257
    elif encoding in ("yuv422", "yuv422_yuy2"):
        if w % 2:
            raise WriterError(encoding, f"width {w} is odd", "use an even width for yuv422")
        # BT.601 limited range (Y 16..235), as cameras send it and OpenCV's YUV2RGB_UYVY/YUY2 decode it
        b, g, r = (img[..., k].astype(np.float32) for k in range(3))
        yuv = np.stack(
            [
                16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255,
                128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255,
                128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255,
            ],
            axis=-1,
        )
        y = yuv[..., 0]
        u = (yuv[:, 0::2, 1] + yuv[:, 1::2, 1]) / 2
        v = (yuv[:, 0::2, 2] + yuv[:, 1::2, 2]) / 2
        packed = np.empty((h, w // 2, 4), np.float32)
        if encoding == "yuv422":  # UYVY
            packed[..., 0], packed[..., 1], packed[..., 2], packed[..., 3] = u, y[:, 0::2], v, y[:, 1::2]
        else:  # YUYV
            packed[..., 0], packed[..., 1], packed[..., 2], packed[..., 3] = y[:, 0::2], u, y[:, 1::2], v
        out = np.clip(np.rint(packed), 0, 255).astype(np.uint8).reshape(h, w * 2)
    elif encoding.startswith("bayer_") and encoding in RAW_ENCODINGS:
        if w % 2 or h % 2:
            raise WriterError(encoding, f"size {w}x{h} is odd", "use an even width and height for bayer")
        pattern = encoding[len("bayer_") :]  # e.g. "rggb": top-left, top-right, bottom-left, bottom-right
        channel = {"b": 0, "g": 1, "r": 2}
        out = np.empty((h, w), np.uint8)
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            out[dy::2, dx::2] = img[dy::2, dx::2, channel[pattern[k]]]
    else:
        raise WriterError(encoding, "unknown image encoding", f"use one of {', '.join(RAW_ENCODINGS)}")
    out = np.ascontiguousarray(out)
    return out.tobytes(), int(out.strides[0])


def _quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class _RosMessages:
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
        qx, qy, qz, qw = _quat_from_yaw(float(s.yaw))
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
        qx, qy, qz, qw = _quat_from_yaw(float(s.yaw))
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
        qx, qy, qz, qw = _quat_from_yaw(float(s.yaw))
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


class _BagBackend:
    """rosbag1 / rosbag2 through rosbags writers."""

    def __init__(self, path: Path, fmt: str, compression: str | None, ros1: bool) -> None:
        self.msgs = _RosMessages(ros1)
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


class _McapBackend:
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
        self.msgs = _RosMessages(self.ros1)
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


class _VideoBackend:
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
        self._bag: _BagBackend | None = None
        self.tum = path.with_name(f"{path.stem}{TUM_SUFFIX}")
        self._tum_file: IO[str] | None = None
        if odometry == "csv":
            self._csv_file = self.sidecar.open("x", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(DEFAULT_CSV_HEADER)
        else:
            self._bag = _BagBackend(self.sidecar, "rosbag1", None, ros1=True)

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
                self._emit_odom(_interpolate(self._pending, s, t0) if self._pending is not None else _restamp(s, t0))
            self._started = True
            self._pending = None
        self._emit_odom(s)

    def _emit_odom(self, s: OdomSample) -> None:
        if self._csv is not None:
            self._csv.writerow(
                [
                    _seconds_text(s.stamp_ns),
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
        qx, qy, qz, qw = _quat_from_yaw(float(s.yaw))
        values = " ".join(repr(float(v)) for v in (s.x, s.y, 0.0, qx, qy, qz, qw))
        self._tum_file.write(f"{_seconds_text(int(s.stamp_ns))} {values}\n")

    def write_cmd_vel(self, s: TwistSample) -> None:
        if self._bag is not None and self.cmd_vel_topic is not None:
            self._bag.write(self.cmd_vel_topic, TWIST_TYPE, s.log_time_ns, self._bag.msgs.twist(s))

    def close(self) -> None:
        try:
            if not self._started and self._pending is not None:
                t0 = self.first_stamp_ns
                self._emit_odom(self._pending if t0 is None else _restamp(self._pending, t0))
            if self._video is not None:
                self._video.release()
        finally:
            if self._tum_file is not None:
                self._tum_file.close()
            if self._csv_file is not None:
                self._csv_file.close()
            if self._bag is not None:
                self._bag.close()


def _seconds_text(ns: int) -> str:
    """Exact decimal seconds of a nanosecond time (no float rounding): ``1700000000.033333333``."""
    sign = "-" if ns < 0 else ""
    q, r = divmod(abs(int(ns)), 1_000_000_000)
    return f"{sign}{q}.{r:09d}"


def _restamp(s: OdomSample, stamp_ns: int) -> OdomSample:
    return OdomSample(log_time_ns=s.log_time_ns, stamp_ns=stamp_ns, x=s.x, y=s.y, yaw=s.yaw, vx=s.vx, wz=s.wz)


def _interpolate(a: OdomSample, b: OdomSample, stamp_ns: int) -> OdomSample:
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


class LogWriter:
    """Streams camera, odometry and cmd_vel messages into one robot log of a given format.

    Use as a context manager; the log is complete (indexed, with its summary) only after ``__exit__``.
    The writer refuses to overwrite an existing path (and, for video, an existing sidecar).

    Args:
        path: The ``.bag``, bag folder, ``.mcap``, or ``.mp4``/``.avi`` to create.
        fmt: One of :data:`LOG_FORMATS`.
        image: ``jpeg`` or ``png`` (CompressedImage), ``raw`` (Image ``bgr8``) or another encoding of
            :data:`RAW_ENCODINGS`. Ignored for video.
        camera_topic: Defaults to ``/camera/image_raw`` (Image) or ``/camera/image_raw/compressed``.
        odom_topic: Odometry topic.
        tf_topic: Topic of :meth:`write_tf`.
        pose_topic: Topic of :meth:`write_pose`.
        cmd_vel_topic: cmd_vel topic, or ``None`` to drop cmd_vel.
        jpeg_quality: JPEG quality for ``image="jpeg"``.
        video_fps: Frame rate written into the video container.
        mcap_profile: ``ros2`` or ``ros1`` for ``fmt="mcap"``.
        compression: rosbag1 ``bz2``/``lz4``; rosbag2 ``zstd`` (message), ``zstd-file``, ``zstd-storage``;
            mcap ``zstd``/``lz4``; ``None`` for none.
        video_odometry: Sidecar for video: ``csv`` (``NAME.odometry.csv``) or ``bag`` (``NAME.odometry.bag``).
        mcap_chunk_size: Chunk size in bytes for ``fmt="mcap"`` (small chunks: a truncated file keeps more).

    Raises:
        WriterError: Unknown format or option, or the path exists already.
    """

    def __init__(
        self,
        path: Path,
        fmt: str,
        *,
        image: str = "jpeg",
        camera_topic: str | None = None,
        odom_topic: str = "/odom",
        cmd_vel_topic: str | None = "/cmd_vel",
        tf_topic: str = "/tf",
        pose_topic: str = "/amcl_pose",
        jpeg_quality: int = 90,
        video_fps: float = 15.0,
        mcap_profile: str = "ros2",
        compression: str | None = None,
        video_odometry: str = "csv",
        mcap_chunk_size: int = 4 * 1024 * 1024,
    ) -> None:
        path = Path(path)
        if fmt not in LOG_FORMATS:
            raise WriterError(fmt, "unknown log format", f"use one of {', '.join(LOG_FORMATS)}")
        if image not in ("raw", *COMPRESSED_FORMATS, *RAW_ENCODINGS):
            raise WriterError(image, "unknown image kind", "use jpeg, png, raw or a sensor_msgs/Image encoding")
        if path.exists():
            raise WriterError(path, "exists already, not overwriting", "remove it or choose another name")
        self.path, self.fmt = path, fmt
        self.image = "bgr8" if image == "raw" else image
        self.compressed = self.image in COMPRESSED_FORMATS
        default_topic = "/camera/image_raw/compressed" if self.compressed else "/camera/image_raw"
        self.camera_topic = camera_topic or default_topic
        self.odom_topic, self.cmd_vel_topic = odom_topic, cmd_vel_topic
        self.jpeg_quality = int(jpeg_quality)
        self.tf_topic, self.pose_topic = tf_topic, pose_topic
        self.counts = {"camera": 0, "odom": 0, "cmd_vel": 0, "tf": 0, "pose": 0}
        self._backend: _BagBackend | _McapBackend | _VideoBackend
        path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "video":
            self._backend = _VideoBackend(path, float(video_fps), video_odometry, odom_topic, cmd_vel_topic)
        elif fmt == "mcap":
            self._backend = _McapBackend(path, mcap_profile, compression, mcap_chunk_size)
        else:
            self._backend = _BagBackend(path, fmt, compression, ros1=fmt == "rosbag1")
        self._closed = False

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Finish the log (index, summary, sidecar); idempotent."""
        if not self._closed:
            self._closed = True
            self._backend.close()

    def _encode(self, s: CameraSample) -> tuple[str, bytes]:
        img = np.asarray(s.image_bgr)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise WriterError(self.path, f"camera frame has shape {img.shape} {img.dtype}", "pass HxWx3 uint8 BGR")
        if self.compressed:
            params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality] if self.image == "jpeg" else []
            ok, buf = cv2.imencode(".jpg" if self.image == "jpeg" else ".png", img, params)
            if not ok:
                raise WriterError(self.path, "cv2 could not encode a frame", "check the frame")
            return COMPRESSED_TYPE, buf.tobytes()
        data, step = bgr_to_encoding(img, self.image)
        assert isinstance(self._backend, (_BagBackend, _McapBackend))
        return IMAGE_TYPE, self._backend.msgs.image(s.stamp_ns, data, self.image, img.shape[1], img.shape[0], step)

    def write_camera(self, s: CameraSample) -> None:
        """Write one camera frame (encoded as this writer's ``image`` kind)."""
        if isinstance(self._backend, _VideoBackend):
            self._backend.write_frame(s)
        else:
            msgtype, payload = self._encode(s)
            if msgtype == COMPRESSED_TYPE:
                payload = self._backend.msgs.compressed(s.stamp_ns, payload, self.image)
            self._backend.write(self.camera_topic, msgtype, s.log_time_ns, payload)
        self.counts["camera"] += 1

    def write_camera_message(
        self,
        log_time_ns: int,
        stamp_ns: int,
        data: bytes,
        encoding: str,
        *,
        width: int = 0,
        height: int = 0,
        step: int = 0,
    ) -> None:
        """Write a camera message with exactly these bytes (e.g. a corrupt JPEG for a test); not for video.

        ``encoding`` ``jpeg``/``png`` writes a CompressedImage with that format (width/height unused);
        anything else writes an Image with that encoding, size and step.
        """
        if isinstance(self._backend, _VideoBackend):
            raise WriterError(self.path, "a video holds decoded frames only", "use write_camera")
        if encoding in COMPRESSED_FORMATS:
            self._backend.write(
                self.camera_topic, COMPRESSED_TYPE, log_time_ns, self._backend.msgs.compressed(stamp_ns, data, encoding)
            )
        else:
            payload = self._backend.msgs.image(stamp_ns, data, encoding, width, height, step)
            self._backend.write(self.camera_topic, IMAGE_TYPE, log_time_ns, payload)
        self.counts["camera"] += 1

    def write_odom(self, s: OdomSample) -> None:
        """Write one ``nav_msgs/Odometry`` (pose, twist, zero covariances)."""
        if isinstance(self._backend, _VideoBackend):
            self._backend.write_odom(s)
        else:
            self._backend.write(self.odom_topic, ODOMETRY_TYPE, s.log_time_ns, self._backend.msgs.odometry(s))
        self.counts["odom"] += 1

    def write_cmd_vel(self, s: TwistSample) -> None:
        """Write one ``geometry_msgs/Twist`` on the cmd_vel topic (dropped when that topic is ``None``)."""
        if self.cmd_vel_topic is None:
            return
        if isinstance(self._backend, _VideoBackend):
            self._backend.write_cmd_vel(s)
        else:
            self._backend.write(self.cmd_vel_topic, TWIST_TYPE, s.log_time_ns, self._backend.msgs.twist(s))
        self.counts["cmd_vel"] += 1

    def write_tf(self, s: TfSample) -> None:
        """Write one ``tf2_msgs/TFMessage`` (one transform) on the tf topic; a video has none (not written)."""
        if isinstance(self._backend, _VideoBackend):
            return
        self._backend.write(self.tf_topic, TF_TYPE, s.log_time_ns, self._backend.msgs.tf(s))
        self.counts["tf"] += 1

    def write_pose(self, s: PoseSample) -> None:
        """Write one ``PoseWithCovarianceStamped`` on the pose topic (a video: a row of its TUM sidecar)."""
        if isinstance(self._backend, _VideoBackend):
            self._backend.write_pose(s)
        else:
            self._backend.write(self.pose_topic, POSE_COV_TYPE, s.log_time_ns, self._backend.msgs.pose(s))
        self.counts["pose"] += 1
