"""Map-frame poses in a live run: the ``map -> odom`` corrections received so far, applied to the odometry.

A live source passes on the ``/tf`` ``map -> odom`` transforms of its stream (:class:`LocalisationMessage`).
:class:`CorrectionBuffer` keeps them; a frame's map pose is ``C(t) * odom(t)`` with ``C`` as the ingest computes it
(:func:`pipeline.ingest.poses.correction_at`): interpolated between two updates, held across a jump, unknown more
than ``max_gap_s`` after the last one. A frame mapped before the next update has arrived holds the latest (tf2
would wait or refuse to extrapolate; a robot cannot wait). The run draws its costmap in the map frame when a
correction arrived before its first mapped frame, else in the odometry frame for the whole run (one frame per
costmap), and says which.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from pipeline.ingest.poses import correction_at
from pipeline.ingest.timebase import CameraClock, motion_times

KEEP_NS = 60_000_000_000  # corrections kept behind the newest


@dataclass(frozen=True)
class LocalisationMessage:
    """One ``map -> odom`` correction from ``/tf``."""

    topic: str
    log_time_ns: int
    header_stamp_ns: int
    x: float
    y: float
    yaw: float


class CorrectionBuffer:
    """The corrections received so far and the map pose of a frame from them."""

    def __init__(self, max_gap_s: float = 1.0) -> None:
        self.max_gap_ns = round(max_gap_s * 1e9)
        self.log: list[int] = []
        self.rows: list[tuple[int, float, float, float]] = []
        self.topic = ""
        self.count = 0

    def add(self, m: LocalisationMessage) -> None:
        self.topic = self.topic or m.topic
        self.count += 1
        i = bisect.bisect_right(self.log, m.log_time_ns)
        self.log.insert(i, m.log_time_ns)
        self.rows.insert(i, (m.header_stamp_ns, m.x, m.y, m.yaw))
        if len(self.log) > 1024 and self.log[-1] - self.log[0] > 2 * KEEP_NS:
            cut = bisect.bisect_left(self.log, self.log[-1] - KEEP_NS)
            del self.log[:cut], self.rows[:cut]

    def map_pose(self, stamp_ns: int, clock: CameraClock, x: float, y: float,
                 yaw: float) -> tuple[float, float, float]:
        """The map pose of odometry pose ``(x, y, yaw)`` at ``stamp_ns`` (NaN where no correction holds)."""
        nan = (math.nan, math.nan, math.nan)
        if not self.log or not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            return nan
        a = np.array(self.rows, np.float64)
        mc = motion_times(np.array(self.log, np.int64), a[:, 0].astype(np.int64), clock.base)
        cx, cy, cyaw, _why, _jumps = correction_at(mc.t_ns, a[mc.order, 1], a[mc.order, 2], a[mc.order, 3],
                                                   np.array([stamp_ns], np.int64), self.max_gap_ns,
                                                   frame_xy=(np.array([x]), np.array([y])))
        c, s = math.cos(float(cyaw[0])), math.sin(float(cyaw[0]))
        mx, my = float(cx[0]) + c * x - s * y, float(cy[0]) + s * x + c * y
        myaw = math.remainder(float(cyaw[0]) + yaw, 2 * math.pi)
        return (mx, my, myaw) if math.isfinite(mx) else nan
