# ruff: noqa: F811  (the tiny exported model fixture imported from test_live is a parameter here)
"""The live chance check: a model that calls the road the robot drives NO GO, or every frame one class, says so."""

from __future__ import annotations

import math
from pathlib import Path

from typer.testing import CliRunner

from costmap.cli import app
from costmap.live.sanity import ChanceWatch
from tests.costmap.live.test_live import _log, model  # noqa: F401


def _watch(n: int = 20) -> ChanceWatch:
    return ChanceWatch(n, v_th=0.3, past=2, future=1)


def test_driving_forward_while_called_no_go_warns_once_at_the_nth_frame() -> None:
    w = _watch()
    lines = [w.add(i, 0.5, go=i % 5 == 0) for i in range(40)]  # 80 % NO GO while moving steadily
    fired = [(i, ln) for i, ln in enumerate(lines) if ln]
    assert len(fired) == 1 and fired[0][0] == 19
    assert "moved steadily forward (Algorithm 1 positives, v > 0.3 m/s) on 17 frames" in fired[0][1]
    assert "called 14 of them NO GO (82%)" in fired[0][1]


def test_a_model_that_calls_every_frame_one_class_warns_even_with_the_robot_still() -> None:
    w = _watch()
    lines = [w.add(i, 0.0, go=True) for i in range(20)]
    assert lines[-1] is not None and "called every one of its first 20 frames GO (0 of them driving" in lines[-1]
    # motion cannot contradict a GO call: the line asks for a check rather than calling a right model chance
    assert "open space ahead or a model that calls everything GO" in lines[-1]
    assert "where the robot meets an obstacle" in lines[-1]
    w2 = _watch()
    lines = [w2.add(i, 0.0 if i < 10 else 0.5, go=i != 3) for i in range(20)]  # both classes: nothing to say
    assert lines[-1] is None


def test_every_frame_no_go_while_the_robot_drives_forward_on_a_few_is_chance() -> None:
    w = _watch()
    speeds = [0.5 if 5 <= i < 9 else 0.0 for i in range(20)]  # one positive: under the positive rule's minimum
    lines = [w.add(i, s, go=False) for i, s in enumerate(speeds)]
    assert lines[-1] is not None and "every one of its first 20 frames NO GO, while the robot drove" in lines[-1]
    assert "no better than chance" in lines[-1]


def test_every_frame_no_go_while_the_robot_never_drives_forward_says_so_not_chance() -> None:
    w = _watch()
    speeds = [0.0] * 8 + [-0.2] * 12  # stands, then reverses: a start at an obstacle
    lines = [w.add(i, s, go=False) for i, s in enumerate(speeds)]
    assert lines[-1] is not None and "called every one of its first 20 frames NO GO" in lines[-1]
    assert "never drove steadily forward" in lines[-1] and "no better than chance" not in lines[-1]


def test_a_model_that_calls_the_driven_road_go_says_nothing() -> None:
    w = _watch()
    speeds = [0.5 if i < 12 else 0.0 for i in range(20)]  # drives, then stops at an obstacle
    assert all(w.add(i, s, go=s > 0) is None for i, s in enumerate(speeds))
    assert w.judged and w.finish() is None


def test_a_short_stream_is_judged_at_its_end_and_unknown_speeds_are_no_positives() -> None:
    w = _watch(100)
    for i in range(12):
        assert w.add(i, 0.5, go=False) is None
    line = w.finish()
    assert line is not None and "over its first 12 frames" in line
    w2 = _watch(100)
    for i in range(5):
        w2.add(i, 0.5, go=False)
    assert w2.finish() is None  # too few frames to say anything
    w3 = _watch(12)
    lines = [w3.add(i, math.nan, go=i % 2 == 0) for i in range(12)]
    assert lines[-1] is None  # no speed: no positive, and both classes called


def test_live_warns_when_the_model_calls_every_frame_no_go(model: tuple[Path, Path], tmp_path: Path) -> None:
    _, onnx = model
    truth = _log(tmp_path / "hall" / "rec.bag")
    result = CliRunner().invoke(app, ["live", str(truth.path), "--model", str(onnx), "--out", str(tmp_path / "l"),
                                      "--threshold", "0.9999999", "--check-frames", "20"])
    assert result.exit_code == 0, result.output
    assert "0 GO, 25 NO GO" in result.stdout
    assert "warning: over its first 20 frames the robot moved steadily forward" in result.stdout \
        or "warning: the model called every one of its first 20 frames NO GO" in result.stdout
