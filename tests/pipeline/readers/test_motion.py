"""Motion: odometry CSV parsing (mappings, units, headers) and Twist/TwistStamped/Odometry topics in bags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

from pipeline.errors import SourceError
from pipeline.readers import CSV_ODOMETRY_TYPE, SourceSpec, open_source, parse_columns, read_odometry_csv
from pipeline.readers.motion import yaw_from_quaternion


def _csv(tmp_path: Path, text: str, name: str = "odo.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_read_odometry_csv_default_columns_seconds(tmp_path: Path) -> None:
    p = _csv(tmp_path, "time,vx,wz,x,y,yaw\n100.5,0.5,0.0,1.0,2.0,0.1\n100.6,-0.25,0.1,1.05,2.0,0.11\n")
    m = read_odometry_csv(p)
    assert m.msgtype == CSV_ODOMETRY_TYPE and m.topic == "odo.csv"
    assert m.log_time_ns.tolist() == [100_500_000_000, 100_600_000_000]
    assert m.header_stamp_ns.tolist() == m.log_time_ns.tolist()
    assert m.vx.tolist() == [0.5, -0.25] and m.x.tolist() == [1.0, 1.05] and m.yaw.tolist() == [0.1, 0.11]


def test_read_odometry_csv_sec_nsec_hash_header_units(tmp_path: Path) -> None:
    p = _csv(
        tmp_path,
        "#sec,nsec,vx [m/s],vy [m/s],wz [rad/s]\n1648045178,001873384,0.1,0,0\n1648045178,004373384,-0.2,0,0\n",
    )
    m = read_odometry_csv(p)
    assert m.log_time_ns.tolist() == [1_648_045_178_001_873_384, 1_648_045_178_004_373_384]
    assert m.vx.tolist() == [0.1, -0.2]
    assert np.all(np.isnan(m.x)) and np.all(np.isnan(m.yaw))


def test_read_odometry_csv_integer_nanoseconds_detected(tmp_path: Path) -> None:
    p = _csv(tmp_path, "stamp,v\n1700000000000000000,0.3\n1700000000050000000,0.4\n")
    m = read_odometry_csv(p, "time=stamp,vx=v")
    assert m.log_time_ns.tolist() == [1_700_000_000_000_000_000, 1_700_000_000_050_000_000]
    assert m.time_unit == "ns" and "odometry CSV time unit: ns (an epoch clock" in m.warnings[0]
    # integer times 1 apart read as 1 Hz in s or 1 kHz in ms: refused as ambiguous (they were read as seconds
    # before), accepted once the unit is stated
    p2 = _csv(tmp_path, "time,vx\n10,0.3\n11,0.4\n12,0.5\n", "ints.csv")
    with pytest.raises(SourceError, match="ambiguous: its median step 1 reads as 1 Hz in s or 1000 Hz in ms"):
        read_odometry_csv(p2)
    assert read_odometry_csv(p2, "time_unit=s").log_time_ns.tolist() == [10 * 10**9, 11 * 10**9, 12 * 10**9]
    p3 = _csv(tmp_path, "t_ms,vx\n1500,0.3\n1520,0.4\n", "ms.csv")
    assert read_odometry_csv(p3, {"time": "t_ms", "time_unit": "ms"}).log_time_ns.tolist() == [
        1_500_000_000,
        1_520_000_000,
    ]


def test_read_odometry_csv_headerless_by_position_and_unsorted(tmp_path: Path) -> None:
    p = _csv(tmp_path, "2.0,9,0.2\n1.0,9,0.1\n")
    m = read_odometry_csv(p, "time=0,vx=2,time_unit=s")  # 1 s apart: the unit must be stated (1 Hz or 1 kHz)
    assert m.log_time_ns.tolist() == [1_000_000_000, 2_000_000_000]
    assert m.vx.tolist() == [0.1, 0.2]


def test_read_odometry_csv_pose_only(tmp_path: Path) -> None:
    p = _csv(tmp_path, "time,x,y\n0.0,0.0,0.0\n0.1,0.05,0.0\n")
    m = read_odometry_csv(p)
    assert np.all(np.isnan(m.vx)) and m.x.tolist() == [0.0, 0.05]


@pytest.mark.parametrize(
    ("text", "columns", "message"),
    [
        ("", None, "the odometry CSV is empty"),
        ("time,vx\n", None, "has a header but no rows"),
        ("when,vx\n1,2\n", None, "no time column among: when, vx"),
        ("time,speed\n1,2\n", None, "no motion columns"),
        ("time,vx\n1.0,0.5\n1.1,fast\n", None, "line 3: vx value 'fast' is not a number"),
        ("time,vx\n1.0,0.5\n1.1\n", None, "line 3 has 1 fields, expected 2"),
        ("time,vx\n1,2\n", "time=t", "column 't' \\(for time\\) is not in the CSV"),
        ("time,vx\n1,2\n", "speed=vx", "unknown role\\(s\\) speed"),
        ("time,vx\n1,2\n", "vx", "is not ROLE=COLUMN"),
    ],
)
def test_read_odometry_csv_errors_are_clear(tmp_path: Path, text: str, columns: str | None, message: str) -> None:
    p = _csv(tmp_path, text)
    with pytest.raises(SourceError, match=message):
        read_odometry_csv(p, columns)


def test_parse_columns_accepts_string_and_mapping() -> None:
    assert parse_columns("time=stamp, vx=v ,") == {"time": "stamp", "vx": "v"}
    assert parse_columns({"sec": "s", "nsec": "ns"}) == {"sec": "s", "nsec": "ns"}
    with pytest.raises(SourceError, match="time_unit"):
        parse_columns("time_unit=days")


def test_yaw_from_quaternion() -> None:
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        assert yaw_from_quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)) == pytest.approx(yaw)


def test_read_motion_twist_stamped_and_zero_orientation(tmp_path: Path) -> None:
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    path = tmp_path / "twist.bag"
    with Writer1(path) as w:
        c_ts = w.add_connection("/cmd_vel_stamped", "geometry_msgs/msg/TwistStamped", typestore=ts)
        c_od = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for i in range(3):
            stamp = T["builtin_interfaces/msg/Time"](sec=10 + i, nanosec=5)
            hdr = T["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="base")
            V3 = T["geometry_msgs/msg/Vector3"]
            tw = T["geometry_msgs/msg/Twist"](linear=V3(x=-0.1 * i, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0))
            msg = T["geometry_msgs/msg/TwistStamped"](header=hdr, twist=tw)
            w.write(c_ts, (20 + i) * 10**9, ts.serialize_ros1(msg, "geometry_msgs/msg/TwistStamped"))
            odo = T["nav_msgs/msg/Odometry"](
                header=hdr,
                child_frame_id="b",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=1.0 * i, y=0.0, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
            )
            w.write(c_od, (20 + i) * 10**9, ts.serialize_ros1(odo, "nav_msgs/msg/Odometry"))
    with open_source(SourceSpec(path, "rosbag1")) as reader:
        m = reader.read_motion("/cmd_vel_stamped")
        o = reader.read_motion("/odom")
    assert m.msgtype == "geometry_msgs/msg/TwistStamped"
    assert m.header_stamp_ns.tolist() == [10_000_000_005, 11_000_000_005, 12_000_000_005]
    assert m.log_time_ns.tolist() == [20 * 10**9, 21 * 10**9, 22 * 10**9]
    assert np.allclose(m.vx, [0.0, -0.1, -0.2]) and np.all(np.isnan(m.x))
    assert np.all(np.isnan(o.yaw)) and o.x.tolist() == [0.0, 1.0, 2.0]
    assert (o.frame_id, o.child_frame_id) == ("base", "b") and (m.frame_id, m.child_frame_id) == ("base", "")


def test_read_odometry_csv_decimal_seconds_are_exact(tmp_path: Path) -> None:
    p = _csv(tmp_path, "time,vx\n1700000000.033333333,0.1\n1700000000.1,0.2\n1.7e9,0.3\n")
    m = read_odometry_csv(p)
    assert m.log_time_ns.tolist() == [
        1_700_000_000_000_000_000,
        1_700_000_000_033_333_333,
        1_700_000_000_100_000_000,
    ]  # sorted; 1.7e9 parsed as a float


# --- odometry as people really have it: comments, time units, header units, frames ---------------------------


def test_read_odometry_csv_skips_free_text_comments_before_a_plain_header(tmp_path: Path) -> None:
    p = _csv(
        tmp_path,
        "# recorded on the lab robot, 2023-11-14\n#\n# speed, m/s\n\ntime,vx\n0.00,0.5\n0.02,0.6\n# pause\n0.04,0.7\n",
    )
    m = read_odometry_csv(p)
    assert m.vx.tolist() == [0.5, 0.6, 0.7] and m.log_time_ns.tolist() == [0, 20_000_000, 40_000_000]


def test_read_odometry_csv_hash_header_is_the_last_hash_line_with_one_name_per_column(tmp_path: Path) -> None:
    # free text first, then the '#' header: the header is the last '#' line and names every column
    p = _csv(tmp_path, "# exported by our logger, v2\n#sec,nsec,vx [m/s]\n1700000000,000000000,0.1\n"
                       "1700000000,020000000,0.2\n")
    m = read_odometry_csv(p)
    assert m.log_time_ns.tolist() == [1_700_000_000_000_000_000, 1_700_000_000_020_000_000]
    assert m.vx.tolist() == [0.1, 0.2] and m.time_unit == "s+ns" and m.warnings == ()


@pytest.mark.parametrize(
    "last_hash",
    [
        "# recorded with time, vx and yaw",  # free text with commas: not names
        "# time,vx",  # names, but 2 of them for 3 columns
        "# time,vx,yaw\n# (yaw unused)",  # a commented header followed by another '#' line
    ],
)
def test_read_odometry_csv_hash_lines_that_are_not_the_header_are_comments(tmp_path: Path, last_hash: str) -> None:
    p = _csv(tmp_path, f"{last_hash}\n0.00,0.5,0.1\n0.02,0.6,0.1\n")
    with pytest.raises(SourceError, match="the file has no header line: a '#' line is the header only when"):
        read_odometry_csv(p)
    m = read_odometry_csv(p, "time=0,vx=1")  # headerless: by position
    assert m.vx.tolist() == [0.5, 0.6]


@pytest.mark.parametrize(
    ("times", "unit", "why"),
    [
        (["1700000000.00", "1700000000.02", "1700000000.04"], "s", "an epoch clock: 1.7e+09 s is 2023-11-14"),
        (["1700000000000", "1700000000020", "1700000000040"], "ms", "an epoch clock: 1.7e+12 ms is 2023-11-14"),
        (["1700000000000000", "1700000000020000", "1700000000040000"], "us", "an epoch clock: 1.7e+15 us"),
        (["1700000000000000000", "1700000000020000000", "1700000000040000000"], "ns", "an epoch clock: 1.7e+18 ns"),
        (["0.00", "0.02", "0.04"], "s", "inferred from the median step 0.02 s, 50 Hz"),
        (["0", "20", "40"], "ms", "inferred from the median step 20 ms, 50 Hz"),
        (["0", "20000", "40000"], "us", "inferred from the median step 20000 us, 50 Hz"),
        (["0", "20000000", "40000000"], "ns", "inferred from the median step 2e+07 ns, 50 Hz"),
    ],
)
def test_read_odometry_csv_time_unit_inferred_and_stated(tmp_path: Path, times: list[str], unit: str,
                                                         why: str) -> None:
    p = _csv(tmp_path, "time,vx\n" + "".join(f"{t},0.5\n" for t in times))
    m = read_odometry_csv(p)
    scale = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}[unit]
    assert m.time_unit == unit
    assert m.log_time_ns[1] - m.log_time_ns[0] == 20_000_000  # 50 Hz in every unit
    assert m.log_time_ns[0] == round(float(times[0]) * scale)
    assert m.warnings[0].startswith(f"odometry CSV time unit: {unit} ({why}")
    assert "--odometry-columns time_unit=" in m.warnings[0]


def test_read_odometry_csv_integer_milliseconds_from_zero_are_not_read_as_seconds(tmp_path: Path) -> None:
    # 10 s at 50 Hz, integer milliseconds since start: read as seconds this was 10,000 s long
    p = _csv(tmp_path, "t,vx\n" + "".join(f"{20 * k},0.5\n" for k in range(501)))
    m = read_odometry_csv(p)
    assert (m.log_time_ns[-1] - m.log_time_ns[0]) / 1e9 == 10.0
    assert m.warnings == ("odometry CSV time unit: ms (inferred from the median step 20 ms, 50 Hz); if that is "
                          "wrong, name it in the header ('t [ms]', or s, us, ns) or pass --odometry-columns "
                          "time_unit=s|ms|us|ns",)


@pytest.mark.parametrize(
    ("times", "message"),
    [
        (["0", "1", "2", "3"], "ambiguous: its median step 1 reads as 1 Hz in s or 1000 Hz in ms"),
        (["0", "1000", "2000"], "ambiguous: its median step 1000 reads as 1 Hz in ms or 1000 Hz in us"),
        # 1.7e9 looks like epoch seconds, but 20 ms steps in ns (a clock since boot) would be 0 Hz in s
        (["1700000000", "1720000000", "1740000000"], "look like an epoch clock in s"),
        (["0", "5000000000", "10000000000"], "gives no motion rate of 1-1000 Hz"),
        (["0", "0.0001", "0.0002"], "gives no motion rate of 1-1000 Hz"),
    ],
)
def test_read_odometry_csv_ambiguous_or_implausible_time_unit_is_refused(tmp_path: Path, times: list[str],
                                                                         message: str) -> None:
    p = _csv(tmp_path, "time,vx\n" + "".join(f"{t},0.5\n" for t in times))
    with pytest.raises(SourceError, match=message) as err:
        read_odometry_csv(p)
    assert "time_unit=s|ms|us|ns" in str(err.value) and "'time [ms]'" in str(err.value)


def test_read_odometry_csv_header_units_are_converted(tmp_path: Path) -> None:
    p = _csv(tmp_path, "t (ms),vx [km/h],x [mm],y [cm],yaw [deg]\n0,3.6,1000,100,90\n20,-7.2,1500,50,-180\n")
    m = read_odometry_csv(p)
    assert m.log_time_ns.tolist() == [0, 20_000_000] and m.time_unit == "ms" and m.warnings == ()
    np.testing.assert_allclose(m.vx, [1.0, -2.0])
    np.testing.assert_allclose(m.x, [1.0, 1.5])
    np.testing.assert_allclose(m.y, [1.0, 0.5])
    np.testing.assert_allclose(m.yaw, [math.pi / 2, -math.pi])
    mph = read_odometry_csv(_csv(tmp_path, "time [s],vx (mph)\n0.0,10\n0.1,20\n", "mph.csv"))
    np.testing.assert_allclose(mph.vx, [4.4704, 8.9408])
    suffix = read_odometry_csv(_csv(tmp_path, "stamp_us,vx,x,y,yaw_deg\n0,0.5,0,0,45\n20000,0.5,0,0,45\n", "s.csv"))
    assert suffix.log_time_ns.tolist() == [0, 20_000_000] and suffix.time_unit == "us"
    np.testing.assert_allclose(suffix.yaw, [math.pi / 4, math.pi / 4])


@pytest.mark.parametrize(
    ("header", "columns", "message"),
    [
        ("time,vx [furlong/fortnight]", None, "column 'vx \\[furlong/fortnight\\]' \\(vx\\) has the unit "
                                              "'furlong/fortnight', which is not a speed unit"),
        ("time,vx,x,y,yaw [grad]", None, "column 'yaw \\[grad\\]' \\(yaw\\) has the unit 'grad', which is not an? "
                                         "angle unit"),
        ("time,vx [deg]", None, "'deg', which is not a speed unit"),
        ("time [days],vx", None, "time column 'time \\[days\\]' has the unit 'days'"),
        ("sec [ms],nsec,vx", None, "column 'sec \\[ms\\]' \\(sec\\) has the unit 'ms'; sec must be in s"),
        ("time [s],vx", "time_unit=ms", "time_unit=ms but the header says 'time \\[s\\]' is in s"),
    ],
)
def test_read_odometry_csv_unknown_or_conflicting_units_are_refused(tmp_path: Path, header: str,
                                                                    columns: str | None, message: str) -> None:
    width = header.count(",") + 1
    p = _csv(tmp_path, f"{header}\n" + ",".join(["0.0"] * width) + "\n" + ",".join(["0.1"] * width) + "\n")
    with pytest.raises(SourceError, match=message):
        read_odometry_csv(p, columns)


def test_read_odometry_csv_keeps_non_finite_values_for_the_speed_stage(tmp_path: Path) -> None:
    p = _csv(tmp_path, "time,vx,x,y,yaw\n0.0,nan,0,0,0\n0.1,inf,0.1,0,\n0.2,0.5,NaN,0,0\n")
    m = read_odometry_csv(p)
    assert np.isnan(m.vx[0]) and np.isinf(m.vx[1]) and np.isnan(m.x[2]) and np.isnan(m.yaw[1])


@pytest.mark.parametrize(("fmt", "name"), [("rosbag1", "run.bag"), ("mcap", "run.mcap"), ("rosbag2-mcap", "run")])
def test_read_motion_keeps_the_odometry_frames_and_non_finite_values(tmp_path: Path, fmt: str, name: str) -> None:
    import dataclasses

    from tests.logfixtures import write_log

    def edit(k: int, s):  # type: ignore[no-untyped-def]
        return dataclasses.replace(s, vx=math.inf) if k == 2 else s

    truth = write_log(tmp_path / name, fmt, n_frames=3, width=64, height=48, odom_child_frame="odom", odom_edit=edit)
    with open_source(SourceSpec(truth.path, fmt.split("-")[0])) as reader:
        m = reader.read_motion(truth.odom_topic)
        cmd = reader.read_motion("/cmd_vel")
    assert (m.frame_id, m.child_frame_id) == ("odom", "odom")
    assert np.isinf(m.vx[2]) and np.isfinite(np.delete(m.vx, 2)).all()
    assert (cmd.frame_id, cmd.child_frame_id) == ("", "")
