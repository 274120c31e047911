"""The label store: append-only events, current labels, undo, concurrency and kills (real SQLite, real processes)."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pipeline.errors import LabelError
from pipeline.labels.store import LabelStore, unflipped_id
from tests.cpuload import cpu_load  # noqa: F401  (a fixture)

REPO = Path(__file__).resolve().parents[3]


def test_unflipped_id_strips_flip_suffix() -> None:
    assert unflipped_id("r:1:front:flip") == "r:1:front"
    assert unflipped_id("r:1:front") == "r:1:front"


def test_store_is_wal_with_declared_table(tmp_path: Path) -> None:
    LabelStore(tmp_path / "labels.sqlite")
    con = sqlite3.connect(tmp_path / "labels.sqlite")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    cols = [r[1] for r in con.execute("PRAGMA table_info(label_events)")]
    assert cols == ["event_id", "frame_id", "label", "annotator", "labeled_at", "source", "queue"]
    assert con.execute("PRAGMA user_version").fetchone()[0] == 2


def test_a_version_1_store_is_migrated_with_every_event_and_takes_reattach_events(tmp_path: Path) -> None:
    path = tmp_path / "labels.sqlite"
    con = sqlite3.connect(path)
    con.execute("""CREATE TABLE label_events (
      event_id INTEGER PRIMARY KEY AUTOINCREMENT,
      frame_id TEXT NOT NULL,
      label TEXT NOT NULL CHECK (label IN ('go', 'no_go', 'unsure', 'retract')),
      annotator TEXT NOT NULL,
      labeled_at TEXT NOT NULL,
      source TEXT NOT NULL CHECK (source IN ('app', 'import')),
      queue TEXT)""")
    con.execute("INSERT INTO label_events (frame_id, label, annotator, labeled_at, source, queue) VALUES "
                "('r:1:front', 'go', 'ann', '2026-01-01T00:00:00+00:00', 'app', 'train/candidates'), "
                "('r:2:front', 'no_go', 'ann', '2026-01-01T00:00:01+00:00', 'import', NULL)")
    con.execute("PRAGMA user_version = 1")
    con.commit()
    con.close()
    store = LabelStore(path)
    events = store.events()
    assert [(e.event_id, e.frame_id, e.label, e.source, e.queue) for e in events] == [
        (1, "r:1:front", "go", "app", "train/candidates"), (2, "r:2:front", "no_go", "import", None)]
    moved = store.add("r:3:front", "go", "ann", source="reattach")
    assert moved.event_id == 3 and moved.source == "reattach"
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA user_version").fetchone()[0] == 2
    assert con.execute("SELECT COUNT(*) FROM sqlite_master WHERE name = 'label_events_v1'").fetchone()[0] == 0


def test_add_normalises_flipped_ids_and_current_is_latest_per_annotator(tmp_path: Path) -> None:
    store = LabelStore(tmp_path / "labels.sqlite")
    first = store.add("r:1:front:flip", "go", "ann")
    assert first.frame_id == "r:1:front" and first.source == "app" and first.labeled_at.endswith("+00:00")
    store.add("r:1:front", "no_go", "ann", queue="train/candidates")
    store.add("r:1:front", "unsure", "bob")
    store.add("r:2:front", "go", "ann")
    cur = store.current_for("ann")
    assert {f: e.label for f, e in cur.items()} == {"r:1:front": "no_go", "r:2:front": "go"}
    assert cur["r:1:front"].queue == "train/candidates"
    assert store.current_for("bob")["r:1:front"].label == "unsure"
    assert len(store.current()) == 3
    assert store.annotators() == ["ann", "bob"]
    # append-only: every event is still in the log, in order
    assert [e.label for e in store.events()] == ["go", "no_go", "unsure", "go"]


def test_undo_last_writes_retract_and_walks_back(tmp_path: Path) -> None:
    store = LabelStore(tmp_path / "labels.sqlite")
    store.add("a", "go", "ann", queue="train/candidates")
    store.add("b", "no_go", "ann", queue="train/positives")
    store.add("c", "no_go", "ann", queue="train/candidates")
    store.add("x", "go", "bob", queue="train/candidates")
    undone = store.undo_last("ann", queue="train/candidates")
    assert undone is not None and undone.frame_id == "c"
    assert set(store.current_for("ann")) == {"a", "b"}
    assert store.undo_last("ann").frame_id == "b"  # type: ignore[union-attr]
    assert store.undo_last("ann").frame_id == "a"  # type: ignore[union-attr]
    assert store.undo_last("ann") is None
    assert set(store.current_for("bob")) == {"x"}  # other annotators untouched
    labels = [e.label for e in store.events()]
    assert labels.count("retract") == 3 and len(labels) == 7


def test_retract_then_relabel_counts_the_new_label(tmp_path: Path) -> None:
    store = LabelStore(tmp_path / "labels.sqlite")
    store.add("a", "go", "ann")
    store.add("a", "retract", "ann")
    assert store.current_for("ann") == {}
    store.add("a", "no_go", "ann")
    assert store.current_for("ann")["a"].label == "no_go"


def test_add_refuses_bad_label_and_empty_annotator(tmp_path: Path) -> None:
    store = LabelStore(tmp_path / "labels.sqlite")
    with pytest.raises(LabelError, match="not a label"):
        store.add("a", "maybe", "ann")
    with pytest.raises(LabelError, match="empty annotator"):
        store.add("a", "go", "  ")
    assert store.count() == 0


def test_add_many_is_all_or_nothing(tmp_path: Path) -> None:
    store = LabelStore(tmp_path / "labels.sqlite")
    assert store.add_many([("a", "go"), ("b:flip", "no_go")], "ann") == 2
    with pytest.raises(LabelError, match="nothing written"):
        store.add_many([("c", "go"), ("d", "nogo")], "ann")
    assert {e.frame_id: e.source for e in store.events()} == {"a": "import", "b": "import"}


def test_store_refuses_newer_version(tmp_path: Path) -> None:
    path = tmp_path / "labels.sqlite"
    LabelStore(path)
    con = sqlite3.connect(path)
    con.execute("PRAGMA user_version = 99")
    con.commit()
    con.close()
    with pytest.raises(LabelError, match="newer"):
        LabelStore(path)


WRITER = textwrap.dedent("""
    import sys
    from pathlib import Path
    from pipeline.labels.store import LabelStore
    path, who, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    store = LabelStore(path)
    for i in range(n):
        e = store.add(f"{who}:{i}:front", "go" if i % 3 else "no_go", who, queue="train/candidates")
        print(e.event_id, flush=True)
