"""The odometry a live run has received so far, and the robot's speed and pose at a camera frame's time from it."""

from __future__ import annotations

import bisect
import math

import numpy as np

from costmap.live.messages import MotionMessage
from pipeline.ingest.speed import build_track, motion_at
from pipeline.ingest.timebase import CameraClock, motion_times
from pipeline.readers.base import MotionSeries

WINDOW_NS = 3_000_000_000  # odometry used around a frame's time for its speed and pose
KEEP_NS = 20_000_000_000  # odometry kept in memory behind the newest message


class MotionBuffer:
    """The odometry received so far (the last :data:`KEEP_NS`), and speed/pose at a time from it."""

    def __init__(self, max_gap_s: float) -> None:
        self.max_gap_s = max_gap_s
        self.rows: list[tuple[int, int, float, float, float, float]] = []
        self.log: list[int] = []
        self.topic = self.msgtype = self.frame_id = self.child_frame_id = ""
        self.count = 0
        self.notes: set[str] = set()

    def add(self, m: MotionMessage) -> None:
        if not self.topic:
            self.topic, self.msgtype, self.frame_id, self.child_frame_id = m.topic, m.msgtype, m.frame_id, \
                m.child_frame_id
        self.count += 1
        i = bisect.bisect_right(self.log, m.log_time_ns)
        self.log.insert(i, m.log_time_ns)
        self.rows.insert(i, (m.log_time_ns, m.header_stamp_ns, m.vx, m.x, m.y, m.yaw))
        if len(self.log) > 512 and self.log[-1] - self.log[0] > 2 * KEEP_NS:
            cut = bisect.bisect_left(self.log, self.log[-1] - KEEP_NS)
            del self.log[:cut], self.rows[:cut]

    @property
    def newest_log_ns(self) -> int | None:
        return self.log[-1] if self.log else None

    def at(self, stamp_ns: int, clock: CameraClock, reverse: bool) -> tuple[float, float, float, float]:
        """(speed, x, y, yaw) at ``stamp_ns`` on the camera's time base (NaN where unknown)."""
        nan = (math.nan,) * 4
        if not self.log:
            return nan
        shift = clock.base.offset_ns if clock.base.kind == "header" else 0
        lo = bisect.bisect_left(self.log, stamp_ns + shift - WINDOW_NS)
        hi = bisect.bisect_right(self.log, stamp_ns + shift + WINDOW_NS)
        rows = self.rows[lo:hi]
        if not rows:
            return nan
        a = np.array(rows, np.float64)
        series = MotionSeries(topic=self.topic, msgtype=self.msgtype, log_time_ns=a[:, 0].astype(np.int64),
                              header_stamp_ns=a[:, 1].astype(np.int64), vx=a[:, 2], x=a[:, 3], y=a[:, 4],
                              yaw=a[:, 5], frame_id=self.frame_id, child_frame_id=self.child_frame_id)
        mc = motion_times(series.log_time_ns, series.header_stamp_ns, clock.base)
        track = build_track(series, mc.t_ns, mc.order, max_gap_s=self.max_gap_s, reverse=reverse)
        self.notes.update(track.warnings)
        fm = motion_at(track, [stamp_ns])
        return float(fm.speed[0]), float(fm.x[0]), float(fm.y[0]), float(fm.yaw[0])
