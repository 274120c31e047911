"""`gonogo-data ingest` end to end on real logs written in tmp_path (every input kind, clocks, speed sources)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simulator.writers import CameraSample, LogWriter, OdomSample
from tests.logfixtures import T0_NS, FixtureTruth, fixture_frame, frame_level, write_log
from tests.pipeline.ingest.conftest import frames_of, image_of, recordings_of, run_ingest
from tests.pipeline.ingest.test_crop import _assert_upright, theta_frame, upright_pattern

S = 1_000_000_000


def expected_choice(truth: FixtureTruth, fps: float = 3.0) -> dict[int, int]:
    """Sample -> position (among the written frames) of the frame the sampling contract picks.

    The camera's own index of each written frame is its place on the fixture's grid (drops leave holes). With
    ``r = camera fps / fps`` below 1.5 every index is a sample; otherwise sample ``k`` is the written index
    nearest to ``k r`` within half a sample period (data/README.md, "Sampling").
    """
    dropped = set(truth.dropped)
    grid = [i for i in range(truth.n_frames + len(dropped)) if i not in dropped]
    r = truth.fps / fps
    if r < 1.5:
        return {i - grid[0]: pos for pos, i in enumerate(grid)}
    out: dict[int, int] = {}
    best: dict[int, float] = {}
    for pos, i in enumerate(grid):
        k = int(np.floor(i / r + 0.5))
        d = abs(i / r - k)
        if k not in out or d < best[k]:
            out[k], best[k] = pos, d
    return out


def check_recording(dataset: Path, truth, *, time_base: str = "header", speed_source: str = "odometry_twist",
                    levels: bool = True) -> list[dict]:  # type: ignore[no-untyped-def]
    """The common checks: the sampled frames, their stamps, speeds, twins and images match the log's truth."""
    rows = frames_of(dataset)
    twins = frames_of(dataset, flipped=True)
    (rec,) = recordings_of(dataset)
    stamps = truth.frame_stamp_ns if time_base != "log" else truth.frame_log_ns
    choice = expected_choice(truth)
    assert [r["sample_index"] for r in rows] == sorted(choice)
    assert [r["stamp_ns"] for r in rows] == [int(stamps[choice[k]]) for k in sorted(choice)]
    assert rec["time_base"] == time_base and rec["frames"] == len(rows) == len(twins)
    assert rec["camera_messages"] == truth.n_frames
    for r, t in zip(rows, twins, strict=True):
        assert t["frame_id"] == r["frame_id"] + ":flip" and t["image_path"] == r["image_path"]
        rid, id_stamp, lens = r["frame_id"].split(":")
        assert rid == r["recording_id"] and lens == r["lens"]
        if truth.fmt == "video":  # a video frame's id holds its own presentation time, not the odometry clock
            assert abs(int(id_stamp) - (r["stamp_ns"] - int(stamps[0]))) < 1_000_000
        else:
            assert int(id_stamp) == r["stamp_ns"]
        i = choice[r["sample_index"]]
        assert r["speed_source"] == speed_source
        assert abs(r["speed_mps"] - truth.frame_speed[i]) < 0.02
    if levels:
        for r in rows[:: max(1, len(rows) // 4)]:
            img = image_of(dataset, r)
            assert img.shape == (128, 128, 3)
            assert abs(img.mean() - truth.frame_levels[choice[r["sample_index"]]]) < 6
    return rows


FORMATS = [
    ("rosbag1", "run.bag", {"compression": "bz2"}),
    ("rosbag1", "run.bag", {"compression": "lz4"}),
    ("rosbag2-sqlite3", "run", {}),
    ("rosbag2-sqlite3", "run", {"compression": "zstd-file"}),
    ("rosbag2-mcap", "run", {"compression": "zstd"}),
    ("rosbag2-mcap", "run", {"compression": "zstd-storage"}),
    ("mcap", "run.mcap", {"mcap_profile": "ros2", "compression": "zstd"}),
    ("mcap", "run.mcap", {"mcap_profile": "ros1", "compression": "lz4"}),
]


@pytest.mark.parametrize(("fmt", "name", "kwargs"), FORMATS, ids=lambda v: str(v) if not isinstance(v, dict) else
                         "-".join(map(str, v.values())) or "plain")
def test_ingest_every_log_format(tmp_path: Path, fmt: str, name: str, kwargs: dict[str, str]) -> None:
    truth = write_log(tmp_path / "alpha" / name, fmt, n_frames=40, width=320, height=240, **kwargs)  # type: ignore[arg-type]
    res = run_ingest(tmp_path / "alpha" / name, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    assert "ingested: 9 frames" in res.stdout and "building alpha" in res.stdout
    check_recording(tmp_path / "ds", truth)
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["format"].startswith(fmt.split("-")[0]) and rec["building"] == "alpha"
    assert abs(rec["header_log_offset_s"] - 0.03) < 1e-6


def test_ingest_bare_db3_and_searched_folder(tmp_path: Path) -> None:
    write_log(tmp_path / "logs" / "beta" / "bag2", "rosbag2-sqlite3", n_frames=20, width=320, height=240)
    write_log(tmp_path / "logs" / "gamma" / "one.bag", "rosbag1", n_frames=20, width=320, height=240)
    (tmp_path / "logs" / "gamma" / "notes.txt").write_text("not a log")
    res = run_ingest(tmp_path / "logs", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    assert sorted(r["building"] for r in recordings_of(tmp_path / "ds")) == ["beta", "gamma"]
    db3 = next((tmp_path / "logs" / "beta" / "bag2").glob("*.db3"))
    res = run_ingest(db3, "--dataset", tmp_path / "ds2", "--building", "delta")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds2")
    assert rec["building"] == "delta" and rec["format"] == "rosbag2-sqlite3"
    res = run_ingest(db3, "--dataset", tmp_path / "ds3")  # a file inside a bag folder: the folder's parent
    assert res.exit_code == 0 and recordings_of(tmp_path / "ds3")[0]["building"] == "beta", res.output


@pytest.mark.parametrize("image", ["png", "raw", "rgb8", "mono8", "yuv422", "bayer_rggb8"])
def test_ingest_image_encodings(tmp_path: Path, image: str) -> None:
    truth = write_log(tmp_path / "b" / "enc.bag", "rosbag1", n_frames=16, width=320, height=240, image=image)
    res = run_ingest(tmp_path / "b" / "enc.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    # yuv422 grey levels go through a video-range conversion in the fixture writer; only its geometry is checked
    check_recording(tmp_path / "ds", truth, levels=image != "yuv422")


@pytest.mark.parametrize(("name", "kwargs"), [("run.mp4", {}), ("run.avi", {"video_odometry": "bag"})])
def test_ingest_video_with_sidecar_odometry(tmp_path: Path, name: str, kwargs: dict[str, str]) -> None:
    (tmp_path / "hall").mkdir()
    truth = write_log(tmp_path / "hall" / name, "video", n_frames=30, width=320, height=240, **kwargs)  # type: ignore[arg-type]
    res = run_ingest(tmp_path / "hall" / name, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    source = "csv" if name.endswith(".mp4") else "odometry_twist"
    check_recording(tmp_path / "ds", truth, time_base="video", speed_source=source, levels=name.endswith(".avi"))
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["format"] == "video" and np.isnan(rec["header_log_offset_s"])


def test_ingest_video_with_explicit_odometry_and_time_offset(tmp_path: Path) -> None:
    (tmp_path / "hall").mkdir()
    truth = write_log(tmp_path / "hall" / "clip.mp4", "video", n_frames=30, width=320, height=240)
    odo = tmp_path / "elsewhere.csv"
    (tmp_path / "hall" / "clip.odometry.csv").rename(odo)
    res = run_ingest(tmp_path / "hall" / "clip.mp4", "--dataset", tmp_path / "ds", "--odometry", odo,
                     "--time-offset", "0.5")
    assert res.exit_code == 0, res.output
    rows = frames_of(tmp_path / "ds")
    first_odom = int(np.loadtxt(odo, delimiter=",", skiprows=1, usecols=0, ndmin=1)[0] * S)
    assert abs(rows[0]["stamp_ns"] - (first_odom + S // 2)) < 1_000_000
    assert len(rows) == len(expected_choice(truth))


@pytest.mark.parametrize("width", [1280, 1920])
def test_ingest_theta_s_front_lens_lands_upright(tmp_path: Path, width: int) -> None:
    pattern = upright_pattern(400)

    def frame(i: int, w: int, h: int) -> np.ndarray:
        return np.ascontiguousarray(theta_frame(w, {"front": pattern, "back": pattern})[..., ::-1])

    write_log(tmp_path / "lab" / "theta.bag", "rosbag1", n_frames=8, width=width, height=width * 9 // 16,
              frame_fn=frame)
    res = run_ingest(tmp_path / "lab" / "theta.bag", "--dataset", tmp_path / "ds")  # --camera auto
    assert res.exit_code == 0, res.output
    assert f"camera theta-s-{width}" in res.stdout
    rows = frames_of(tmp_path / "ds")
    assert {r["lens"] for r in rows} == {"front"} and len(rows) == 2
    _assert_upright(image_of(tmp_path / "ds", rows[0]))
    res = run_ingest(tmp_path / "lab" / "theta.bag", "--dataset", tmp_path / "ds_back", "--camera",
                     f"theta-s-{width}", "--lens", "back")
    assert res.exit_code == 0, res.output
    back = frames_of(tmp_path / "ds_back")
    assert back[0]["lens"] == "back" and back[0]["frame_id"].endswith(":back")
    _assert_upright(image_of(tmp_path / "ds_back", back[0]))


def test_ingest_sampling_under_jitter_and_dropped_frames(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "b" / "jit.bag", "rosbag1", n_frames=120, width=160, height=120, jitter_s=0.02,
                      drop=tuple(range(30, 52)))
    res = run_ingest(tmp_path / "b" / "jit.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = check_recording(tmp_path / "ds", truth, levels=False)
    slots = [r["sample_index"] for r in rows]
    missing = sorted(set(range(slots[-1] + 1)) - set(slots))
    assert missing == [7, 8, 9]  # 2.0 s .. 3.47 s were dropped: those grid instants are sampling gaps
    positives = {r["sample_index"] for r in rows if r["auto_label"] == "positive"}
    assert not positives & set(range(7 - 3, 9 + 6))  # no window reaches across the gap


def test_ingest_signed_speed_reversing_is_never_positive(tmp_path: Path) -> None:
    def profile(t: float) -> float:
        return 0.6 if t < 4 else (0.0 if t < 6 else -0.6)

    truth = write_log(tmp_path / "b" / "rev.bag", "rosbag1", n_frames=150, width=160, height=120,
                      speed_profile=profile)
    res = run_ingest(tmp_path / "b" / "rev.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = check_recording(tmp_path / "ds", truth, levels=False)
    for r in rows:
        t = (r["stamp_ns"] - T0_NS) / S
        if r["auto_label"] == "positive":
            assert t < 4 - 3 / 3
        if t > 6.1:
            assert r["speed_mps"] < -0.5 and r["auto_label"] == "unlabeled"
    assert [r["sample_index"] for r in rows if r["auto_label"] == "positive"] == list(range(5, 9))


def _write_custom(path: Path, *, seconds: float = 6.0, gap: tuple[float, float] | None = None,
                  twist: bool = True, fps: float = 15.0) -> None:
    """A log whose odometry has a gap, or an empty twist (speed only from the pose)."""
    events: list[tuple[int, int, object]] = []
    for i in range(int(seconds * fps)):
        stamp = T0_NS + round(i * S / fps)
        events.append((stamp + 10_000_000, 0, CameraSample(stamp + 10_000_000, stamp, fixture_frame(i, 160, 120))))
    for k in range(int(seconds * 30) + 30):
        t = -0.5 + k / 30
        if gap and gap[0] < t < gap[1]:
            continue
        stamp = T0_NS + round(t * S)
        events.append((stamp, 1, OdomSample(stamp, stamp, 0.5 * t, 0.0, 0.0, 0.5 if twist else 0.0, 0.0)))
    events.sort(key=lambda e: (e[0], e[1]))
    with LogWriter(path, "rosbag1") as w:
        for _, kind, sample in events:
            if kind == 0:
                w.write_camera(sample)  # type: ignore[arg-type]
            else:
                w.write_odom(sample)  # type: ignore[arg-type]


def test_ingest_odometry_gap_gives_unknown_speed(tmp_path: Path) -> None:
    _write_custom(tmp_path / "b" / "gap.bag", seconds=8.0, gap=(2.0, 3.5))
    res = run_ingest(tmp_path / "b" / "gap.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = frames_of(tmp_path / "ds")
    for r in rows:
        t = (r["stamp_ns"] - T0_NS) / S
        if 2.05 < t < 3.45:
            assert np.isnan(r["speed_mps"]) and np.isnan(r["x_m"]) and r["speed_source"] is None
            assert r["auto_label"] == "unlabeled"
        elif t < 1.9 or t > 3.6:
            assert r["speed_mps"] == pytest.approx(0.5) and r["x_m"] == pytest.approx(0.5 * t, abs=1e-6)
    assert any(r["auto_label"] == "positive" for r in rows)
    gap_slots = {r["sample_index"] for r in rows if np.isnan(r["speed_mps"])}
    assert gap_slots and all(r["auto_label"] == "unlabeled" for r in rows
                             if any(r["sample_index"] - 5 <= s <= r["sample_index"] + 3 for s in gap_slots))


def test_ingest_empty_twist_uses_pose_differences(tmp_path: Path) -> None:
    _write_custom(tmp_path / "b" / "pose.bag", twist=False)
    res = run_ingest(tmp_path / "b" / "pose.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = frames_of(tmp_path / "ds")
    assert {r["speed_source"] for r in rows} == {"odometry_pose"}
    assert all(r["speed_mps"] == pytest.approx(0.5, abs=1e-3) for r in rows)
    assert "speed odometry_pose" in res.stdout


def test_ingest_zero_header_stamps_fall_back_to_log_time(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "b" / "zero.bag", "rosbag1", n_frames=40, width=160, height=120, zero_stamps=True)
    res = run_ingest(tmp_path / "b" / "zero.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    check_recording(tmp_path / "ds", truth, time_base="log", levels=False)
    (rec,) = recordings_of(tmp_path / "ds")
    assert np.isnan(rec["header_log_offset_s"]) and "time base log" in res.stdout


def test_ingest_header_clock_far_from_log_clock_uses_log_time(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "b" / "far.bag", "rosbag1", n_frames=40, width=160, height=120,
                      camera_lag_ns=111_700_000_000)
    res = run_ingest(tmp_path / "b" / "far.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["time_base"] == "log" and rec["header_log_offset_s"] == pytest.approx(111.7)
    rows = frames_of(tmp_path / "ds")
    assert rows[0]["stamp_ns"] == int(truth.frame_log_ns[0])


def test_ingest_cmd_vel_is_only_a_fallback(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "b" / "cmd.bag", "rosbag1", n_frames=40, width=160, height=120, with_odom=False)
    res = run_ingest(tmp_path / "b" / "cmd.bag", "--dataset", tmp_path / "ds", "--speed-source", "cmd_vel")
    assert res.exit_code == 0, res.output
    rows = check_recording(tmp_path / "ds", truth, speed_source="cmd_vel", levels=False)
    assert all(np.isnan(r["x_m"]) for r in rows)
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["motion_topic"] == "/cmd_vel" and rec["motion_type"] == "geometry_msgs/msg/Twist"
    # with odometry present, odometry wins; --odom-topic can still pick cmd_vel
    write_log(tmp_path / "c" / "both.bag", "rosbag1", n_frames=20, width=160, height=120)
    res = run_ingest(tmp_path / "c" / "both.bag", "--dataset", tmp_path / "ds2")
    assert "speed odometry_twist" in res.stdout
    res = run_ingest(tmp_path / "c" / "both.bag", "--dataset", tmp_path / "ds3", "--odom-topic", "/cmd_vel")
    assert res.exit_code == 0 and "speed cmd_vel" in res.stdout


def _two_camera_bag(path: Path) -> None:
    import cv2
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    path.parent.mkdir(parents=True, exist_ok=True)
    with Writer(path) as w:
        conns = {t: w.add_connection(t, "sensor_msgs/msg/CompressedImage", typestore=ts) for t in ("/cam_a", "/cam_b")}
        odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for i in range(30):
            t = T0_NS + i * S // 15
            hdr = T["std_msgs/msg/Header"](seq=i, stamp=T["builtin_interfaces/msg/Time"](sec=t // S, nanosec=t % S),
                                          frame_id="cam")
            data = cv2.imencode(".jpg", fixture_frame(i, 160, 120))[1].reshape(-1)
            for topic, conn in conns.items():
                msg = T["sensor_msgs/msg/CompressedImage"](header=hdr, format="jpeg", data=data)
                w.write(conn, t + (1000 if topic == "/cam_b" else 0), ts.serialize_ros1(msg, msg.__msgtype__))
            V3, P, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
            o = T["nav_msgs/msg/Odometry"](
                header=hdr, child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](position=P(x=0.05 * i, y=0.0, z=0.0),
                                                     orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
                    covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=V3(x=0.75, y=0.0, z=0.0),
                                                       angular=V3(x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36)))
            w.write(odom, t + 2000, ts.serialize_ros1(o, o.__msgtype__))


def test_ingest_ambiguous_camera_topic_lists_candidates(tmp_path: Path) -> None:
    _two_camera_bag(tmp_path / "b" / "two.bag")
    res = run_ingest(tmp_path / "b" / "two.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 1
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ") and "two.bag: 2 camera topics: /cam_a" in line and "/cam_b" in line
    assert "choose one with --camera-topic" in line
    res = run_ingest(tmp_path / "b" / "two.bag", "--dataset", tmp_path / "ds", "--camera-topic", "/cam_b")
    assert res.exit_code == 0, res.output
    assert recordings_of(tmp_path / "ds")[0]["camera_topic"] == "/cam_b"
    res = run_ingest(tmp_path / "b" / "two.bag", "--dataset", tmp_path / "ds", "--camera-topic", "/nope")
    assert res.exit_code == 1 and "--camera-topic /nope is not in the log" in res.stderr


def test_ingest_options_out_of_range_are_usage_errors(tmp_path: Path) -> None:
    write_log(tmp_path / "b" / "x.bag", "rosbag1", n_frames=10, width=160, height=120)
    for args, text in [(["--fps", "0"], "--fps: 0 is not positive"),
                       (["--camera", "gopro"], "'gopro' is not one of 'auto', 'theta-s-1280'"),
                       (["--v-th", "-1"], "--v-th"), (["--lens-center", "1,2,3"], "is not 'x,y'"),
                       (["--camera", "theta-s-1280"], "frames are 160x120 but theta-s-1280 expects 1280x720")]:
        res = run_ingest(tmp_path / "b" / "x.bag", "--dataset", tmp_path / "ds", *args)
        assert res.exit_code == (2 if "gopro" in args else 1), (args, res.output)
        assert text in res.stderr and res.stderr.startswith("error: "), (args, res.stderr)
    assert frame_level(0) == 30  # the fixtures' contract this file relies on


def test_ingest_non_monotonic_clocks_are_repaired_or_skipped_and_reported(tmp_path: Path) -> None:
    path = tmp_path / "b" / "clocks.bag"
    events: list[tuple[int, int, object]] = []
    for i in range(90):
        stamp = T0_NS + round(i * S / 15)
        header = {40: stamp - 450_000_000, 60: 0}.get(i, stamp)  # a step back of 0.45 s; a zero stamp
        events.append((stamp + 10_000_000, 0, CameraSample(stamp + 10_000_000, header, fixture_frame(i, 160, 120))))
    for k in range(200):
        stamp = T0_NS + round((k / 30 - 0.5) * S)
        header = stamp + (S // 30 if k == 50 else -S // 30 if k == 51 else 0)  # two messages swapped
        events.append((stamp + 2_000_000, 1, OdomSample(stamp + 2_000_000, header, 0.5 * k / 30, 0.0, 0.0, 0.5, 0.0)))
    events.sort(key=lambda e: (e[0], e[1]))
    with LogWriter(path, "rosbag1") as w:
        for _, kind, sample in events:
            (w.write_camera if kind == 0 else w.write_odom)(sample)  # type: ignore[operator]
    res = run_ingest(path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    # frame 40's stamp stepped back 0.45 s, onto frame 33's instant: the reorder buffer puts it there, and the
    # one nearer the instant (33 itself) is kept
    assert "1 camera messages fell on the instant of another" in res.stderr
    assert "1 camera header stamps were zero or jumped" in res.stderr
    assert "1 motion messages were out of order on the header clock; sorted" in res.stderr
    rows = frames_of(tmp_path / "ds")
    assert [r["sample_index"] for r in rows] == list(range(19))  # nothing shifted
    assert rows[12]["source_index"] == 60 and rows[12]["stamp_ns"] == T0_NS + 4 * S  # repaired from log time
    # frame 40 (sample 8) is gone: sample 8 takes the nearest remaining index, 39 (the earlier of 39 and 41)
    want = {k: 5 * k for k in range(18)} | {8: 39, 18: 89}
    assert {r["sample_index"]: r["source_index"] for r in rows} == want
    assert all(r["stamp_ns"] == T0_NS + round(r["source_index"] * S / 15) for r in rows)
    assert all(r["speed_mps"] == pytest.approx(0.5) for r in rows)


def test_ingest_fps_above_the_camera_rate_warns_and_preview_is_written(tmp_path: Path) -> None:
    write_log(tmp_path / "b" / "slow.bag", "rosbag1", n_frames=30, fps=5.0, width=160, height=120)
    res = run_ingest(tmp_path / "b" / "slow.bag", "--dataset", tmp_path / "ds", "--fps", "8")
    assert res.exit_code == 0, res.output
    assert "the camera runs at 5.00 Hz, below --fps 8: every camera frame is a sample (5.00 Hz)" in res.stderr
    assert "window of 9 samples lasts 1.8 s" in res.stderr
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["sampling_mode"] == "native" and rec["camera_hz"] == pytest.approx(5.0)
    (rec,) = recordings_of(tmp_path / "ds")
    preview = tmp_path / "ds" / "figures" / "ingest" / f"{rec['recording_id']}.png"
    import cv2

    img = cv2.imread(str(preview))
    assert img is not None and img.shape[1] > 600
    res = run_ingest(tmp_path / "b" / "slow.bag", "--dataset", tmp_path / "ds2", "--no-preview")
    assert res.exit_code == 0 and "below --fps" not in res.stderr
    assert not (tmp_path / "ds2" / "figures").exists()

