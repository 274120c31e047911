"""The live run's odometry buffer: messages in any arrival order, speed and pose at a frame's time, bounded."""

from __future__ import annotations

import math

from costmap.live.messages import MotionMessage
from costmap.live.motion import KEEP_NS, MotionBuffer
from pipeline.ingest.timebase import CameraClock, decide_time_base

NS = 1_000_000_000


def _odom(t_ns: int, v: float = 0.5) -> MotionMessage:
    return MotionMessage(topic="/odom", msgtype="nav_msgs/msg/Odometry", log_time_ns=t_ns + 5_000_000,
                         header_stamp_ns=t_ns, vx=v, x=v * t_ns / NS, y=0.0, yaw=0.0, frame_id="odom",
                         child_frame_id="base_link")


def _clock() -> CameraClock:
    stamps = [i * NS // 15 for i in range(30)]
    return CameraClock(decide_time_base([s + 8_000_000 for s in stamps], stamps, video=False))


def test_speed_and_pose_at_a_frame_time_whatever_the_arrival_order() -> None:
    buf = MotionBuffer(max_gap_s=1.0)
    times = [i * NS // 20 for i in range(200)]  # 10 s at 20 Hz
    for t in times[::2] + times[1::2]:  # every other message late
        buf.add(_odom(t))
    assert buf.count == 200 and buf.log == sorted(buf.log)
    assert buf.topic == "/odom" and buf.child_frame_id == "base_link"
    speed, x, y, yaw = buf.at(5 * NS, _clock(), reverse=False)
    assert math.isclose(speed, 0.5, abs_tol=1e-6) and math.isclose(x, 2.5, abs_tol=0.03)
    assert y == 0.0 and yaw == 0.0


def test_no_odometry_near_the_frame_gives_nan() -> None:
    buf = MotionBuffer(max_gap_s=1.0)
    assert all(math.isnan(v) for v in buf.at(NS, _clock(), reverse=False))
    buf.add(_odom(0))
    assert all(math.isnan(v) for v in buf.at(60 * NS, _clock(), reverse=False))


def test_old_odometry_is_let_go() -> None:
    buf = MotionBuffer(max_gap_s=1.0)
    for i in range(20 * 60):  # a minute at 20 Hz
        buf.add(_odom(i * NS // 20))
    assert buf.count == 1200
    assert buf.log[-1] - buf.log[0] <= 2 * KEEP_NS and len(buf.log) < 1200
