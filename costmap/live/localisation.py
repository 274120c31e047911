"""Map-frame poses in a live run: the ``map -> odom`` corrections received so far, applied to the odometry.

A live source passes on the ``/tf`` ``map -> odom`` transforms of its stream and the poses of its
``PoseWithCovarianceStamped`` topic (``/amcl_pose``) as :class:`LocalisationMessage` s. :class:`LiveLocalisation`
picks the source as ingest's ``--pose-source`` does (``auto``: ``tf``, else ``amcl``; a live run has no trajectory
file), at the run's first mapped frame, from what has arrived by then. An AMCL pose ``P_k`` becomes the correction
``P_k * odom(t_k)^-1`` once the odometry at its time ``t_k`` has arrived (as ingest computes it). A frame's map pose
is ``C(t) * odom(t)`` with ``C`` as the ingest computes it (:func:`pipeline.ingest.poses.correction_at`):
interpolated between two updates, held across a jump, unknown more than ``max_gap_s`` after the last one. A frame
mapped before the next update has arrived holds the latest (tf2 would wait or refuse to extrapolate; a robot cannot
wait). The run draws its costmap in the map frame when the chosen source gave an update before its first mapped
frame, else in the odometry frame for the whole run (one frame per costmap), and says which.

How sure: the covariance of the pose topic (also beside ``tf``) gives each frame the localiser's std, as at ingest
(:func:`pipeline.ingest.poses.std_at`, from the updates received so far); a frame over ``max_pose_std`` is placed by
odometry from the last frame the localiser was sure of (its correction held), or left off the costmap when that is
over :data:`costmap.poses.MAX_DEAD_RECKONING_S` old, and counted, as `gonogo-map costmap --max-pose-std` does.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from costmap.poses import MAX_DEAD_RECKONING_S, unsure_phrase
from pipeline.ingest.poses import correction_at, std_at
from pipeline.ingest.timebase import CameraClock, motion_times

KEEP_NS = 60_000_000_000  # corrections kept behind the newest
LIVE_POSE_SOURCES = ("auto", "tf", "amcl", "odometry")  # auto: tf, else amcl (ingest's order, no trajectory file)
PENDING_NS = 2_000_000_000  # an AMCL pose waits this long (log time) for the odometry at its time
OdomAt = Callable[[int], tuple[float, float, float]]  # the odometry pose at a stamp on the camera clock (NaN: none)


@dataclass(frozen=True)
class LocalisationMessage:
    """One ``map -> odom`` correction from ``/tf`` (``kind`` ``tf``), or one robot pose in the map frame from a
    ``PoseWithCovarianceStamped`` topic (``kind`` ``amcl``, with the position std its covariance reports)."""

    topic: str
    log_time_ns: int
    header_stamp_ns: int
    x: float
    y: float
    yaw: float
    kind: str = "tf"
    std_xy: float = math.nan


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


class LiveLocalisation:
    """The chosen localisation of a live run: ``tf`` corrections, or AMCL poses made corrections, and the std."""

    def __init__(self, source: str = "auto", max_gap_s: float = 1.0, max_pose_std: float | None = None) -> None:
        if source not in LIVE_POSE_SOURCES:
            raise ValueError(f"unknown pose source {source!r}; use one of {', '.join(LIVE_POSE_SOURCES)}")
        self.want, self.max_pose_std = source, max_pose_std
        self.max_gap_ns = round(max_gap_s * 1e9)
        self.tf, self.amcl = CorrectionBuffer(max_gap_s), CorrectionBuffer(max_gap_s)
        self.pending: list[LocalisationMessage] = []
        self.std_rows: list[tuple[int, int, float]] = []  # (log, header stamp, std) of the pose topic
        self.amcl_topic = ""
        self.amcl_count = self.unconverted = self.unsure = self.unsure_left_out = 0
        self.last_sure: tuple[int, float, float, float] | None = None  # (stamp, map -> odom) of the last sure frame
        self.chosen: str | None = None  # tf, amcl or odometry, at the first mapped frame

    def add(self, m: LocalisationMessage) -> None:
        if m.kind == "tf":
            if self.want in ("auto", "tf"):
                self.tf.add(m)
            return
        self.amcl_topic = self.amcl_topic or m.topic
        if m.topic != self.amcl_topic:
            return
        self.amcl_count += 1
        self.std_rows.append((m.log_time_ns, m.header_stamp_ns, m.std_xy))
        if len(self.std_rows) > 1024 and self.std_rows[-1][0] - self.std_rows[0][0] > 2 * KEEP_NS:
            newest = self.std_rows[-1][0]
            self.std_rows = [r for r in self.std_rows if r[0] >= newest - KEEP_NS]
        if self.want in ("auto", "amcl"):
            self.pending.append(m)

    def decide(self) -> str:
        """The source, fixed at the first call (the run's first mapped frame): what has arrived by then."""
        if self.chosen is None:
            if self.want in ("auto", "tf") and self.tf.count:
                self.chosen = "tf"
            elif self.want in ("auto", "amcl") and self.amcl_count:
                self.chosen = "amcl"
            else:
                self.chosen = "odometry"
        return self.chosen

    @property
    def topic(self) -> str:
        return {"tf": f"{self.tf.topic} map -> odom", "amcl": self.amcl_topic}.get(self.chosen or "", "")

    def map_pose(self, stamp_ns: int, clock: CameraClock, x: float, y: float, yaw: float,
                 odom_at: OdomAt, newest_odom_log_ns: int | None) -> tuple[float, float, float]:
        """The map pose of odometry pose ``(x, y, yaw)`` at ``stamp_ns`` (NaN where none holds); where the
        localiser's std exceeds ``max_pose_std`` (counted in ``unsure``), dead reckoning from the last sure frame."""
        nan = (math.nan, math.nan, math.nan)
        if self.decide() == "odometry":
            return nan
        if self.chosen == "amcl":
            self._convert(clock, odom_at, newest_odom_log_ns)
        pose = (self.tf if self.chosen == "tf" else self.amcl).map_pose(stamp_ns, clock, x, y, yaw)
        if not math.isfinite(pose[0]):
            return pose
        if self.max_pose_std is None or not self.std(stamp_ns, clock) > self.max_pose_std:
            cyaw = pose[2] - yaw
            c, s = math.cos(cyaw), math.sin(cyaw)
            self.last_sure = (stamp_ns, pose[0] - (c * x - s * y), pose[1] - (s * x + c * y), cyaw)
            return pose
        self.unsure += 1
        if self.last_sure is None or stamp_ns - self.last_sure[0] > MAX_DEAD_RECKONING_S * 1e9:
            self.unsure_left_out += 1
            return nan
        _t, cx, cy, cyaw = self.last_sure
        c, s = math.cos(cyaw), math.sin(cyaw)
        return cx + c * x - s * y, cy + s * x + c * y, math.remainder(cyaw + yaw, 2 * math.pi)

    def std(self, stamp_ns: int, clock: CameraClock) -> float:
        """The localiser's std at ``stamp_ns`` from the pose topic's updates so far (NaN: none)."""
        if not self.std_rows:
            return math.nan
        a = np.array(self.std_rows, np.float64)
        mc = motion_times(a[:, 0].astype(np.int64), a[:, 1].astype(np.int64), clock.base)
        return float(std_at(mc.t_ns, a[mc.order, 2], np.array([stamp_ns], np.int64), self.max_gap_ns)[0])

    def _convert(self, clock: CameraClock, odom_at: OdomAt, newest_odom_log_ns: int | None) -> None:
        """AMCL poses whose odometry has arrived become corrections ``P * odom(t)^-1``; one that waited past
        :data:`PENDING_NS` for it is dropped and counted."""
        keep: list[LocalisationMessage] = []
        for m in self.pending:
            mc = motion_times(np.array([m.log_time_ns], np.int64), np.array([m.header_stamp_ns], np.int64),
                              clock.base)
            ox, oy, oyaw = odom_at(int(mc.t_ns[0]))
            if not (math.isfinite(ox) and math.isfinite(oy) and math.isfinite(oyaw)):
                if newest_odom_log_ns is None or newest_odom_log_ns < m.log_time_ns + PENDING_NS:
                    keep.append(m)
                else:
                    self.unconverted += 1
                continue
            c, s = math.cos(m.yaw - oyaw), math.sin(m.yaw - oyaw)
            cx, cy = m.x - (c * ox - s * oy), m.y - (s * ox + c * oy)
            self.amcl.add(LocalisationMessage(m.topic, m.log_time_ns, m.header_stamp_ns, cx, cy,
                                              math.remainder(m.yaw - oyaw, 2 * math.pi)))
        self.pending = keep

    def describe(self) -> str:
        """The run's poses line."""
        if self.chosen in ("tf", "amcl"):
            extra = ""
            if self.unsure and self.max_pose_std is not None:
                extra = "; " + unsure_phrase(self.unsure, self.unsure_left_out, self.max_pose_std)
            return f"poses: map frame from {self.chosen} ({self.topic}){extra}"
        why = {"odometry": "--pose-source odometry", "tf": "no map -> odom on /tf before the first frame",
               "amcl": "no /amcl_pose before the first frame"}.get(self.want,
                                                                   "no map -> odom on /tf nor /amcl_pose before "
                                                                   "the first frame")
        return f"poses: odometry frame ({why})"
