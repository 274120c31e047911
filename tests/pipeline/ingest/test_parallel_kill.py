"""SIGKILL the worker processes and the driver of `ingest --jobs 2`: only whole files are visible, a killed worker
fails its own source alone, and a re-run sweeps what the dead left and resumes to the dataset of a sequential run.

Like ``test_kill_resume``, every test here runs beside a CPU-bound process (``tests.cpuload``).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.dataset.manifest import read_recordings
from schemas.io import owner_alive, temp_owner
from schemas.layout import DatasetLayout
from tests.cpuload import cpu_load
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import frames_of
from tests.pipeline.ingest.test_kill_resume import _check_consistent

REPO = Path(__file__).resolve().parents[3]
pytestmark = pytest.mark.usefixtures("cpu_load")
__all__ = ["cpu_load"]  # the fixture, imported for pytest

# Loaded into every process of the ingest (the driver, the workers' forkserver and so the workers) through
# PYTHONPATH: os.replace SIGKILLs the process about to rename the first temporary file whose final name matches,
# right after that file was written: the one window in which a kill leaves a temporary file behind.
_SITECUSTOMIZE = """
import os, signal
pattern = os.environ.get("GONOGO_TEST_KILL_AT_RENAME")
if pattern:
    real = os.replace
    def replace(src, dst):
        name = os.fspath(dst)
        if (name.endswith(pattern) if not pattern.startswith("/")
                else pattern in name and name.endswith(".parquet")):
            os.kill(os.getpid(), signal.SIGKILL)
        return real(src, dst)
    os.replace = replace
pace = os.environ.get("GONOGO_TEST_SLOW_RENAME")
if pace:  # a slow disk: every file's final rename takes this long, so the workers work for seconds
    import time
    slow = os.replace
    def paced(src, dst):
        time.sleep(float(pace))
        return slow(src, dst)
    os.replace = paced
"""


def _cmd(sources: list[Path], dataset: Path, *extra: str) -> list[str]:
    return [sys.executable, "-c", "from pipeline.cli import app; app()", "ingest", *map(str, sources),
            "--dataset", str(dataset), *extra]


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), **extra}


def _three_logs(root: Path, n_frames: int) -> tuple[list[Path], Path]:
    """Three logs in two buildings, and their dataset ingested one after another (the reference)."""
    sources = [write_log(root / "logs" / ("alpha", "beta")[i % 2] / f"k{i}.bag", "rosbag1", n_frames=n_frames,
                         width=320, height=240, seed=i, t0_ns=1_700_000_000_000_000_000 + i * 10**12).path
               for i in range(3)]
    done = subprocess.run(_cmd(sources, root / "ref", "--jobs", "1"), cwd=REPO, env=_env(), capture_output=True,
                          text=True, check=False)
    assert done.returncode == 0, done.stderr
    return sources, root / "ref"


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], Path]:
    return _three_logs(tmp_path_factory.mktemp("jobs_kill"), 100)


def _assert_resumes_to_reference(sources: list[Path], ds: Path, ref: Path) -> None:
    """A plain re-run (``--jobs 2``) sweeps every temporary file and completes the dataset of the reference."""
    done = subprocess.run(_cmd(sources, ds, "--jobs", "2"), cwd=REPO, env=_env(), capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert not list(ds.rglob(".*.tmp"))
    assert _check_consistent(ds) == 3
    want = [(r["frame_id"], r["auto_label"], r["image_path"]) for r in frames_of(ref, flipped=None)]
    assert [(r["frame_id"], r["auto_label"], r["image_path"]) for r in frames_of(ds, flipped=None)] == want
    for rel in {w[2] for w in want}:
        assert (ds / rel).read_bytes() == (ref / rel).read_bytes()
    assert read_recordings(DatasetLayout(ds)).num_rows == 3


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (children first), from /proc."""
    parents: dict[int, int] = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                stat = Path(entry.path, "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat[stat.rindex(")") + 2:].split()[1])
    out, frontier = [], [pid]
    while frontier:
        kids = [p for p, pp in parents.items() if pp in frontier]
        out += kids
        frontier = kids
    return out


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, dead but not yet reaped, is not running)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].split()[0] != "Z"


def _workers(driver: int) -> list[int]:
    """The ingest's worker processes: the children of its forkserver."""
    found = []
    for pid in _descendants(driver):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"forkserver" in cmdline:
            found += _descendants(pid)
    return found


