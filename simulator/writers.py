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

The records and formats live in :mod:`simulator.log_samples`, the back ends in :mod:`simulator.log_backends`; this
module is the one API, and re-exports the records.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simulator.log_backends import BagBackend, McapBackend, VideoBackend
from simulator.log_samples import (
    COMPRESSED_FORMATS,
    COMPRESSED_TYPE,
    IMAGE_TYPE,
    LOG_FORMATS,
    ODOMETRY_TYPE,
    POSE_COV_TYPE,
    RAW_ENCODINGS,
    TF_TYPE,
    TWIST_TYPE,
    CameraSample,
    OdomSample,
    PoseSample,
    TfSample,
    TwistSample,
    WriterError,
    bgr_to_encoding,
)

__all__ = [
    "LOG_FORMATS",
    "RAW_ENCODINGS",
    "CameraSample",
    "LogWriter",
    "OdomSample",
    "PoseSample",
    "TfSample",
    "TwistSample",
    "WriterError",
    "bgr_to_encoding",
]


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
        self._backend: BagBackend | McapBackend | VideoBackend
        path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "video":
            self._backend = VideoBackend(path, float(video_fps), video_odometry, odom_topic, cmd_vel_topic)
        elif fmt == "mcap":
            self._backend = McapBackend(path, mcap_profile, compression, mcap_chunk_size)
        else:
            self._backend = BagBackend(path, fmt, compression, ros1=fmt == "rosbag1")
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
        assert isinstance(self._backend, (BagBackend, McapBackend))
        return IMAGE_TYPE, self._backend.msgs.image(s.stamp_ns, data, self.image, img.shape[1], img.shape[0], step)

    def write_camera(self, s: CameraSample) -> None:
        """Write one camera frame (encoded as this writer's ``image`` kind)."""
        if isinstance(self._backend, VideoBackend):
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
        if isinstance(self._backend, VideoBackend):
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
        if isinstance(self._backend, VideoBackend):
            self._backend.write_odom(s)
        else:
            self._backend.write(self.odom_topic, ODOMETRY_TYPE, s.log_time_ns, self._backend.msgs.odometry(s))
        self.counts["odom"] += 1

    def write_cmd_vel(self, s: TwistSample) -> None:
        """Write one ``geometry_msgs/Twist`` on the cmd_vel topic (dropped when that topic is ``None``)."""
        if self.cmd_vel_topic is None:
            return
        if isinstance(self._backend, VideoBackend):
            self._backend.write_cmd_vel(s)
        else:
            self._backend.write(self.cmd_vel_topic, TWIST_TYPE, s.log_time_ns, self._backend.msgs.twist(s))
        self.counts["cmd_vel"] += 1

    def write_tf(self, s: TfSample) -> None:
        """Write one ``tf2_msgs/TFMessage`` (one transform) on the tf topic; a video has none (not written)."""
        if isinstance(self._backend, VideoBackend):
            return
        self._backend.write(self.tf_topic, TF_TYPE, s.log_time_ns, self._backend.msgs.tf(s))
        self.counts["tf"] += 1

    def write_pose(self, s: PoseSample) -> None:
        """Write one ``PoseWithCovarianceStamped`` on the pose topic (a video: a row of its TUM sidecar)."""
        if isinstance(self._backend, VideoBackend):
            self._backend.write_pose(s)
        else:
            self._backend.write(self.pose_topic, POSE_COV_TYPE, s.log_time_ns, self._backend.msgs.pose(s))
        self.counts["pose"] += 1
