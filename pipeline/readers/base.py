"""The reader contract: what every log reader gives the ingest engine.

A reader is a context manager over one source (a ROS1 bag, a ROS2 bag folder or ``.db3``,
a standalone ``.mcap``, or a video with its odometry). It streams camera messages *undecoded*
(so the engine decodes only the frames it samples, on several threads) and returns the motion
topic as numpy arrays. Readers raise :class:`pipeline.errors.SourceError` naming the file.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

#: The camera "topic" of a video source: frames decoded by cv2, placed on the odometry clock.
VIDEO_TYPE = "video/frames"
#: The motion "topic" of a video's odometry CSV (``speed_source`` ``csv``).
CSV_ODOMETRY_TYPE = "text/csv+odometry"

CAMERA_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", VIDEO_TYPE)
ODOMETRY_TYPES = ("nav_msgs/msg/Odometry", CSV_ODOMETRY_TYPE)
CMD_VEL_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")


@dataclass(frozen=True)
class TopicInfo:
    """A topic in a log; ``msgtype`` always in ROS2 form (``sensor_msgs/msg/Image``)."""

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class RawFrame:
    """One camera message (or video frame), not decoded yet; picklable, so threads or processes can decode it.

    ``encoding`` is ``jpeg``/``png`` for CompressedImage, the ROS encoding (``rgb8``, ``bgr8``, ``mono8``,
    ``yuv422``, ``bayer_rggb8`` ...) for Image, or ``decoded-bgr`` for a video frame already decoded
    (``data`` then holds ``height*width*3`` BGR bytes). ``is_bigendian`` is the Image field (16-bit encodings).
    """

    index: int
    log_time_ns: int
    header_stamp_ns: int | None
    encoding: str
    data: bytes
    width: int = 0
    height: int = 0
    step: int = 0
    is_bigendian: bool = False
    pts_ns: int | None = None  # a video frame's own presentation time (its frame id's stamp); None for messages


@dataclass(frozen=True)
class MotionSeries:
    """A motion topic as arrays, sorted by ``log_time_ns``.

    ``vx`` is the forward twist (NaN where the message had none); ``x``/``y``/``yaw`` the pose (NaN where
    absent, e.g. cmd_vel). ``header_stamp_ns`` is 0 where a message had no usable header. Values may be NaN or
    inf as recorded: the speed stage drops them per field, with a counted warning.

    ``frame_id`` / ``child_frame_id`` are the Odometry's pose frame and twist frame (the first message's; empty
    for other types and CSVs). ``time_unit`` is the unit a CSV's time column was read in (``s``, ``ms``, ``us``,
    ``ns``, or ``s+ns`` for a ``sec`` + ``nsec`` pair; empty for messages). ``warnings`` holds what the parser
    inferred or read past, one line each (e.g. ``odometry CSV time unit: ms (inferred from the median step 20 ms,
    50 Hz)``), for the ingest to print.
    """

    topic: str
    msgtype: str
    log_time_ns: npt.NDArray[np.int64]
    header_stamp_ns: npt.NDArray[np.int64]
    vx: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    yaw: npt.NDArray[np.float64]
    frame_id: str = ""
    child_frame_id: str = ""
    time_unit: str = ""
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])


class LogReader(Protocol):
    """What the ingest engine needs from a source."""

    path: Path
    format: str  # rosbag1, rosbag2-sqlite3, rosbag2-mcap, mcap-ros1, mcap-ros2, video
    warnings: list[str]  # problems read past (e.g. a truncated MCAP salvaged); one line each, naming the file

    def __enter__(self) -> LogReader: ...

    def __exit__(self, *exc: object) -> None: ...

    def topics(self) -> list[TopicInfo]:
        """Every topic with its type and message count."""
        ...

    def iter_camera(self, topic: str) -> Iterator[RawFrame]:
        """Camera messages of ``topic`` in log-time order, undecoded; header stamps parsed cheaply."""
        ...

    def read_motion(self, topic: str) -> MotionSeries:
        """The whole motion topic (small: tens of bytes per message)."""
        ...
