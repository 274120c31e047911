"""Drive the real labelling app: a ``streamlit run`` server in a subprocess and headless Debian chromium.

Shared by ``test_browser.py`` and ``benchmarks/bench_app_latency.py``.
"""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

APP_DIR = Path(__file__).resolve().parents[2] / "labeling_app"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
START_TIMEOUT_S = 60.0
# the main image's caption ends like this; the JS below finds the frame shown and whether its pixels are in
MAIN_CAPTION = "px shown"
SHOWN_JS = """() => {
  const caps = [...document.querySelectorAll('[data-testid="stImageCaption"], [data-testid="caption"]')]
    .filter(c => c.innerText.includes('MAIN_CAPTION'));
  if (caps.length !== 1) return null;
  const box = caps[0].closest('[data-testid="stImage"]') || caps[0].parentElement;
  const img = box ? box.querySelector('img') : null;
  if (!img || !img.complete || img.naturalWidth === 0) return null;
  return caps[0].innerText.split(' ')[0];
}""".replace("MAIN_CAPTION", MAIN_CAPTION)


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def streamlit_command(dataset: Path, annotator: str | None, port: int, *, flags: bool = True,
                      app_args: Sequence[str] = ()) -> list[str]:
    """``streamlit run labeling_app`` with the documented safe flags (``flags=False``: rely on the app's config);
    ``annotator`` None: the page asks for a name."""
    cmd = [sys.executable, "-m", "streamlit", "run", str(APP_DIR), "--server.port", str(port),
           "--server.fileWatcherType", "none"]
    if flags:
        cmd += ["--server.headless", "true", "--browser.gatherUsageStats", "false", "--server.address", "127.0.0.1"]
    who = ["--annotator", annotator] if annotator is not None else []
    return [*cmd, "--", "--dataset", str(dataset), *who, *app_args]


@contextlib.contextmanager
def streamlit_server(dataset: Path, annotator: str | None, *, log: Path, cwd: Path | None = None, flags: bool = True,
                     app_args: Sequence[str] = ()) -> Iterator[str]:
    """Start the app, wait for ``/_stcore/health``, yield its URL; stop it (by its own pid) afterwards."""
    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    with log.open("wb") as out:
        proc = subprocess.Popen(streamlit_command(dataset, annotator, port, flags=flags, app_args=app_args),
                                stdout=out, stderr=subprocess.STDOUT, cwd=cwd or tempfile.gettempdir())
        try:
            deadline = time.monotonic() + START_TIMEOUT_S
            while True:
                if proc.poll() is not None:
                    raise RuntimeError(f"streamlit exited with {proc.returncode}: {log.read_text()[-2000:]}")
                try:
                    with urllib.request.urlopen(url + "_stcore/health", timeout=2) as r:
                        if r.read().strip() == b"ok":
                            break
                except OSError:
                    pass
                if time.monotonic() > deadline:
                    raise RuntimeError(f"streamlit did not start within {START_TIMEOUT_S:.0f} s: "
                                       f"{log.read_text()[-2000:]}")
                time.sleep(0.2)
            yield url
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


@contextlib.contextmanager
def chromium_page(width: int = 1400, height: int = 1100, args: Sequence[str] = ()) -> Iterator[Any]:
    """A Playwright page in the system chromium (fresh profile, no network chatter; ``args``: more flags)."""
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    if exe is None:
        raise RuntimeError("chromium not installed (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="gonogo-chromium-") as profile, sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=exe, headless=True,
                                                   args=[*CHROMIUM_ARGS, *args],
                                                   viewport={"width": width, "height": height})
        try:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            yield page
        finally:
            ctx.close()


SETTLED_JS = """() => {
  const app = document.querySelector('[data-testid="stApp"]');
  return !!app && app.getAttribute('data-test-script-state') === 'notRunning'
    && document.querySelectorAll('[data-stale="true"]').length === 0;
}"""


def wait_settled(page: Any, timeout_ms: int = 30_000) -> None:
    """Wait until no run is in progress and the page holds no stale element (everything is rendered)."""
    page.wait_for_function(SETTLED_JS, timeout=timeout_ms)


def wait_ready(page: Any, timeout_ms: int = 60_000) -> str:
    """Wait until the main frame's image is shown and the script run finished; returns the frame id shown."""
    page.wait_for_function(SHOWN_JS, timeout=timeout_ms)
    wait_settled(page, timeout_ms)
    return str(page.evaluate(SHOWN_JS))


def press_and_wait(page: Any, key: str, before: str, timeout_ms: int = 30_000,
                   look_s: float = 0.45) -> tuple[str, float]:
    """Press ``key`` and wait for another frame's image to be fully shown; returns (frame id, seconds).

    ``look_s`` first: a person looks at a frame before pressing (the app ignores label keys pressed sooner than
    its ``--min-view-ms``). The time stops when the next image is on screen; the call returns once the run has
    finished rendering.
    """
    time.sleep(look_s)
    t0 = time.perf_counter()
    page.keyboard.press(key)
    handle = page.wait_for_function(
        f"() => {{ const f = ({SHOWN_JS})(); return f && f !== {before!r} ? f : null; }}", timeout=timeout_ms)
    dt = time.perf_counter() - t0
    wait_settled(page, timeout_ms)
    return str(handle.json_value()), dt


# the grid view's cells: their images' alt texts (the frame ids) once every image of the page is in
GRID_JS = """() => {
  const imgs = [...document.querySelectorAll('[class*="st-key-gcell_"] img')];
  if (!imgs.length || imgs.some(i => !i.complete || i.naturalWidth === 0)) return null;
  return imgs.map(i => i.getAttribute('alt')).join(' ');
}"""


def wait_grid(page: Any, timeout_ms: int = 60_000) -> list[str]:
    """Wait until a grid page is fully shown; returns its frame ids in cell order."""
    page.wait_for_function(GRID_JS, timeout=timeout_ms)
    wait_settled(page, timeout_ms)
    return str(page.wait_for_function(GRID_JS, timeout=timeout_ms).json_value()).split(" ")


def commit_and_wait(page: Any, key: str, before: list[str], timeout_ms: int = 30_000) -> tuple[list[str], float]:
    """Press the commit key and wait for the next page's images; returns (its frame ids, seconds)."""
    t0 = time.perf_counter()
    page.keyboard.press(key)
    handle = page.wait_for_function(
        f"() => {{ const f = ({GRID_JS})(); return f && f !== {' '.join(before)!r} ? f : null; }}",
        timeout=timeout_ms)
    dt = time.perf_counter() - t0
    wait_settled(page, timeout_ms)
    return str(handle.json_value()).split(" "), dt
