"""The shared progress display: a bar on a terminal; off one, plain whole lines every few seconds with counts,
rate and ETA, and nothing at all for a task done within the first interval."""

from __future__ import annotations

import time

import pytest

from clikit import console, make_progress
from clikit.progress import PlainProgress


def test_make_progress_draws_nothing_off_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    bar = make_progress()
    assert bar.console is console and console.stderr and not console.is_terminal
    assert isinstance(bar, PlainProgress) and bar.disable
    with bar:
        task = bar.add_task("work", total=3, info="")
        bar.advance(task, 3)
    assert bar.tasks[0].completed == 3
    assert capsys.readouterr().err == ""  # done within the first interval: quiet


def test_plain_progress_prints_whole_lines_with_counts_and_eta(capsys: pytest.CaptureFixture[str]) -> None:
    long_name = "simulate " + "building_with_a_long_name_" * 4
    with PlainProgress(every_s=0.05) as bar:
        task = bar.add_task(long_name, total=10, info="")
        for i in range(5):
            time.sleep(0.06)
            bar.update(task, advance=1, info=f"rec {i}")
        bar.advance(task, 5)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) >= 5
    assert lines[0].startswith(f"{long_name}: 1/10 (10%) ") and "ETA " in lines[0] and lines[0].endswith("rec 0")
    assert len(lines[0]) > 80  # one line, not cut at 80 columns
    assert lines[-1].startswith(f"{long_name}: 10/10 (100%)") and "ETA" not in lines[-1]


def test_plain_progress_without_a_total_counts(capsys: pytest.CaptureFixture[str]) -> None:
    with PlainProgress(every_s=0.0) as bar:
        task = bar.add_task("frames", total=None, info="")
        bar.advance(task, 1234)
    assert capsys.readouterr().err.splitlines()[0].startswith("frames: 1,234 ")


def test_the_console_does_not_wrap_a_long_warning() -> None:
    with console.capture() as cap:
        console.print("warning: " + "x" * 200)
    assert cap.get().count("\n") == 1
