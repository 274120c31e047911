"""Map-frame poses at ingest: every log format with /tf and /amcl_pose written by the simulator's writers, TUM
trajectories, the source order and choice, tf2-like interpolation (jumps held, gaps counted)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.ingest.poses import JUMP_M, correction_at, std_at
from tests.logfixtures import FixtureTruth, write_log
from tests.pipeline.ingest.conftest import frames_of, recordings_of, run_ingest

S = 1_000_000_000


def _correction(t: float) -> tuple[float, float, float]:
    """map -> odom: a slow drift, and a jump of 0.3 m at t = 1.0 s (a re-localisation)."""
    return 2.0 + 0.05 * t + (0.3 if t >= 1.0 else 0.0), -1.0, 0.2


def _log(path: Path, fmt: str, **kw: object) -> FixtureTruth:
    kw.setdefault("localisation", _correction)
    return write_log(path, fmt, n_frames=30, width=640, height=360, yaw_rate_profile=lambda t: 0.3, **kw)


def _expected(truth: FixtureTruth, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C(t) * odom(t) with C held across the jump and linear elsewhere (what the module promises)."""
    t_odom = truth.odom_stamp_ns.astype(float)
    ox, oy, oyaw = (np.interp(stamps, t_odom, v) for v in (truth.odom_x, truth.odom_y, truth.odom_yaw))
    cx, cy, cyaw, _why, _j = correction_at(truth.loc_stamp_ns, truth.loc_x, truth.loc_y, truth.loc_yaw,
                                           stamps.astype(np.int64), S)
    c, s = np.cos(cyaw), np.sin(cyaw)
    return cx + c * ox - s * oy, cy + s * ox + c * oy, cyaw + oyaw


@pytest.mark.parametrize("fmt,ext", [("rosbag1", ".bag"), ("rosbag2-sqlite3", ""), ("rosbag2-mcap", ""),
                                     ("mcap", ".mcap")])
def test_tf_gives_map_poses_in_every_log_format(tmp_path: Path, fmt: str, ext: str) -> None:
    truth = _log(tmp_path / "hall" / f"rec{ext}", fmt)
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview")
    assert res.exit_code == 0, res.output
    assert "poses tf" in res.stdout
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["pose_source"] == "tf" and rec["pose_topic"] == "/tf map->odom"
    assert rec["pose_jumps"] == 1 and rec["pose_frames_missing"] == 0
    rows = frames_of(tmp_path / "ds")
    stamps = np.array([r["stamp_ns"] for r in rows], float)
    ex, ey, eyaw = _expected(truth, stamps)
    got = np.array([[r["map_x_m"], r["map_y_m"], r["map_yaw_rad"]] for r in rows])
    assert np.allclose(got[:, 0], ex, atol=2e-3) and np.allclose(got[:, 1], ey, atol=2e-3)
    assert np.allclose(np.angle(np.exp(1j * (got[:, 2] - eyaw))), 0, atol=2e-3)
    odom = np.array([r["x_m"] for r in rows])  # the odometry pose stays
    assert np.allclose(odom, np.interp(stamps, truth.odom_stamp_ns.astype(float), truth.odom_x), atol=2e-3)


def test_the_jump_is_not_smoothed_and_amcl_gives_the_same_poses(tmp_path: Path) -> None:
    truth = _log(tmp_path / "hall" / "rec.bag", "rosbag1")
    assert run_ingest(truth.path, "--dataset", tmp_path / "tf", "--no-preview").exit_code == 0
    res = run_ingest(truth.path, "--dataset", tmp_path / "amcl", "--no-preview", "--pose-source", "amcl")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "amcl")
    assert rec["pose_source"] == "amcl" and rec["pose_topic"] == "/amcl_pose"
    tf_rows, amcl_rows = frames_of(tmp_path / "tf"), frames_of(tmp_path / "amcl")
    a = np.array([[r["map_x_m"], r["map_y_m"]] for r in tf_rows])
    b = np.array([[r["map_x_m"], r["map_y_m"]] for r in amcl_rows])
    assert np.allclose(a, b, atol=3e-3)
    # no frame between the last update before the jump and the jump's update gets a blended correction
    t = np.array([(r["stamp_ns"] - truth.frame_stamp_ns[0]) / S for r in tf_rows])
    stamps = np.array([r["stamp_ns"] for r in tf_rows], float)
    ox = np.interp(stamps, truth.odom_stamp_ns.astype(float), truth.odom_x)
    oy = np.interp(stamps, truth.odom_stamp_ns.astype(float), truth.odom_y)
    corr_x = a[:, 0] - (math.cos(0.2) * ox - math.sin(0.2) * oy)
    # updates every 0.2 s from -0.5 s: the one at 1.1 s jumped; the frame at 1.0 s keeps the correction of 0.9 s
    near = (t > 0.9) & (t < 1.1)
    assert near.any() and np.allclose(corr_x[near], 2.0 + 0.05 * 0.9, atol=3e-3)  # held, not blended
    after = t >= 1.1
    assert np.all(corr_x[after] > 2.0 + 0.3 - 0.01)


