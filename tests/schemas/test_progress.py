"""The library's progress reports: nothing drawn without a drawer, the command-line kit's bar once it is installed."""

from __future__ import annotations

import pytest

from schemas import progress
from schemas.progress import Drawer, NullProgress, interactive, note, report_progress, set_drawer


def test_without_a_drawer_progress_goes_nowhere_and_a_note_is_one_stderr_line(
        capsys: pytest.CaptureFixture[str]) -> None:
    saved = progress._drawer[0]
    set_drawer(None)
    try:
        with report_progress() as sink:
            assert isinstance(sink, NullProgress)
            task = sink.add_task("work", total=3, info="")
            sink.update(task, advance=1, info="x")
            sink.advance(task, 2)
        note("gan: step 3/10")
        assert not interactive()
    finally:
        set_drawer(saved)
    out = capsys.readouterr()
    assert out.out == "" and out.err == "gan: step 3/10\n"


def test_a_command_line_installs_its_drawer() -> None:
    from rich.progress import Progress

    import clikit  # importing the kit installs the rich bar and console as the drawer

    with report_progress(transient=True) as bar:
        assert isinstance(bar, Progress)
        task = bar.add_task("work", total=2, info="")
        bar.advance(task, 2)
        assert bar.tasks[0].completed == 2
    assert interactive() is clikit.console.is_terminal
    seen: list[str] = []
    saved = progress._drawer[0]
    set_drawer(Drawer(lambda _t: NullProgress(), seen.append))
    try:
        note("hello")
    finally:
        set_drawer(saved)
    assert seen == ["hello"]
