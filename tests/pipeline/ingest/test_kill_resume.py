"""SIGKILL an ingest at random moments: no partial part is ever visible, and a re-run completes it.

Every test here runs beside a CPU-bound process (``tests.cpuload``: one spinning Python process), so that the
kills land as they would on a busy machine.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline.dataset.manifest import read_recordings
from schemas.io import read_parquet, temp_owner
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES
from tests.cpuload import cpu_load
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import frames_of

REPO = Path(__file__).resolve().parents[3]
KILLS = 12
pytestmark = pytest.mark.usefixtures("cpu_load")
__all__ = ["cpu_load"]  # the fixture, imported for pytest


def _ingest_cmd(sources: list[Path], dataset: Path, *extra: str) -> list[str]:
    """The ingest CLI in a child, one source after another in that one process (``--jobs 1``: the kill-at-rename
    hook below patches that process; ``test_parallel_kill`` kills worker processes and drivers of ``--jobs 2``)."""
    return [sys.executable, "-c", "from pipeline.cli import app; app()", "ingest", *map(str, sources),
            "--dataset", str(dataset), "--jobs", "1", *extra]


def _check_consistent(dataset: Path) -> int:
    """Everything visible is whole: parts validate, their images exist, recorded parts exist. Returns #parts."""
    layout = DatasetLayout(dataset)
    parts = sorted(layout.frames_dir.glob("*.parquet")) if layout.frames_dir.exists() else []
    for part in parts:
        table = read_parquet(FRAMES, part)  # validates the schema; a half-written file would not parse
        assert table.num_rows > 0
        assert pq.ParquetFile(part).metadata.num_rows == table.num_rows
        for rel in set(table.column("image_path").to_pylist()):
            assert (dataset / rel).stat().st_size > 0, rel
    if layout.recordings.exists():
        for row in read_recordings(layout).to_pylist():
            assert layout.frames_part(row["recording_id"]).exists()
    return len(parts)


def test_ingest_sigkill_at_random_moments_then_resume(tmp_path: Path) -> None:
    sources = [
        write_log(tmp_path / "logs" / "alpha" / f"run{i}.bag", "rosbag1", n_frames=450, width=320, height=240,
                  seed=i, t0_ns=1_700_000_000_000_000_000 + i * 10**12).path
        for i in range(2)
    ]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    start = time.monotonic()
    ref = subprocess.run(_ingest_cmd(sources, tmp_path / "ref"), cwd=REPO, env=env, capture_output=True, text=True,
                         check=False)
    full = time.monotonic() - start
    assert ref.returncode == 0, ref.stderr
    rng = random.Random(7)
    ds = tmp_path / "ds"
    killed = 0
    for attempt in range(KILLS):
        # alternate the image size, so that every attempt has a whole ingest to do (and replaces a recording
        # in place) even when the previous one got to finish
        extra = ("--image-size", "96") if attempt % 2 else ()
        proc = subprocess.Popen(_ingest_cmd(sources, ds, *extra), cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.25, full * 0.9))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            killed += 1
        proc.wait()
        _check_consistent(ds)
    assert killed >= 10
    done = subprocess.run(_ingest_cmd(sources, ds), cwd=REPO, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert _check_consistent(ds) == 2
    got = [(r["frame_id"], r["auto_label"], r["image_path"]) for r in frames_of(ds, flipped=None)]
    want = [(r["frame_id"], r["auto_label"], r["image_path"]) for r in frames_of(tmp_path / "ref", flipped=None)]
    assert got == want
    layout = DatasetLayout(ds)
    leftovers = list(ds.rglob(".*.tmp"))
    assert not leftovers, leftovers
    for rel in {w[2] for w in want}:
        assert (ds / rel).read_bytes() == (tmp_path / "ref" / rel).read_bytes()
    assert read_recordings(layout).num_rows == 2


def test_ingest_two_processes_into_one_dataset_keep_every_row(tmp_path: Path) -> None:
    logs = [write_log(tmp_path / "logs" / f"b{i % 2}" / f"r{i}.bag", "rosbag1", n_frames=30, width=160, height=120,
                      t0_ns=1_700_000_000_000_000_000 + i * 10**12).path for i in range(6)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [subprocess.Popen(_ingest_cmd(logs[k::2], tmp_path / "ds"), cwd=REPO, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for k in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    recs = read_recordings(DatasetLayout(tmp_path / "ds")).to_pylist()
    assert sorted(r["name"] for r in recs) == sorted(p.name for p in logs)
    assert _check_consistent(tmp_path / "ds") == 6


# The ingest CLI in a child whose os.replace SIGKILLs the process when it is about to rename the first temporary
# file whose final name matches: the kill lands right after that temporary file was written (and fsynced), the
# one window in which a kill leaves a temporary file behind; hit on purpose, not by luck.
_KILL_AT_RENAME = """
import os, signal, sys
real, pattern = os.replace, sys.argv.pop(1)
def replace(src, dst):
    name = os.fspath(dst)
    if (name.endswith(pattern) if not pattern.startswith("/") else pattern in name and name.endswith(".parquet")):
        os.kill(os.getpid(), signal.SIGKILL)
    return real(src, dst)
os.replace = replace
from pipeline.cli import app
app()
"""


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], Path]:
    root = tmp_path_factory.mktemp("window")
    sources = [write_log(root / "logs" / "alpha" / f"w{i}.bag", "rosbag1", n_frames=60, width=160, height=120,
                         seed=i, t0_ns=1_700_000_000_000_000_000 + i * 10**12).path for i in range(2)]
    ref = root / "ref"
    done = subprocess.run(_ingest_cmd(sources, ref), cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    return sources, ref


@pytest.mark.parametrize("pattern", ["dataset.json", ".png", "/frames/", "recordings.parquet"])
def test_kill_right_after_a_temporary_write_then_rerun_sweeps_it(
        two_logs: tuple[list[Path], Path], tmp_path: Path, pattern: str) -> None:
    sources, ref = two_logs
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    ds = tmp_path / "ds"
    cmd = _ingest_cmd(sources, ds)
    killed = subprocess.run([cmd[0], "-c", _KILL_AT_RENAME, pattern, *cmd[3:]], cwd=REPO, env=env,
                            capture_output=True, text=True, check=False)
    assert killed.returncode == -9, killed.stderr
    left = list(ds.rglob(".*.tmp"))
    # the window was hit: a temporary file named for its dead owner (two for PNGs, which two threads write)
    assert 1 <= len(left) <= (2 if pattern == ".png" else 1), left
    owners = {temp_owner(p.name) for p in left}
    assert len(owners) == 1 and None not in owners and next(iter(owners)).pid != os.getpid()  # type: ignore[union-attr]
    _check_consistent(ds)
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert not list(ds.rglob(".*.tmp"))
    assert _check_consistent(ds) == 2
    got = [(r["frame_id"], r["auto_label"], r["image_path"]) for r in frames_of(ds, flipped=None)]
    assert got == [(r["frame_id"], r["auto_label"], r["image_path"]) for r in frames_of(ref, flipped=None)]