def test_odometry_only_log_says_so_and_keeps_todays_columns(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "hall" / "rec.mcap", "mcap", n_frames=20, width=640, height=360)
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview")
    assert res.exit_code == 0, res.output
    assert "poses odometry (no localisation: odometry frame)" in res.stdout
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["pose_source"] == "odometry" and rec["pose_topic"] is None and rec["pose_jumps"] == 0
    rows = frames_of(tmp_path / "ds")
    assert all(math.isnan(r["map_x_m"]) for r in rows) and all(math.isfinite(r["x_m"]) for r in rows)
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds2", "--no-preview", "--pose-source", "tf")
    assert res.exit_code == 1 and "no map -> odom transform" in res.output


def test_pose_source_odometry_ignores_the_localisation(tmp_path: Path) -> None:
    truth = _log(tmp_path / "hall" / "rec.mcap", "mcap")
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview", "--pose-source", "odometry")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["pose_source"] == "odometry"
    # switching the pose source later only relabels: no image is decoded again
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview")
    assert res.exit_code == 0 and "relabelled" in res.stdout and "poses tf" in res.stdout


def test_a_localisation_gap_is_counted_and_said(tmp_path: Path) -> None:
    truth = _log(tmp_path / "hall" / "rec.bag", "rosbag1", loc_skip=(0.3, 1.7), loc_topics=("tf",))
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    rows = frames_of(tmp_path / "ds")
    t = np.array([(r["stamp_ns"] - truth.frame_stamp_ns[0]) / S for r in rows])
    missing = np.array([math.isnan(r["map_x_m"]) for r in rows])
    last_before = truth.loc_stamp_ns[truth.loc_stamp_ns < truth.frame_stamp_ns[0] + 0.3 * S].max()
    held_until = (last_before - truth.frame_stamp_ns[0]) / S + 1.0
    assert np.array_equal(missing, (t > held_until) & (t < 1.7)) and missing.any()
    assert rec["pose_frames_missing"] == int(missing.sum())
    assert f"{int(missing.sum())} of {len(rows)} frames have no map-frame pose" in res.output


def test_a_tum_trajectory_of_the_true_poses_gives_them_back(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "hall" / "rec.bag", "rosbag1", n_frames=30, width=640, height=360,
                      yaw_rate_profile=lambda t: 0.3)
    tum = tmp_path / "true.tum"
    stamps = truth.frame_stamp_ns
    true = [(5.0 + 0.4 * i, 1.0 - 0.01 * i, 0.1 * i) for i in range(len(stamps))]
    tum.write_text("# t x y z qx qy qz qw\n" + "".join(
        f"{s // S}.{s % S:09d} {x!r} {y!r} 0 0 0 {math.sin(a / 2)!r} {math.cos(a / 2)!r}\n"
        for s, (x, y, a) in zip(stamps, true, strict=True)))
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview", "--trajectory", tum)
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["pose_source"] == "trajectory" and rec["pose_topic"] == "true.tum"
    by_stamp = dict(zip((int(s) for s in stamps), true, strict=True))
    for r in frames_of(tmp_path / "ds"):
        x, y, a = by_stamp[r["stamp_ns"]]
        assert abs(r["map_x_m"] - x) < 1e-6 and abs(r["map_y_m"] - y) < 1e-6
        assert abs(math.remainder(r["map_yaw_rad"] - a, 2 * math.pi)) < 1e-6
    bad = tmp_path / "bad.tum"
    bad.write_text("1.0 2.0 3.0\n")
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds3", "--no-preview", "--trajectory", bad)
    assert res.exit_code == 1 and "line 1 is not `t x y z qx qy qz qw`" in res.output
    res = run_ingest(truth.path, tmp_path / "hall", "--dataset", tmp_path / "ds4", "--trajectory", tum)
    assert res.exit_code == 2


