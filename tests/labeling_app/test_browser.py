"""The real server in a subprocess, driven by headless Debian chromium through Playwright, with real key presses.

Skipped when chromium (or Playwright) is absent, except under ``CI=true``, where that is a failure.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from pipeline.curation.sets import read_queue
from tests.factories import FactoryDataset
from tests.labeling_app.browser import (
    chromium_page,
    chromium_path,
    press_and_wait,
    streamlit_server,
    wait_ready,
)
from tests.labeling_app.conftest import store_of

REPO = Path(__file__).resolve().parents[2]
SCREENSHOT = REPO / "artifacts" / "app_screenshot.png"
LOOK_S = 0.8


def require_browser() -> None:
    missing = [what for what, ok in (("chromium", chromium_path() is not None),
                                     ("playwright", importlib.util.find_spec("playwright") is not None)) if not ok]
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{', '.join(missing)} missing with CI=true: install with `apt-get install -y chromium`")
        pytest.skip(f"{', '.join(missing)} not installed")


def _drive(page: Any, q: list[str]) -> None:
    """The key presses of a short labelling session, checking the frame shown after each."""
    shown = wait_ready(page)
    assert shown == q[0]
    for key, expected in (("n", q[1]),            # NO GO, committed, next frame
                          ("g", q[2]),            # GO
                          ("z", q[1]),            # undo: the undone frame shows again
                          ("u", q[2]),            # unsure
                          ("ArrowRight", q[3]),   # next without labelling
                          ("ArrowLeft", q[2])):   # previous without labelling
        shown, _ = press_and_wait(page, key, shown, look_s=LOOK_S)
        assert shown == expected, key
    page.wait_for_function("document.body.innerText.includes('labelled 2 of 9')")
    page.wait_for_timeout(LOOK_S * 1000)
    page.keyboard.press("g")  # a double press: the second key must not label a frame nobody saw
    page.wait_for_timeout(50)
    page.keyboard.press("g")
    page.wait_for_function("document.body.innerText.includes('labelled 3 of 9')")
    page.wait_for_timeout(1500)


@pytest.mark.browser
def test_browser_keys_label_undo_navigate(dataset: FactoryDataset, tmp_path: Path) -> None:
    require_browser()
    q = read_queue(dataset.layout, "train", "candidates")
    # a person looks LOOK_S at each frame; the app ignores label keys sooner than 600 ms after a frame is sent
    with streamlit_server(dataset.layout.root, "ann", log=tmp_path / "server.log",
                          app_args=["--min-view-ms", "600"]) as url, chromium_page() as page:
        page.goto(url)
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        try:
            _drive(page, q)
        except Exception as err:  # keep what the browser showed and what the server said
            page.screenshot(path=str(SCREENSHOT.with_name("app_failure.png")), full_page=True)
            text = page.evaluate("() => document.body.innerText")[:1500]
            raise AssertionError(f"{err}\n--- page ---\n{text}\n--- server ---\n"
                                 f"{(tmp_path / 'server.log').read_text()[-1500:]}") from err
        page.screenshot(path=str(SCREENSHOT), full_page=True)
    events = store_of(dataset).events()
    assert [(e.frame_id, e.label) for e in events] == [(q[0], "no_go"), (q[1], "go"), (q[1], "retract"),
                                                        (q[1], "unsure"), (q[2], "go")]
    assert {e.annotator for e in events} == {"ann"} and {e.queue for e in events} == {"train/candidates"}
    assert SCREENSHOT.stat().st_size > 10_000


def _outbound_ip() -> str | None:
    """This machine's address on its default route (no packet is sent); None when it has only loopback."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.255.255.255", 1))
            ip = str(s.getsockname()[0])
        except OSError:
            return None
    return None if ip.startswith("127.") else ip


@pytest.mark.browser
def test_server_binds_loopback_without_flags(dataset: FactoryDataset, tmp_path: Path) -> None:
    """Started from another directory with no flags, the app's own config binds 127.0.0.1 only."""
    if shutil.which("streamlit") is None and importlib.util.find_spec("streamlit") is None:
        pytest.skip("streamlit not installed")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    log = tmp_path / "server.log"
    with streamlit_server(dataset.layout.root, "ann", log=log, cwd=elsewhere, flags=False) as url:
        assert url.startswith("http://127.0.0.1:")
        port = int(url.rstrip("/").rsplit(":", 1)[1])
        ip = _outbound_ip()
        if ip is not None:
            with pytest.raises(OSError):
                urllib.request.urlopen(f"http://{ip}:{port}/_stcore/health", timeout=3)
        require_browser()
        with chromium_page() as page:  # the page serves (no refusal) and usage statistics are off
            page.goto(url)
            wait_ready(page)
            text = page.evaluate("() => document.body.innerText")
            assert "Refusing" not in text and "usage statistics are on" not in text
    text = log.read_text()
    assert "started on 127.0.0.1:" in text or "127.0.0.1" in text
