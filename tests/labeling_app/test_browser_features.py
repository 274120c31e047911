"""The real server and headless chromium: remapped keys, the grid view, escaped names, the Host check against DNS
rebinding, and the access token of ``--allow-remote``.

Skipped when chromium (or Playwright) is absent, except under ``CI=true``, where that is a failure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from pipeline.curation.sets import read_queue
from tests.factories import FactoryDataset
from tests.labeling_app.browser import (
    chromium_page,
    press_and_wait,
    streamlit_server,
    wait_grid,
    wait_ready,
    wait_settled,
)
from tests.labeling_app.conftest import store_of
from tests.labeling_app.test_browser import require_browser

LOOK_S = 0.8
EVIL = "[x](https://e.invalid/a)![i](https://e.invalid/i.png)"


def _text(page: Any) -> str:
    """The page's text as it reads (the invisible word joiners that stop link detection dropped)."""
    return str(page.evaluate("() => document.body.innerText")).replace("\u2060", "")


def _fail(page: Any, log: Path, err: Exception) -> AssertionError:
    return AssertionError(f"{err}\n--- page ---\n{_text(page)[:1500]}\n--- server ---\n{log.read_text()[-1500:]}")


@pytest.mark.browser
def test_browser_remapped_keys_and_grid_page(dataset: FactoryDataset, tmp_path: Path) -> None:
    require_browser()
    q = read_queue(dataset.layout, "train", "candidates")
    log = tmp_path / "server.log"
    with streamlit_server(dataset.layout.root, "ann", log=log,
                          app_args=["--min-view-ms", "300", "--keys", "go=1,no_go=0,unsure=2"]) as url, \
            chromium_page() as page:
        page.goto(url)
        try:
            shown = wait_ready(page)
            shown, _ = press_and_wait(page, "0", shown, look_s=LOOK_S)   # NO GO on the remapped key
            shown, _ = press_and_wait(page, "1", shown, look_s=LOOK_S)   # GO
            assert shown == q[2]
            page.get_by_text("grid", exact=True).click()
            cells = wait_grid(page)
            page.evaluate("() => document.activeElement && document.activeElement.blur()")  # keys skip inputs
            assert cells == q[2:9]
            page.wait_for_timeout(LOOK_S * 1000)
            page.keyboard.press("2")   # cell 2: NO GO
            page.wait_for_function("document.body.innerText.includes('1 marked, 6 GO')")
            wait_settled(page)
            page.locator(".st-key-gbtn_4 button:visible").first.click()   # a click marks cell 5
            page.wait_for_function("document.body.innerText.includes('2 marked, 5 GO')")
            wait_settled(page)
            page.wait_for_timeout(LOOK_S * 1000)
            page.keyboard.press("g")   # commit: the 7 frames left are labelled, the queue is done
            page.wait_for_function("document.body.innerText.includes('Saved the page: 5 GO, 2 NO GO')")
            wait_settled(page)
            page.keyboard.press("z")   # undo the page
            page.wait_for_function("document.body.innerText.includes('Undid the last page (7 labels)')")
            wait_grid(page)
        except Exception as err:
            raise _fail(page, log, err) from err
    events = store_of(dataset).events()
    assert [(e.frame_id, e.label) for e in events[:2]] == [(q[0], "no_go"), (q[1], "go")]
    assert [(e.frame_id, e.label) for e in events[2:9]] == [
        (f, "no_go" if i in (1, 4) else "go") for i, f in enumerate(q[2:9])]
    assert [e.label for e in events[9:]] == ["retract"] * 7
    assert set(store_of(dataset).current_for("ann")) == {q[0], q[1]}


@pytest.mark.browser
def test_browser_names_are_text_and_nothing_remote_is_fetched(dataset: FactoryDataset, tmp_path: Path) -> None:
    require_browser()
    q = read_queue(dataset.layout, "train", "candidates")
    store_of(dataset).add(q[0], "no_go", EVIL)  # the primary annotator's name is Markdown for a link and an image
    log = tmp_path / "server.log"
    with streamlit_server(dataset.layout.root, "ann", log=log) as url, chromium_page() as page:
        requested: list[str] = []
        page.on("request", lambda r: requested.append(r.url))
        page.goto(url)
        try:
            wait_ready(page)
            assert EVIL in _text(page)  # shown as the characters it is made of
            links = page.evaluate("() => [...document.querySelectorAll('a')].map(a => a.href)")
            images = page.evaluate("() => [...document.querySelectorAll('img')].map(i => i.src)")
            assert not [u for u in [*links, *images] if "e.invalid" in u]
        except Exception as err:
            raise _fail(page, log, err) from err
    assert not [u for u in requested if "e.invalid" in u]


@pytest.mark.browser
def test_browser_foreign_host_sees_nothing(dataset: FactoryDataset, tmp_path: Path) -> None:
    """DNS rebinding: a name of another site that resolves to 127.0.0.1 reaches the loopback server with its own
    Host and Origin; the page shows nothing of the dataset to it."""
    require_browser()
    first = read_queue(dataset.layout, "train", "candidates")[0]
    log = tmp_path / "server.log"
    rebind = ["--host-resolver-rules=MAP rebind.example 127.0.0.1"]
    with streamlit_server(dataset.layout.root, "ann", log=log) as url, chromium_page(args=rebind) as page:
        port = url.rstrip("/").rsplit(":", 1)[1]
        page.goto(f"http://rebind.example:{port}/")
        try:
            page.wait_for_function("document.body.innerText.includes('Refusing this request.')", timeout=60_000)
            wait_settled(page)
            text = _text(page)
            assert "rebind.example" in text and "not a loopback name" in text
            assert first not in text and "alpha" not in text and "NO GO" not in text
            assert page.evaluate("() => document.querySelectorAll('[data-testid=\"stImage\"]').length") == 0
            page.goto(url)  # the same server under its loopback name works
            assert wait_ready(page) == first
        except Exception as err:
            raise _fail(page, log, err) from err
    assert store_of(dataset).events() == []


@pytest.mark.browser
def test_browser_allow_remote_needs_the_token(dataset: FactoryDataset, tmp_path: Path) -> None:
    require_browser()
    q = read_queue(dataset.layout, "train", "candidates")
    token = "b3nch-token-of-the-browser-test"
    log = tmp_path / "server.log"
    with streamlit_server(dataset.layout.root, None, log=log,
                          app_args=["--allow-remote", "--token", token, "--min-view-ms", "300"]) as url, \
            chromium_page() as page:
        page.goto(url)
        try:
            page.wait_for_function("document.body.innerText.includes('needs its access token')", timeout=60_000)
            wait_settled(page)
            text = _text(page)
            assert q[0] not in text and "alpha" not in text and "Your name" not in text
            page.goto(f"{url}?token=wrong-{token}")
            page.wait_for_function("document.body.innerText.includes('needs its access token')", timeout=60_000)
            page.goto(f"{url}?token={token}")
            page.get_by_label("Your name (stored with each label)").fill("remote-visitor")
            page.keyboard.press("Enter")
            shown = wait_ready(page)
            assert shown == q[0]
            press_and_wait(page, "n", shown, look_s=LOOK_S)
        except Exception as err:
            raise _fail(page, log, err) from err
    ev = store_of(dataset).events()
    assert [(e.frame_id, e.label, e.annotator) for e in ev] == [(q[0], "no_go", "remote-visitor")]