""")


def _spawn(path: Path, who: str, n: int) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", WRITER, str(path), who, str(n)], cwd=REPO,
                            stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})


def test_concurrent_writer_processes_lose_no_label(tmp_path: Path) -> None:
    path = tmp_path / "labels.sqlite"
    writers, per_writer = 4, 500
    procs = [_spawn(path, f"w{k}", per_writer) for k in range(writers)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert [p.returncode for p in procs] == [0] * writers
    store = LabelStore(path)
    events = store.events()
    assert len(events) == writers * per_writer
    assert len({e.event_id for e in events}) == len(events)
    for k in range(writers):
        mine = store.current_for(f"w{k}")
        assert set(mine) == {f"w{k}:{i}:front" for i in range(per_writer)}
        assert len(outs[k].split()) == per_writer  # every add returned its event
    assert store.integrity_check() == "ok"


@pytest.mark.usefixtures("cpu_load")  # beside a CPU-bound process (tests.cpuload)
def test_sigkill_mid_write_loses_at_most_the_inflight_label(tmp_path: Path) -> None:
    path = tmp_path / "labels.sqlite"
    total_committed = 0
    for round_ in range(3):
        proc = _spawn(path, f"k{round_}", 100_000)
        assert proc.stdout is not None
        reported = 0
        while reported < 100:  # let it commit a good number of labels, then kill it mid-stream
            line = proc.stdout.readline()
            assert line, "writer died early"
            reported += 1
        os.kill(proc.pid, signal.SIGKILL)
        rest = proc.stdout.read()
        proc.wait(timeout=30)
        assert proc.returncode == -signal.SIGKILL
        reported += len(rest.split())
        store = LabelStore(path)
        assert store.integrity_check() == "ok"
        in_store = len(store.current_for(f"k{round_}"))
        # every label the writer saw committed is there; at most the one being written when killed is not
        # (and at most one more than reported: committed, killed before it could print)
        assert reported <= in_store <= reported + 1
        total_committed += in_store
    store = LabelStore(path)
    assert store.count() == total_committed
    # the store is fully usable after the kills
    store.add("after:kill", "go", "ann")
    assert store.current_for("ann")["after:kill"].label == "go"


def test_sigkill_during_a_large_batch_commits_all_or_nothing(tmp_path: Path) -> None:
    path = tmp_path / "labels.sqlite"
    LabelStore(path).add("seed", "go", "ann")
    script = textwrap.dedent("""
        import sys
        from pathlib import Path
        from pipeline.labels.store import LabelStore
        store = LabelStore(Path(sys.argv[1]))
        while True:
            store.add_many(((f"b:{i}", "go") for i in range(20000)), "batch")
            print("committed", flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script, str(path)], cwd=REPO, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.stdout is not None and proc.stdout.readline().strip() == "committed"
    time.sleep(0.05)  # the next batch is being written
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    store = LabelStore(path)
    assert store.integrity_check() == "ok"
    batches, partial = divmod(store.count() - 1, 20000)
    assert batches >= 1 and partial == 0  # whole batches only


def test_store_refuses_a_file_that_is_not_a_database(tmp_path: Path) -> None:
    path = tmp_path / "labels.sqlite"
    path.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(LabelError, match=r"cannot open the label store \(file is not a database\); move the file"):
        LabelStore(path)
