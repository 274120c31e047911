"""Atomic writers name their temporary files' owners; the sweep removes only those of dead processes."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from schemas import io as sio
from schemas.io import atomic_write_json, sweep_dead_temps, temp_owner, temp_path

REPO = Path(__file__).resolve().parents[2]

# A child that writes one file atomically and is SIGKILLed right after its temporary file is written and
# fsynced, before the rename: the window in which a kill leaves a temporary file behind, hit on purpose.
_KILL_BEFORE_RENAME = """
import os, signal, sys
from pathlib import Path
os.replace = lambda src, dst: os.kill(os.getpid(), signal.SIGKILL)
from schemas.io import atomic_write_json
atomic_write_json(Path(sys.argv[1]), {"a": 1})
"""


def _killed_writer(target: Path) -> Path:
    proc = subprocess.run([sys.executable, "-c", _KILL_BEFORE_RENAME, str(target)], cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, check=False)
    assert proc.returncode == -9
    left = [p for p in target.parent.iterdir() if p.name.endswith(".tmp")]
    assert len(left) == 1, left
    return left[0]


def test_temp_name_names_host_pid_and_start_time(tmp_path: Path) -> None:
    tmp = temp_path(tmp_path / "dataset.json")
    assert tmp.parent == tmp_path and tmp.name.startswith(".dataset.json.") and tmp.name.endswith(".tmp")
    owner = temp_owner(tmp.name)
    assert owner is not None and owner.pid == os.getpid()
    assert sio.owner_alive(owner) is True
    assert temp_path(tmp_path / "x") != temp_path(tmp_path / "x")  # unique per call (threads share a pid)
    assert temp_owner(".dataset.json.abc123.tmp") is None  # an ownerless (old-style) name


def test_kill_after_the_temporary_write_leaves_an_owned_file_the_sweep_removes(tmp_path: Path) -> None:
    target = tmp_path / "ds" / "dataset.json"
    left = _killed_writer(target)
    assert not target.exists()
    owner = temp_owner(left.name)
    assert owner is not None and sio.owner_alive(owner) is False
    swept = sweep_dead_temps(tmp_path)
    assert swept.removed == (left,) and not left.exists()


def test_sweep_keeps_temporary_files_of_live_writers_and_other_hosts(tmp_path: Path) -> None:
    (tmp_path / "images" / "r").mkdir(parents=True)
    mine = temp_path(tmp_path / "images" / "r" / "1_front.png")  # this (live) process
    mine.write_bytes(b"half")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        time.sleep(0.1)
        live = tmp_path / f".recordings.parquet.{sio._host()}.{sleeper.pid}-{sio._start_time(sleeper.pid)}.0a1b2c3d.tmp"
        live.write_bytes(b"half")
        foreign = tmp_path / ".split.json.otherhost.1-1.0a1b2c3d.tmp"
        foreign.write_bytes(b"half")
        reused = tmp_path / f".x.parquet.{sio._host()}.{os.getpid()}-1.0a1b2c3d.tmp"  # our pid, another start
        reused.write_bytes(b"half")
        swept = sweep_dead_temps(tmp_path)
        assert mine.exists() and live.exists() and foreign.exists()
        assert swept.kept_foreign == 1 and swept.kept_live == 2
        assert not reused.exists(), "a reused pid is not the owner"
    finally:
        sleeper.kill()
        sleeper.wait()
    assert sweep_dead_temps(tmp_path).removed == (live,)
    assert mine.exists() and foreign.exists()


def test_ownerless_temporary_files_go_once_old(tmp_path: Path) -> None:
    old = tmp_path / ".dataset.json.k3j2h1.tmp"
    new = tmp_path / ".recordings.parquet.q9w8e7.tmp"
    for p in (old, new):
        p.write_bytes(b"half")
    past = time.time() - sio.OWNERLESS_MAX_AGE_S - 5
    os.utime(old, (past, past))
    assert sweep_dead_temps(tmp_path).removed == (old,)
    assert new.exists()


def test_atomic_write_replaces_whole_and_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "a.json"
    atomic_write_json(target, {"v": 1})
    atomic_write_json(target, {"v": 2})
    assert target.read_text().strip().endswith("}") and '"v": 2' in target.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_REWRITER = """
import sys, time
from pathlib import Path
import pyarrow as pa
from schemas.io import write_parquet
from schemas.tables import LABEL_EXPORT
path, stop = Path(sys.argv[1]), time.monotonic() + float(sys.argv[2])
k = 0
while time.monotonic() < stop:
    n = 1 + (k * 37) % 400
    rows = [{"event_id": i, "frame_id": f"r:{i}:front", "label": "go", "annotator": "ann",
             "labeled_at": "2026-01-01T00:00:00+00:00", "source": "app", "queue": None} for i in range(n)]
    write_parquet(LABEL_EXPORT, LABEL_EXPORT.from_rows(rows, path), path)
    k += 1
"""


def test_a_reader_never_mixes_two_versions_of_a_file_being_replaced(tmp_path: Path) -> None:
    """Readers run unlocked beside writers that rename new versions over the file (recordings.parquet): each read
    goes through one handle, so it sees one whole version (two opens could pair one footer with other pages)."""
    from schemas.io import read_parquet
    from schemas.tables import LABEL_EXPORT

    path = tmp_path / "t.parquet"
    # the writer runs until stopped (at most 120 s); the reader stops once it has read enough while versions
    # changed under it, so a busy machine makes the test slower, never a failure
    writer = subprocess.Popen([sys.executable, "-c", _REWRITER, str(path), "120"], cwd=REPO,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        deadline = time.monotonic() + 60
        while not path.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        reads, versions = 0, set()
        while writer.poll() is None and time.monotonic() < deadline and (reads < 200 or len(versions) < 10):
            table = read_parquet(LABEL_EXPORT, path)
            assert table.column("frame_id").to_pylist()[-1] == f"r:{table.num_rows - 1}:front"
            reads += 1
            versions.add(table.num_rows)
        still_writing = writer.poll() is None
    finally:
        writer.kill()
        writer.wait()
    assert still_writing, "the writer stopped before the reads were done"
    assert reads >= 200 and len(versions) >= 10, (reads, len(versions))


# Importing schemas.io with os.umask wrapped: a call that sets the umask, even for an instant, is recorded.
_UMASK_WATCH = """
import os, sys
calls = []
real = os.umask
os.umask = lambda mask: calls.append(mask) or real(mask)
real(0o027)
import schemas.io as sio
print(calls, oct(sio._FILE_MODE), oct(sio._umask(sio.Path(sys.argv[1]))))
"""


def test_the_umask_is_read_without_ever_being_changed(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-c", _UMASK_WATCH, str(tmp_path / "no-proc-status")], cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, check=True, capture_output=True, text=True)
    _, mode, fallback = proc.stdout.split()[-3:]
    assert proc.stdout.startswith("[] "), proc.stdout  # os.umask(0) at import gave a racing thread 0666 files
    assert (mode, fallback) == ("0o640", "0o27")  # from /proc/self/status, and from a probe file without it
