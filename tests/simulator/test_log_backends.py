"""The back ends' time and odometry helpers (the back ends themselves are tested through LogWriter round trips in
test_writers.py, read back by independent readers)."""

from __future__ import annotations

import math
from decimal import Decimal

import pytest

from simulator.log_backends import interpolate, quat_from_yaw, restamp, seconds_text
from simulator.log_samples import OdomSample


@pytest.mark.parametrize(
    ("ns", "text"),
    [(0, "0.000000000"), (1_700_000_000_033_333_333, "1700000000.033333333"), (-1_500_000_000, "-1.500000000")],
)
def test_seconds_text_is_exact(ns: int, text: str) -> None:
    assert seconds_text(ns) == text
    assert Decimal(text) * 10**9 == ns  # no float rounding anywhere


def test_interpolate_is_linear_and_takes_the_short_arc_of_yaw() -> None:
    a = OdomSample(log_time_ns=100, stamp_ns=1_000, x=0.0, y=2.0, yaw=math.pi - 0.1, vx=0.2, wz=0.0)
    b = OdomSample(log_time_ns=300, stamp_ns=3_000, x=1.0, y=4.0, yaw=-math.pi + 0.1, vx=0.4, wz=1.0)
    m = interpolate(a, b, 2_000)
    assert (m.stamp_ns, m.log_time_ns) == (2_000, 200)
    assert (m.x, m.y, m.vx, m.wz) == pytest.approx((0.5, 3.0, 0.3, 0.5))
    assert math.cos(m.yaw) == pytest.approx(-1.0)  # through pi, not back through 0
    assert m.yaw == pytest.approx(math.pi)


def test_restamp_keeps_everything_but_the_stamp() -> None:
    a = OdomSample(log_time_ns=7, stamp_ns=1, x=1.0, y=2.0, yaw=0.3, vx=0.5, wz=-0.1)
    r = restamp(a, 99)
    assert r.stamp_ns == 99
    assert (r.log_time_ns, r.x, r.y, r.yaw, r.vx, r.wz) == (7, 1.0, 2.0, 0.3, 0.5, -0.1)


def test_quat_from_yaw_is_a_unit_rotation_about_z() -> None:
    qx, qy, qz, qw = quat_from_yaw(math.pi / 2)
    assert (qx, qy) == (0.0, 0.0)
    assert qz**2 + qw**2 == pytest.approx(1.0)
    assert 2 * math.atan2(qz, qw) == pytest.approx(math.pi / 2)
