"""Speed and pose at frame times: twist, pose differences, cmd_vel, gaps, non-finite values, the twist's frame,
the back lens; unit tests on arrays and end to end on logs written by the fixtures."""

from __future__ import annotations

import csv
import dataclasses
import math
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.ingest.speed import build_track, is_world_frame, motion_at
from pipeline.ingest.timebase import TimeBase, motion_times
from pipeline.readers.base import CSV_ODOMETRY_TYPE, MotionSeries
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import frames_of, recordings_of, run_ingest

S = 1_000_000_000
ODOM = "nav_msgs/msg/Odometry"


def _series(t_s: np.ndarray, vx: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
            msgtype: str = ODOM) -> MotionSeries:
    t = (t_s * S).round().astype(np.int64)
    return MotionSeries("/odom", msgtype, t, t.copy(), vx.astype(float), x.astype(float), y.astype(float),
                        yaw.astype(float))


def _track(series: MotionSeries, **kw: object):  # type: ignore[no-untyped-def]
    mc = motion_times(series.log_time_ns, series.header_stamp_ns, TimeBase("log", 0))
    return build_track(series, mc.t_ns, mc.order, **kw)  # type: ignore[arg-type]


def test_speed_twist_is_interpolated_linearly() -> None:
    t = np.arange(0, 10, 0.1)
    track = _track(_series(t, t * 0.1, t, 0 * t, 0 * t))
    assert track.source == "odometry_twist"
    fm = motion_at(track, np.array([2.05 * S, 5.0 * S]).astype(np.int64))
    np.testing.assert_allclose(fm.speed, [0.205, 0.5], atol=1e-9)
    np.testing.assert_allclose(fm.x, [2.05, 5.0], atol=1e-9)


def test_speed_from_pose_projected_on_heading_is_signed() -> None:
    t = np.arange(0, 10, 0.05)
    yaw = np.full(t.size, np.pi / 2)  # facing +y
    forward = _track(_series(t, 0 * t, 0 * t, 0.4 * t, yaw))
    backward = _track(_series(t, 0 * t, 0 * t, -0.4 * t, yaw))
    q = (np.array([3.0, 6.0]) * S).astype(np.int64)
    assert forward.source == "odometry_pose"
    np.testing.assert_allclose(motion_at(forward, q).speed, [0.4, 0.4], atol=1e-6)
    np.testing.assert_allclose(motion_at(backward, q).speed, [-0.4, -0.4], atol=1e-6)


def test_speed_odometry_gap_gives_nan_speed_and_pose() -> None:
    t = np.concatenate([np.arange(0, 5, 0.1), np.arange(6, 10, 0.1)])  # 1.1 s gap
    track = _track(_series(t, 0 * t + 0.5, t, 0 * t, 0 * t), max_gap_s=0.5)
    fm = motion_at(track, (np.array([4.0, 5.5, 7.0, 11.0, -1.0]) * S).astype(np.int64))
    assert np.isfinite(fm.speed[0]) and np.isfinite(fm.speed[2])
    assert np.isnan(fm.speed[1]) and np.isnan(fm.x[1]) and np.isnan(fm.yaw[1])
    assert np.isnan(fm.speed[3]) and np.isnan(fm.speed[4])  # outside the motion's span


def test_speed_cmd_vel_and_csv_sources() -> None:
    t = np.arange(0, 3, 0.1)
    nan = np.full(t.size, np.nan)
    cmd = _track(_series(t, 0 * t + 0.7, nan, nan, nan, msgtype="geometry_msgs/msg/Twist"))
    assert cmd.source == "cmd_vel"
    fm = motion_at(cmd, np.array([S]))
    assert fm.speed[0] == 0.7 and np.isnan(fm.x[0])
    csv = _track(_series(t, 0 * t + 0.2, nan, nan, nan, msgtype=CSV_ODOMETRY_TYPE), csv=True)
    assert csv.source == "csv"


