"""The tele-operation driver, odometry drift and the message clocks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.floorplan import generate_building
from simulator.robot import SIM_HZ, Trajectory, drive, message_times
from simulator.world import FLOOR, ROBOT_RADIUS_M, Building


@pytest.fixture(scope="module")
def building() -> Building:
    return generate_building("drive", 21)


@pytest.fixture(scope="module")
def traj(building: Building) -> Trajectory:
    return drive(building, building.start_poses[0], 150.0, seed=4)


def test_drive_is_deterministic(building: Building, traj: Trajectory) -> None:
    again = drive(building, building.start_poses[0], 150.0, seed=4)
    assert np.array_equal(traj.x, again.x) and np.array_equal(traj.odom_yaw, again.odom_yaw)
    other = drive(building, building.start_poses[0], 150.0, seed=5)
    assert not np.array_equal(traj.x, other.x)


def test_drive_stays_on_the_floor(building: Building, traj: Trajectory) -> None:
    ang = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    xs = traj.x[::10, None] + ROBOT_RADIUS_M * np.cos(ang)[None, :]
    ys = traj.y[::10, None] + ROBOT_RADIUS_M * np.sin(ang)[None, :]
    assert (building.kind_at(xs, ys) == FLOOR).all()


def test_drive_behaves_like_teleoperation(traj: Trajectory) -> None:
    v, w = traj.v, traj.w
    assert v.max() <= 0.7 + 1e-9 and v.min() >= -0.25
    assert (v > 0.3).mean() > 0.3  # cruising
    assert (v == 0).mean() > 0.1  # standing still
    assert ((v == 0) & (np.abs(w) > 0.3)).any()  # turning in place
    assert (v < -0.05).any()  # reversing away
    assert (np.abs(np.diff(v)) <= 1.0 / SIM_HZ + 1e-9).all()  # acceleration limits
    states = set(traj.states)
    assert {"cruise", "approach", "stop", "turn"} <= states


def test_odometry_starts_at_origin_and_drifts(traj: Trajectory) -> None:
    assert traj.odom_x[0] == pytest.approx(0.0, abs=0.01) and traj.odom_y[0] == pytest.approx(0.0, abs=0.01)
    x0, y0, yaw0 = traj.start
    c, s = math.cos(yaw0), math.sin(yaw0)
    mx = x0 + c * traj.odom_x - s * traj.odom_y
    my = y0 + s * traj.odom_x + c * traj.odom_y
    err = np.hypot(mx - traj.x, my - traj.y)
    travelled = float(np.sum(np.abs(traj.v)) / SIM_HZ)
    assert err[-1] > 0.005  # drift exists
    assert err.max() < 0.2 * travelled + 0.5  # but odometry stays odometry
    moving = np.abs(traj.v) > 0.2
    assert np.corrcoef(traj.v[moving], traj.odom_v[moving])[0, 1] > 0.9


def test_odometry_is_still_when_the_robot_is(traj: Trajectory) -> None:
    still = (traj.v == 0) & (traj.w == 0)
    assert still.any() and (traj.odom_v[still] == 0).all() and (traj.odom_w[still] == 0).all()


def test_message_times_rates_jitter_and_latency() -> None:
    mt = message_times(300.0, 1_700_000_000_000_000_000, seed=3)
    assert 20 <= mt.odom_hz <= 50
    assert abs(np.median(np.diff(mt.odom_t)) - 1 / mt.odom_hz) < 1e-3
    dt = np.diff(mt.camera_t)
    assert abs(np.median(dt) - 1 / 15) < 1e-3 and dt.std() > 1e-4  # 15 fps with jitter
    assert mt.camera_grid[-1] + 1 > mt.camera_t.size  # a few frames dropped
    lag = mt.camera_log_ns - mt.camera_stamp_ns
    assert (lag > 0).all() and 0.02 < np.median(lag) / 1e9 < 0.08  # log times a little after the stamps
    assert (np.diff(mt.camera_log_ns) > 0).all()
    assert (mt.odom_log_ns > mt.odom_stamp_ns).all()
    assert abs(np.median(np.diff(mt.cmd_t)) - 0.1) < 1e-6


def test_message_times_video_is_a_steady_grid() -> None:
    mt = message_times(30.0, 0, seed=3, video=True)
    assert mt.camera_grid.size == mt.camera_t.size
    assert np.allclose(np.diff(mt.camera_t), 1 / 15)
