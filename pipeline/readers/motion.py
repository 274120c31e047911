"""Motion topics as arrays: odometry and twist messages (odometry CSV files: :mod:`pipeline.readers.odometry_csv`).

Messages (rosbags-deserialised, ROS1 or ROS2):

- ``nav_msgs/Odometry``: ``vx = twist.twist.linear.x``, pose ``x, y`` and ``yaw`` from the orientation quaternion;
  ``header.frame_id`` (the pose's frame) and ``child_frame_id`` (the frame the twist is expressed in) are kept
  from the first message, so the speed stage can tell a world-frame twist (:mod:`pipeline.ingest.speed`);
- ``geometry_msgs/TwistStamped``: ``vx = twist.linear.x``, header stamp, pose NaN;
- ``geometry_msgs/Twist``: ``vx = linear.x``, no header (stamp 0), pose NaN.

Values pass through as recorded, NaN and inf included: the speed stage drops them per field, with a count.

"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.readers.base import MotionSeries

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
MOTION_TYPES = (ODOMETRY, TWIST, TWIST_STAMPED)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rotation about z) of a quaternion, in radians."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _stamp(header: Any) -> int:
    st = header.stamp
    v = int(st.sec) * 1_000_000_000 + int(st.nanosec)
    return v if v > 0 else 0


def motion_values(msgtype: str, msg: Any) -> tuple[int, float, float, float, float]:
    """``(header_stamp_ns, vx, x, y, yaw)`` of one deserialised motion message (NaN where absent)."""
    nan = math.nan
    if msgtype == ODOMETRY:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = yaw_from_quaternion(float(q.x), float(q.y), float(q.z), float(q.w))
        if float(q.x) == float(q.y) == float(q.z) == float(q.w) == 0.0:
            yaw = nan  # no orientation at all
        return _stamp(msg.header), float(msg.twist.twist.linear.x), float(p.x), float(p.y), yaw
    if msgtype == TWIST_STAMPED:
        return _stamp(msg.header), float(msg.twist.linear.x), nan, nan, nan
    if msgtype == TWIST:
        return 0, float(msg.linear.x), nan, nan, nan
    raise ValueError(f"{msgtype} is not a motion message type")


def motion_frames(msgtype: str, msg: Any) -> tuple[str, str]:
    """``(frame_id, child_frame_id)`` of a motion message: an Odometry's pose and twist frames, else empty."""
    if msgtype == ODOMETRY:
        return str(msg.header.frame_id), str(msg.child_frame_id)
    if msgtype == TWIST_STAMPED:
        return str(msg.header.frame_id), ""
    return "", ""


#: One motion row for :func:`motion_series`: ``(log_ns, header_ns, vx, x, y, yaw)``, optionally followed by the
#: message's ``(frame_id, child_frame_id)`` (see :func:`motion_record`).
MotionRow = tuple[int, int, float, float, float, float] | tuple[int, int, float, float, float, float, str, str]


def motion_record(msgtype: str, msg: Any) -> tuple[int, float, float, float, float, str, str]:
    """:func:`motion_values` followed by :func:`motion_frames`: ``(header_ns, vx, x, y, yaw, frame, child)``."""
    return (*motion_values(msgtype, msg), *motion_frames(msgtype, msg))


def motion_series(topic: str, msgtype: str, rows: Iterable[MotionRow]) -> MotionSeries:
    """A :class:`MotionSeries` from motion rows, sorted stably by log time.

    Rows are ``(log_ns, header_ns, vx, x, y, yaw)``, optionally with ``(frame_id, child_frame_id)`` appended; the
    first row that names frames gives the series' ``frame_id`` / ``child_frame_id``.
    """
    arr = list(rows)
    log = np.array([r[0] for r in arr], np.int64)
    order = np.argsort(log, kind="stable")
    frames: tuple[str, ...] = ("", "")
    for r in arr:
        extra = r[6:]
        if extra and any(extra):
            frames = extra
            break

    def col(k: int, dtype: type) -> npt.NDArray[Any]:
        return np.array([r[k] for r in arr], dtype)[order] if arr else np.zeros(0, dtype)

    return MotionSeries(
        topic=topic,
        msgtype=msgtype,
        log_time_ns=log[order],
        header_stamp_ns=col(1, np.int64),
        vx=col(2, np.float64),
        x=col(3, np.float64),
        y=col(4, np.float64),
        yaw=col(5, np.float64),
        frame_id=str(frames[0]),
        child_frame_id=str(frames[1]),
    )


# --- CSV ------------------------------------------------------------------------------------------------