def test_speed_yaw_interpolates_across_the_wrap() -> None:
    t = np.array([0.0, 0.4])
    track = _track(_series(t, np.array([0.5, 0.5]), t, 0 * t, np.array([3.1, -3.1])))
    yaw = motion_at(track, np.array([S // 5])).yaw[0]
    assert abs(abs(yaw) - np.pi) < 0.01


def test_motion_times_on_header_clock_sorts_and_counts_out_of_order() -> None:
    log = np.array([10, 20, 30, 40], np.int64) * S // 10 + 5 * S
    hdr = np.array([10, 30, 20, 40], np.int64) * S // 10 + 5 * S - 3_000_000
    mc = motion_times(log, hdr, TimeBase("header", 3_000_000))
    assert mc.source == "header" and mc.out_of_order == 1
    assert mc.order.tolist() == [0, 2, 1, 3]
    # no usable headers (cmd_vel): log time shifted onto the camera's header clock
    mc2 = motion_times(log, np.zeros(4, np.int64), TimeBase("header", 3_000_000))
    assert mc2.source == "log-shifted" and (mc2.t_ns == log - 3_000_000).all()
    # headers from another clock (5 s off the camera's offset): log time shifted instead
    mc3 = motion_times(log, log - 5 * S, TimeBase("header", 3_000_000))
    assert mc3.source == "log-shifted"


# --- non-finite values, pose without yaw, the twist's frame, the back lens ----------------------------------


def test_speed_non_finite_values_are_dropped_per_field_with_counts() -> None:
    t = np.arange(0, 12, 1 / 30)
    n = t.size
    vx = np.full(n, 0.6)
    vx[::3] = np.nan  # every third twist
    vx[7] = np.inf
    x, y, yaw = 0.6 * t, 0 * t, 0 * t
    x[10], y[20] = np.nan, -np.inf
    yaw[30:33] = np.nan
    track = _track(_series(t, vx, x, y, yaw))
    q = (np.arange(0.5, 11.5, 1 / 3) * S).astype(np.int64)
    fm = motion_at(track, q)
    assert track.source == "odometry_twist"
    np.testing.assert_allclose(fm.speed, 0.6)  # nothing blanked around a dropped sample
    np.testing.assert_allclose(fm.x, 0.6 * q / S, atol=1e-9)
    assert np.isfinite(fm.y).all() and np.isfinite(fm.yaw).all()
    assert track.warnings[0].startswith(f"{n // 3 + 1} of {n} vx values of /odom were NaN/inf ({n // 3} NaN, 1 inf) "
                                        "and were dropped before interpolation")
    assert track.warnings[1].startswith(f"2 of {n} x/y values of /odom were NaN/inf (1 NaN, 1 inf)")
    assert track.warnings[2].startswith(f"3 of {n} yaw values of /odom were NaN/inf (3 NaN, 0 inf)")


def test_speed_inf_never_reaches_the_frames_or_raises_numpy_warnings() -> None:
    t = np.arange(0, 5, 0.05)
    vx = np.full(t.size, 0.5)
    vx[[3, 40, 41]] = [np.inf, -np.inf, np.inf]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning fails the test
        fm = motion_at(_track(_series(t, vx, t, 0 * t, 0 * t)), (np.arange(0.1, 4.9, 0.1) * S).astype(np.int64))
    assert np.isfinite(fm.speed).all()


def test_speed_field_gap_is_measured_on_its_own_finite_samples() -> None:
    t = np.arange(0, 10, 0.1)
    vx = np.full(t.size, 0.5)
    vx[40:50] = np.nan  # 1.1 s without a finite twist: longer than the max gap, so unknown there only
    fm = motion_at(_track(_series(t, vx, t * 0.5, 0 * t, 0 * t), max_gap_s=0.5),
                   (np.array([3.5, 4.5, 5.5]) * S).astype(np.int64))
    assert fm.speed[0] == 0.5 and np.isnan(fm.speed[1]) and fm.speed[2] == 0.5
    assert np.isfinite(fm.x).all()  # the pose has no gap


def test_speed_without_all_finite_values_counts_nothing_absent() -> None:
    t = np.arange(0, 3, 0.1)
    nan = np.full(t.size, np.nan)
    cmd = _track(_series(t, 0 * t + 0.7, nan, nan, nan, msgtype="geometry_msgs/msg/Twist"))
    assert cmd.warnings == ()  # cmd_vel has no pose: absent, not dropped


def test_speed_pose_without_yaw_takes_the_heading_from_the_direction_of_travel() -> None:
    t = np.arange(0, 10, 0.05)
    heading = 0.3 * t  # turning left at 0.3 rad/s, 0.4 m/s
    x = np.cumsum(0.4 * np.cos(heading) * 0.05)
    y = np.cumsum(0.4 * np.sin(heading) * 0.05)
    nan = np.full(t.size, np.nan)
    track = _track(_series(t, nan, x, y, nan, msgtype=CSV_ODOMETRY_TYPE), csv=True)
    fm = motion_at(track, (np.arange(1.0, 9.0, 0.5) * S).astype(np.int64))
    assert track.source == "csv"
    np.testing.assert_allclose(fm.speed, 0.4, atol=0.01)
    assert any("has x/y but no yaw: the heading is taken from the direction of travel, so the robot is assumed to "
               "drive forward" in w for w in track.warnings)


def test_speed_world_frame_twist_and_sign_disagreement_use_pose_differences() -> None:
    t = np.arange(0, 10, 0.05)
    yaw = np.full(t.size, np.pi)  # facing -x, driving forward at 0.5 m/s
    x = -0.5 * t
    world = _series(t, -0.5 + 0 * t, x, 0 * t, yaw)  # the twist in the odom frame: -0.5 along x
    q = (np.array([2.0, 5.0]) * S).astype(np.int64)
    for child, expect in (("odom", "expressed in the 'odom' frame"), ("base_link", "disagrees in sign")):
        series = MotionSeries(world.topic, world.msgtype, world.log_time_ns, world.header_stamp_ns, world.vx,
                              world.x, world.y, world.yaw, frame_id="odom", child_frame_id=child)
        track = _track(series)
        assert track.source == "odometry_pose"
        np.testing.assert_allclose(motion_at(track, q).speed, [0.5, 0.5], atol=1e-6)
        assert any(expect in w and "(odometry_pose)" in w for w in track.warnings), track.warnings
    body = _track(MotionSeries(world.topic, world.msgtype, world.log_time_ns, world.header_stamp_ns,
                               0.5 + 0 * t, world.x, world.y, world.yaw, child_frame_id="base_link"))
    assert body.source == "odometry_twist" and body.warnings == ()


def test_is_world_frame() -> None:
    for name in ("odom", "/map", "world", "robot1/odom", "odom_combined", "ODOM", "earth", "utm"):
        assert is_world_frame(name), name
    for name in ("", "base_link", "base_footprint", "b", "robot1/base_link", "odometry_sensor", "camera"):
        assert not is_world_frame(name), name


def test_speed_reverse_negates_the_forward_speed_only() -> None:
    t = np.arange(0, 5, 0.1)
    series = _series(t, 0.5 + 0 * t, 0.5 * t, 0 * t, 0 * t)
    fwd, back = _track(series), _track(series, reverse=True)
    q = (np.array([1.0, 2.0]) * S).astype(np.int64)
    np.testing.assert_allclose(motion_at(back, q).speed, -motion_at(fwd, q).speed)
    np.testing.assert_allclose(motion_at(back, q).x, motion_at(fwd, q).x)


# --- the same, end to end on logs written by the fixtures ---------------------------------------------------


def _speeds(dataset: Path) -> np.ndarray:
    return np.array([r["speed_mps"] for r in frames_of(dataset)])


def _rewrite_csv(path: Path, header: list[str], row: Callable[[dict[str, str]], list[str]]) -> None:
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(row(r) for r in rows)


def test_ingest_every_third_vx_nan_keeps_every_frame(tmp_path: Path) -> None:
    # before: 24 of the 37 frames lost their speed (a NaN at either end of the interval blanked it)
    truth = write_log(tmp_path / "hall" / "nan.bag", "rosbag1", n_frames=180, width=320, height=240,
                      speed_profile=lambda t: 0.6,
                      odom_edit=lambda k, s: dataclasses.replace(s, vx=math.nan) if k % 3 == 0 else s)
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    speeds = _speeds(tmp_path / "ds")
    assert speeds.size == 37 and np.isfinite(speeds).all()
    np.testing.assert_allclose(speeds, 0.6)
    n = truth.odom_vx.size
    assert f"{len(range(0, n, 3))} of {n} vx values of /odom were NaN/inf" in res.stderr


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_ingest_csv_with_nan_and_inf_in_every_field(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "hall" / "run.mp4", "video", n_frames=45, width=320, height=240,
                      speed_profile=lambda t: 0.5)
    side = tmp_path / "hall" / "run.odometry.csv"
    bad = iter(["nan", "inf", "-inf", ""] * 1000)

    def row(r: dict[str, str]) -> list[str]:
        k = int(float(r["time"]) * 30 + 0.5) % 7
        return [r["time"]] + [next(bad) if k == j else r[c] for j, c in enumerate(("vx", "x", "y", "yaw"), 1)]

    _rewrite_csv(side, ["time", "vx", "x", "y", "yaw"], row)
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    speeds = _speeds(tmp_path / "ds")
    assert np.isfinite(speeds).all() and np.allclose(speeds, 0.5)
    rows = frames_of(tmp_path / "ds")
    assert all(np.isfinite([r["x_m"], r["y_m"], r["yaw_rad"]]).all() for r in rows)
    for field in ("vx", "x/y", "yaw"):
        assert f"{field} values of run.odometry.csv were NaN/inf" in res.stderr


def test_ingest_csv_pose_without_yaw_and_integer_milliseconds(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "hall" / "walk.mp4", "video", n_frames=90, width=320, height=240,
                      speed_profile=lambda t: 0.5, yaw_rate_profile=lambda t: 0.2)
    side = tmp_path / "hall" / "walk.odometry.csv"
    t0 = float(side.read_text().splitlines()[1].split(",")[0])
    _rewrite_csv(side, ["t", "x", "y"],
                 lambda r: [str(round((float(r["time"]) - t0) * 1000)), r["x"], r["y"]])
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    speeds = _speeds(tmp_path / "ds")
    assert 17 <= speeds.size <= 19 and np.isfinite(speeds[1:-1]).all()  # 6 s at 3 fps, not 6,000 s
    np.testing.assert_allclose(speeds[1:-1], 0.5, atol=0.02)
    assert "odometry CSV time unit: ms (inferred from the median step 33 ms, 30.3 Hz)" in res.stderr
    assert "has x/y but no yaw: the heading is taken from the direction of travel" in res.stderr
    assert "check the clocks" not in res.stderr
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["auto_positive"] > 0


def test_ingest_twist_in_the_odom_frame_uses_pose_differences(tmp_path: Path) -> None:
    # a twist written in the odom frame: its x is 0.5 cos(yaw), negative once the robot has turned past 90 degrees
    truth = write_log(tmp_path / "hall" / "world.mcap", "mcap", n_frames=120, width=320, height=240,
                      speed_profile=lambda t: 0.5, yaw_rate_profile=lambda t: 0.4, odom_child_frame="odom",
                      odom_edit=lambda k, s: dataclasses.replace(s, vx=s.vx * math.cos(s.yaw)))
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = frames_of(tmp_path / "ds")
    assert {r["speed_source"] for r in rows[1:-1]} == {"odometry_pose"}
    np.testing.assert_allclose(_speeds(tmp_path / "ds")[1:-1], 0.5, atol=0.02)
    assert "the twist of /odom is expressed in the 'odom' frame (child_frame_id), not the robot's" in res.stderr


def test_ingest_twist_of_the_wrong_sign_uses_pose_differences(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "hall" / "flip.bag", "rosbag1", n_frames=120, width=320, height=240,
                      speed_profile=lambda t: 0.5, odom_edit=lambda k, s: dataclasses.replace(s, vx=-s.vx))
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(_speeds(tmp_path / "ds")[1:-1], 0.5, atol=0.02)
    assert "the twist of /odom disagrees in sign with the pose differences" in res.stderr
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["auto_positive"] > 0


def test_ingest_back_lens_takes_the_negated_forward_speed(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "lab" / "theta.bag", "rosbag1", n_frames=45, speed_profile=lambda t: 0.6)
    positives = {}
    for lens in ("front", "back"):
        res = run_ingest(truth.path, "--dataset", tmp_path / lens, "--camera", "theta-s-1280", "--lens", lens)
        assert res.exit_code == 0, res.output
        (rec,) = recordings_of(tmp_path / lens)
        positives[lens] = rec["auto_positive"]
    np.testing.assert_allclose(_speeds(tmp_path / "back"), -_speeds(tmp_path / "front"))
    np.testing.assert_allclose(_speeds(tmp_path / "front"), 0.6)
    assert positives["front"] > 0 and positives["back"] == 0  # driving forward, the back lens sees it reversing