def test_a_video_finds_its_tum_sidecar(tmp_path: Path) -> None:
    truth = _log(tmp_path / "hall" / "walk.mp4", "video")
    assert (tmp_path / "hall" / "walk.localisation.tum").exists()
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview", "--camera", "plain")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["pose_source"] == "trajectory" and rec["pose_topic"] == "walk.localisation.tum"
    rows = frames_of(tmp_path / "ds")
    ok = [r for r in rows if math.isfinite(r["map_x_m"])]
    assert len(ok) >= len(rows) - 1  # the first frame may precede the first pose


def test_correction_at_interpolates_holds_jumps_and_refuses_gaps() -> None:
    t = np.array([0, 1, 2, 5], np.int64) * S
    x = np.array([0.0, 0.02, 0.02 + 2 * JUMP_M, 0.3])
    y = np.zeros(4)
    yaw = np.zeros(4)
    q = np.array([-1, 0, 0.5, 1.5, 2.0, 2.9, 3.5, 5.0, 5.5, 6.5]) * S
    cx, _cy, _cyaw, why, jumps = correction_at(t, x, y, yaw, q.astype(np.int64), S)
    assert jumps == 1 and why.tolist() == [1, 0, 0, 0, 0, 0, 2, 0, 0, 2]
    assert cx[1] == 0.0 and abs(cx[2] - 0.01) < 1e-12  # linear between close updates
    assert cx[3] == 0.02  # held across the jump until the update that jumped
    assert cx[4] == x[2] and cx[5] == x[2]  # a gap of 3 s: held up to 1 s, then unknown
    assert math.isnan(cx[6]) and cx[7] == 0.3 and cx[8] == 0.3 and math.isnan(cx[9])


def _std(t: float) -> float:
    """The localiser's reported std: unsure (0.3 m) for 0.6 s after the jump at 1.0 s, else 0.03 m."""
    return 0.3 if 1.0 <= t < 1.6 else 0.03


@pytest.mark.parametrize("fmt,ext", [("rosbag1", ".bag"), ("mcap", ".mcap")])
def test_the_amcl_covariance_gives_each_frame_a_std_and_unsure_frames_are_counted(tmp_path: Path, fmt: str,
                                                                                  ext: str) -> None:
    truth = _log(tmp_path / "hall" / f"rec{ext}", fmt, loc_std=_std)
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["pose_source"] == "tf"  # the poses from /tf, how sure they are from /amcl_pose beside it
    rows = frames_of(tmp_path / "ds")
    stamps = np.array([r["stamp_ns"] for r in rows], np.int64)
    loc_t = (truth.loc_stamp_ns - truth.frame_stamp_ns[0]) / S
    reported = np.array([_std(float(t)) for t in loc_t])
    expected = std_at(truth.loc_stamp_ns, reported, stamps, S)
    got = np.array([r["map_std_m"] for r in rows])
    assert np.allclose(got, expected, atol=1e-6)
    t = (stamps - truth.frame_stamp_ns[0]) / S
    unsure = got > 0.10
    # a frame is as unsure as the less sure of the two updates around it
    first, last = loc_t[reported > 0.1].min(), loc_t[reported > 0.1].max()
    prev, nxt = loc_t[loc_t < first].max(), loc_t[loc_t > last].min()
    assert np.array_equal(unsure, (t > prev) & (t < nxt)) and unsure.any()
    assert f"{int(unsure.sum())} of {len(rows)} frames were localised with a position std over 0.1 m" in res.output


def test_a_tf_only_log_has_no_std(tmp_path: Path) -> None:
    truth = _log(tmp_path / "hall" / "rec.bag", "rosbag1", loc_topics=("tf",))
    assert run_ingest(truth.path, "--dataset", tmp_path / "ds", "--no-preview").exit_code == 0
    assert all(math.isnan(r["map_std_m"]) and math.isfinite(r["map_x_m"]) for r in frames_of(tmp_path / "ds"))
