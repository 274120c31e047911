"""Choosing topics on real logs: cmd_vel labels only when the user asks (``--speed-source cmd_vel``/``--odom-topic``).

Commanded speed is not motion: a robot pushing against a wall gets GO labels from its commands. So a log without
odometry is refused by default with an error that names its cmd_vel topic and both ways out.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.errors import SourceError
from pipeline.ingest.topics import choose_topics
from pipeline.readers import SourceSpec, open_source
from tests.logfixtures import FixtureTruth, write_log
from tests.pipeline.ingest.conftest import frames_of, recordings_of, run_ingest


def _cmd_only(path: Path) -> FixtureTruth:
    return write_log(path, "rosbag1", n_frames=40, width=160, height=120, with_odom=False)


def _both(path: Path) -> FixtureTruth:
    return write_log(path, "rosbag1", n_frames=40, width=160, height=120)


def _errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error: ")]


def test_log_with_only_cmd_vel_is_refused_by_default_naming_the_way_out(tmp_path: Path) -> None:
    truth = _cmd_only(tmp_path / "alpha" / "cmd.bag")
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds")
    assert res.exit_code == 1
    assert _errors(res.stderr) == [
        f"error: {truth.path}: no odometry topic; this log has cmd_vel topic /cmd_vel: pass --speed-source cmd_vel "
        "to label from commanded speed (a robot pushing against a wall gets GO labels from its commands) or "
        "--odom-topic"
    ]
    assert recordings_of(tmp_path / "ds") == []


def test_speed_source_cmd_vel_labels_a_log_without_odometry_from_its_commands(tmp_path: Path) -> None:
    truth = _cmd_only(tmp_path / "alpha" / "cmd.bag")
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--speed-source", "cmd_vel")
    assert res.exit_code == 0, res.output
    assert "speed cmd_vel" in res.stdout
    rows = frames_of(tmp_path / "ds")
    assert rows and {r["speed_source"] for r in rows} <= {"cmd_vel", None}
    assert sum(r["speed_source"] == "cmd_vel" for r in rows) >= len(rows) - 2
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["motion_topic"] == "/cmd_vel"


def test_odometry_wins_over_speed_source_cmd_vel_and_odom_topic_stays_a_choice(tmp_path: Path) -> None:
    truth = _both(tmp_path / "alpha" / "both.bag")
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds1", "--speed-source", "cmd_vel")
    assert res.exit_code == 0 and "speed odometry_twist" in res.stdout, res.output
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds2", "--odom-topic", "/cmd_vel")
    assert res.exit_code == 0 and "speed cmd_vel" in res.stdout, res.output
    assert {r["speed_source"] for r in frames_of(tmp_path / "ds2")} <= {"cmd_vel", None}


def test_a_folder_mixing_both_kinds_ingests_the_odometry_log_and_refuses_the_other(tmp_path: Path) -> None:
    good = _both(tmp_path / "logs" / "alpha" / "both.bag")
    cmd = _cmd_only(tmp_path / "logs" / "alpha" / "cmd.bag")
    res = run_ingest(tmp_path / "logs", "--dataset", tmp_path / "ds")
    assert res.exit_code == 1
    (line,) = _errors(res.stderr)
    assert line.startswith(f"error: {cmd.path}: no odometry topic; ")
    assert f"{good.path}: ingested" in res.stdout
    assert [r["name"] for r in recordings_of(tmp_path / "ds")] == ["both.bag"]


def test_bad_speed_source_is_an_error_line(tmp_path: Path) -> None:
    truth = _both(tmp_path / "alpha" / "both.bag")
    res = run_ingest(truth.path, "--dataset", tmp_path / "ds", "--speed-source", "twist")
    assert res.exit_code == 2  # a usage error, listing the choices
    assert _errors(res.stderr) == [
        "error: gonogo-data ingest: invalid value for '--speed-source': 'twist' is not one of 'odometry', "
        "'cmd_vel'; see gonogo-data ingest -h"
    ]


def test_choose_topics_on_a_real_log_without_any_motion(tmp_path: Path) -> None:
    truth = write_log(tmp_path / "cam.mcap", "mcap", n_frames=3, width=32, height=32, with_odom=False,
                      with_cmd_vel=False)
    with open_source(SourceSpec(truth.path, "mcap")) as reader:
        topics = reader.topics()
    for source in ("odometry", "cmd_vel"):
        with pytest.raises(SourceError, match=r"no motion topic .*; record odometry"):
            choose_topics(truth.path, topics, speed_source=source)
