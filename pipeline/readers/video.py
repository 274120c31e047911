"""A video (``.mp4``, ``.avi``, ``.mkv``, ``.mov`` ...) with its odometry (a CSV, or a bag/MCAP holding odometry).

Clock: a video has none of its own, so its frames are placed on the **odometry clock**. That clock is the CSV's
time column, or for a bag the odometry header stamps (its log times where any stamp is zero). The first frame is
at the odometry's first message plus ``time_offset_s`` (default 0), and frame ``i`` at that instant plus its
``CAP_PROP_POS_MSEC`` (its presentation time; ``i / fps`` when the container gives none). ``RawFrame.log_time_ns``
holds that time, ``header_stamp_ns`` is ``None``, ``encoding`` is ``decoded-bgr``. ``read_motion`` returns the
odometry with ``log_time_ns`` on the same clock.

The "first message" is that of the motion topic the ingest would take by default: the CSV, or in a bag the
Odometry topic (a Twist/TwistStamped topic when there is none; the first by name when there are several).
Frames are decoded sequentially with ``cv2.VideoCapture`` (a codec allows nothing else).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipeline.errors import SourceError
from pipeline.readers.base import (
    CMD_VEL_TYPES,
    CSV_ODOMETRY_TYPE,
    ODOMETRY_TYPES,
    VIDEO_TYPE,
    LogReader,
    MotionSeries,
    RawFrame,
    TopicInfo,
)
from pipeline.readers.odometry_csv import read_odometry_csv

VIDEO_TOPIC = "video"


def odometry_clock(series: MotionSeries) -> MotionSeries:
    """``series`` with ``log_time_ns`` set to its header stamps (when all are set), sorted by that clock."""
    if series.msgtype == CSV_ODOMETRY_TYPE or len(series) == 0 or np.any(series.header_stamp_ns <= 0):
        return series
    order = np.argsort(series.header_stamp_ns, kind="stable")
    return MotionSeries(
        topic=series.topic,
        msgtype=series.msgtype,
        log_time_ns=series.header_stamp_ns[order],
        header_stamp_ns=series.header_stamp_ns[order],
        vx=series.vx[order],
        x=series.x[order],
        y=series.y[order],
        yaw=series.yaw[order],
    )


class VideoReader:
    """A :class:`~pipeline.readers.base.LogReader` over a video and its odometry (``format`` ``video``).

    Args:
        path: The video file.
        odometry: The odometry: a ``.csv`` or a log readable by :func:`pipeline.readers.open_source`.
        odometry_columns: CSV column mapping (see :mod:`pipeline.readers.motion`).
        time_offset_s: Seconds from the odometry's first message to the first frame (default 0).
        open_log: Opens a bag/MCAP odometry file (injected to avoid an import cycle).
    """

    format = "video"

    def __init__(
        self,
        path: Path,
        odometry: Path | None,
        *,
        odometry_columns: Mapping[str, str] | str | None = None,
        time_offset_s: float | None = None,
        open_log: Any = None,
    ) -> None:
        self.path = Path(path)
        self.odometry = Path(odometry) if odometry is not None else None
        self.odometry_columns = odometry_columns
        self.time_offset_s = float(time_offset_s or 0.0)
        self.warnings: list[str] = []
        self._open_log = open_log
        self._inner: LogReader | None = None
        self._csv: MotionSeries | None = None
        self._motion_topics: list[TopicInfo] = []
        self.clock_start_ns = 0
        self.frame_count = 0
        self.fps = 0.0
        self.width = 0
        self.height = 0

    def __enter__(self) -> VideoReader:
        if not self.path.exists():
            raise SourceError(self.path, "does not exist", "check the path")
        cap = self._capture()
        self.frame_count = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
        self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.width, self.height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        cap.release()
        if self.odometry is None:
            raise SourceError(
                self.path,
                "a video without odometry",
                f"put {self.path.stem}.odometry.csv (or .bag) next to it, or pass --odometry",
            )
        if not self.odometry.exists():
            raise SourceError(self.odometry, "odometry file does not exist", "check the --odometry path")
        if self.odometry.suffix.lower() == ".csv":
            self._csv = read_odometry_csv(self.odometry, self.odometry_columns)
            self._motion_topics = [TopicInfo(self._csv.topic, CSV_ODOMETRY_TYPE, len(self._csv))]
            first = self._csv
        else:
            if self._open_log is None:
                raise SourceError(self.odometry, "cannot open an odometry log here", "pass a CSV")
            inner: LogReader = self._open_log(self.odometry)
            self._inner = inner.__enter__()
            self.warnings.extend(self._inner.warnings)
            topics = self._inner.topics()
            self._motion_topics = [t for t in topics if t.msgtype in ODOMETRY_TYPES + CMD_VEL_TYPES]
            odo = [t for t in self._motion_topics if t.msgtype in ODOMETRY_TYPES and t.count > 0]
            cmd = [t for t in self._motion_topics if t.msgtype in CMD_VEL_TYPES and t.count > 0]
            if not odo and not cmd:
                self.__exit__()
                listed = ", ".join(f"{t.topic} ({t.msgtype})" for t in topics) or "none"
                raise SourceError(
                    self.odometry,
                    f"no odometry or twist topic for the video (topics: {listed})",
                    "pass a bag with nav_msgs/Odometry, or a CSV",
                )
            first = self.read_motion((odo or cmd)[0].topic)
        if len(first) == 0:
            self.__exit__()
            raise SourceError(self.odometry, "the odometry has no messages", "record odometry")
        self.clock_start_ns = int(first.log_time_ns[0])
        return self

    def __exit__(self, *exc: object) -> None:
        if self._inner is not None:
            self._inner.__exit__(None, None, None)
            self._inner = None

    def _capture(self) -> Any:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            cap.release()
            raise SourceError(
                self.path,
                "OpenCV cannot open this video (damaged, or a codec it lacks)",
                "convert it, e.g. `ffmpeg -i IN -c:v mjpeg OUT.avi`, or check the file",
            )
        return cap

    def topics(self) -> list[TopicInfo]:
        """The video's frames (topic ``video``) and the odometry's motion topics."""
        return [TopicInfo(VIDEO_TOPIC, VIDEO_TYPE, self.frame_count), *self._motion_topics]

    def iter_camera(self, topic: str = VIDEO_TOPIC) -> Iterator[RawFrame]:
        """Every frame, decoded sequentially, on the odometry clock."""
        if topic != VIDEO_TOPIC:
            raise SourceError(self.path, f"no camera topic {topic} in a video", f"use {VIDEO_TOPIC}")
        return self._frames()

    def _frames(self) -> Iterator[RawFrame]:
        cap = self._capture()
        start = self.clock_start_ns + round(self.time_offset_s * 1e9)
        fps = self.fps if self.fps > 0 else 30.0
        index = 0
        last_ms = -1.0
        try:
            while True:
                ok, img = cap.read()
                if not ok or img is None:
                    break
                pos_ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
                if not np.isfinite(pos_ms) or pos_ms < 0 or (index > 0 and pos_ms <= last_ms):
                    pos_ms = index * 1000.0 / fps  # no usable presentation time
                last_ms = pos_ms
                img = np.ascontiguousarray(img)
                h, w = img.shape[:2]
                t = start + round(pos_ms * 1e6)
                yield RawFrame(
                    index=index,
                    log_time_ns=t,
                    header_stamp_ns=None,
                    encoding="decoded-bgr",
                    data=img.tobytes(),
                    width=w,
                    height=h,
                    step=w * 3,
                    pts_ns=round(pos_ms * 1e6),
                )
                index += 1
        finally:
            cap.release()
        if self.frame_count and index < 0.9 * self.frame_count:
            self.warnings.append(f"{self.path}: decoded {index} of {self.frame_count} frames; the rest is unreadable")
        if index == 0:
            raise SourceError(self.path, "no frame could be decoded", "check the video, or convert it with ffmpeg")

    def read_motion(self, topic: str) -> MotionSeries:
        """The odometry, with ``log_time_ns`` on the odometry clock (CSV time, or the bag's header stamps)."""
        if self._csv is not None:
            if topic not in (self._csv.topic, CSV_ODOMETRY_TYPE):
                raise SourceError(self.path, f"no motion topic {topic}", f"use {self._csv.topic}")
            return self._csv
        if self._inner is None:
            raise RuntimeError("use the reader inside a with block")
        return odometry_clock(self._inner.read_motion(topic))
