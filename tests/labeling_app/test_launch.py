"""``gonogo-data label``: the installed app starts on a loopback port (a real server, polled, then stopped), and
wrong options are one error line before any server starts."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from streamlit.testing.v1 import AppTest
from typer.testing import CliRunner

from labeling_app.launch import SCRIPT, app_arguments, streamlit_command
from labeling_app.options import parse_options, start_hint
from pipeline.cli import app
from tests.factories import FactoryDataset
from tests.labeling_app.conftest import APP, TIMEOUT_S

GONOGO_DATA = Path(sys.executable).parent / "gonogo-data"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _get(url: str) -> str | None:
    try:
        with urllib.request.urlopen(url, timeout=2) as resp:
            return resp.read().decode()
    except OSError:
        return None


@pytest.mark.slow
def test_label_starts_the_installed_app_on_a_loopback_port(dataset: FactoryDataset, tmp_path: Path) -> None:
    port = _free_port()
    env = {**os.environ, "STREAMLIT_SERVER_HEADLESS": "true"}
    proc = subprocess.Popen([str(GONOGO_DATA), "label", "-d", str(dataset.layout.root), "--annotator", "ann",
                             "--port", str(port)], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        health = None
        while time.monotonic() < deadline and proc.poll() is None and health is None:
            time.sleep(0.5)
            health = _get(f"http://127.0.0.1:{port}/_stcore/health")
        assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
        assert health == "ok"
        assert "<title>Streamlit</title>" in (_get(f"http://127.0.0.1:{port}/") or "")
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert "starting the labelling app on http://127.0.0.1:" in out


def test_label_runs_the_installed_script_bound_to_loopback() -> None:
    cmd = streamlit_command(["--dataset", "ds"], address="127.0.0.1", port=8765)
    assert cmd[:5] == [sys.executable, "-m", "streamlit", "run", str(SCRIPT)]
    assert SCRIPT.is_file() and SCRIPT.parent.name == "labeling_app"
    i = cmd.index("--")
    assert cmd[5:i] == ["--server.address", "127.0.0.1", "--server.port", "8765", "--browser.gatherUsageStats",
                        "false"]
    assert cmd[i + 1:] == ["--dataset", "ds"]


def test_label_passes_the_app_options_it_checks() -> None:
    argv = app_arguments(Path("ds"), None, allow_remote=True, token="t" * 16, view="grid", split="val",
                         queue="overlap", keys=["go=1"])
    opts = parse_options(argv)
    assert (opts.allow_remote, opts.token, opts.label_view, opts.split, opts.queue) == (True, "t" * 16, "grid",
                                                                                        "val", "overlap")
    assert opts.keys["go"] == "1"


@pytest.mark.parametrize(("extra", "message"), [
    (["--annotator", "ann", "--allow-remote"], "--annotator with --allow-remote"),
    (["--token", "x" * 20], "--token is for --allow-remote"),
    (["--view", "wall"], "'wall' is not one of 'single', 'grid'"),
    (["--address", "0.0.0.0"], "--address 0.0.0.0: not a loopback address; pass --allow-remote"),
])
def test_label_refuses_bad_options_before_starting(tmp_path: Path, extra: list[str], message: str) -> None:
    result = CliRunner().invoke(app, ["label", "-d", str(tmp_path), *extra])
    assert result.exit_code == 2, result.output
    assert message in result.stderr and result.stderr.count("\n") == 1


def test_label_names_a_missing_dataset(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["label", "-d", str(tmp_path / "nope"), "--annotator", "ann"])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"error: {tmp_path / 'nope'}: no such dataset directory;")


def test_the_refusal_of_annotator_with_allow_remote_does_not_suggest_annotator(
        dataset: FactoryDataset, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", [str(APP), "--dataset", str(dataset.layout.root), "--annotator", "ann",
                                      "--allow-remote"])
    at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S).run()
    text = " ".join(e.value for e in at.error).replace("\\", "")  # the page escapes Markdown
    assert "--annotator with --allow-remote" in text and "drop --annotator" in text
    hint = text.split("Start it as", 1)[1]
    assert "--annotator" not in hint
    assert "`gonogo-data label --dataset DIR --allow-remote`" in hint
    assert start_hint(["--dataset", "d"])[0] == "gonogo-data label --dataset DIR --annotator NAME"