@pytest.mark.parametrize("pattern", [".png", "/frames/", "recordings.parquet"])
def test_jobs_kill_right_after_a_temporary_write_then_rerun_sweeps_it(
        logs: tuple[list[Path], Path], tmp_path: Path, pattern: str) -> None:
    sources, ref = logs
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_SITECUSTOMIZE)
    ds = tmp_path / "ds"
    env = {**_env(GONOGO_TEST_KILL_AT_RENAME=pattern), "PYTHONPATH": f"{hook}{os.pathsep}{REPO}"}
    killed = subprocess.run(_cmd(sources, ds, "--jobs", "2"), cwd=REPO, env=env, capture_output=True, text=True,
                            check=False)
    if pattern == "recordings.parquet":  # the driver's own commit: the driver dies, and its workers with it
        assert killed.returncode == -9, killed.stderr
    else:  # every worker dies at its first such rename; the driver reports each of their sources and goes on
        assert killed.returncode == 1, killed.stderr
        lines = [ln for ln in killed.stderr.splitlines() if ln.startswith("error: ")]
        assert len(lines) == 3 and all("its worker process was killed by SIGKILL" in ln for ln in lines), lines
        assert "re-run the same command to resume" in lines[0]
        assert read_recordings(DatasetLayout(ds)).num_rows == 0
    left = list(ds.rglob(".*.tmp"))
    assert left, "the window was not hit"
    owners = {temp_owner(p.name) for p in left}
    assert None not in owners and all(o is not None and o.pid != os.getpid() for o in owners)
    deadline = time.monotonic() + 5  # workers of a killed driver kill themselves the moment it is gone
    while any(owner_alive(o) for o in owners if o is not None) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(owner_alive(o) for o in owners if o is not None)
    _check_consistent(ds)
    _assert_resumes_to_reference(sources, ds, ref)


def test_jobs_a_killed_worker_fails_its_source_alone(logs: tuple[list[Path], Path], tmp_path: Path) -> None:
    sources, ref = logs
    ds = tmp_path / "ds"
    proc = subprocess.Popen(_cmd(sources, ds, "--jobs", "2"), cwd=REPO, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    victim = None
    deadline = time.monotonic() + 120
    while victim is None and proc.poll() is None and time.monotonic() < deadline:
        images = ds / "images"
        if images.exists() and any(images.rglob("*.png")):  # a worker is writing its images
            victim = next(iter(_workers(proc.pid)), None)
        time.sleep(0.01)
    assert victim is not None, "no worker was seen at work"
    os.kill(victim, signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1 and "its ingest stopped before it finished (its worker process was killed by " \
           "SIGKILL)" in lines[0], err
    assert "summary: 2 ingested, 1 failed; " in out
    assert read_recordings(DatasetLayout(ds)).num_rows == 2
    _check_consistent(ds)
    _assert_resumes_to_reference(sources, ds, ref)


@pytest.mark.slow
def test_jobs_sigkill_workers_and_driver_at_random_moments_then_resume(logs: tuple[list[Path], Path],
                                                                       tmp_path: Path) -> None:
    sources, ref = logs
    ds = tmp_path / "ds"
    # the workers of these small logs would be done in about half a second, less than a kill's random delay: each
    # rename is paced (a slow disk) so that they work for seconds and a kill lands at a random moment of the work
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_SITECUSTOMIZE)
    env = {**_env(GONOGO_TEST_SLOW_RENAME="0.05"), "PYTHONPATH": f"{hook}{os.pathsep}{REPO}"}
    start = time.monotonic()
    first = subprocess.run(_cmd(sources, tmp_path / "timing", "--jobs", "2"), cwd=REPO, env=env,
                           capture_output=True, text=True, check=False)
    full = time.monotonic() - start
    assert first.returncode == 0, first.stderr
    rng = random.Random(11)
    kills = {"driver": 0, "worker": 0}
    for attempt, size in enumerate((96, 112, 80, 120, 88, 104)):
        # another image size every time: every attempt has the whole ingest to do (a size seen before would find
        # some of its recordings already done and could finish before the kill)
        proc = subprocess.Popen(_cmd(sources, ds, "--jobs", "2", "--image-size", str(size)), cwd=REPO, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        workers: list[int] = []
        if attempt % 2 == 0:  # a worker, at a random moment of its work
            deadline = time.monotonic() + 2 * full
            while not _workers(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(rng.uniform(0.0, min(1.0, full * 0.3)))
            while not workers and proc.poll() is None and time.monotonic() < deadline:
                workers = _workers(proc.pid)  # between two sources a worker is still there; look again if not
                time.sleep(0.01)
        else:  # the driver, at a random moment of the whole ingest
            time.sleep(rng.uniform(0.25, full * 0.9))
            workers = _workers(proc.pid)
        victim = rng.choice(workers) if workers and attempt % 2 == 0 else proc.pid
        if proc.poll() is None:
            os.kill(victim, signal.SIGKILL)
            kills["driver" if victim == proc.pid else "worker"] += 1
        proc.wait()
        if victim == proc.pid:  # a driver killed: its workers follow at once
            deadline = time.monotonic() + 5
            while [p for p in workers if _alive(p)] and time.monotonic() < deadline:
                time.sleep(0.05)
            assert not [p for p in workers if _alive(p)], "a worker outlived its driver"
        _check_consistent(ds)
    assert kills["worker"] >= 2 and kills["driver"] + kills["worker"] >= 5, kills
    _assert_resumes_to_reference(sources, ds, ref)
