"""The shared progress bar: counts and an ETA on a terminal, silent otherwise (tests, pipes, CI logs)."""

from __future__ import annotations

from clikit import console, make_progress


def test_make_progress_is_quiet_off_a_terminal() -> None:
    bar = make_progress()
    assert bar.console is console and console.stderr
    assert bar.disable is (not console.is_terminal)
    with bar:
        task = bar.add_task("work", total=3, info="")
        bar.advance(task, 3)
    assert bar.tasks[0].completed == 3
