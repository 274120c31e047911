"""The label store ``DIR/labels.sqlite``: an append-only log of hand-label events.

Every label a person (or an import) gives is one row of the ``label_events`` table (defined in
``schemas.tables.LABEL_EVENTS``); rows are never updated or deleted. The *current* label of a frame for an
annotator is that annotator's latest event for the frame, and none when that event is a ``retract`` (which is
how undo is written). Labels belong to the unflipped frame: a ``:flip`` id is normalised to its twin.

Safety under concurrency and kills:

- SQLite in WAL mode with ``synchronous=FULL``: a committed label survives a process kill (and a power cut).
- A new connection per operation (a connection shared across threads or processes fails), a busy timeout, and
  ``BEGIN IMMEDIATE`` write transactions, so several writers queue instead of failing.
- A process killed mid-write loses at most the label it was writing; the store stays consistent (SQLite's
  journal rolls the half-written transaction back on the next open).
"""

from __future__ import annotations

import contextlib
import sqlite3
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from pipeline.errors import LabelError
from schemas.tables import HAND_LABELS, LABEL_EVENTS, LABEL_SOURCES, sqlite_ddl

FLIP_SUFFIX = ":flip"
BUSY_TIMEOUT_S = 60.0
ANNOTATOR_MAX_CHARS = 64
_COLUMNS = ", ".join(LABEL_EVENTS.names)
_TABLE = LABEL_EVENTS.name


def unflipped_id(frame_id: str) -> str:
    """The id hand labels attach to: ``...:front:flip`` -> ``...:front``."""
    return frame_id[: -len(FLIP_SUFFIX)] if frame_id.endswith(FLIP_SUFFIX) else frame_id


def utc_now() -> str:
    """Current UTC time, ISO 8601 with milliseconds (``2026-01-02T03:04:05.678+00:00``)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class LabelEvent:
    """One row of ``label_events``."""

    event_id: int
    frame_id: str
    label: str
    annotator: str
    labeled_at: str
    source: str
    queue: str | None

    @classmethod
    def from_row(cls, row: tuple[object, ...]) -> LabelEvent:
        event_id, frame_id, label, annotator, labeled_at, source, queue = row
        return cls(int(str(event_id)), str(frame_id), str(label), str(annotator), str(labeled_at), str(source),
                   None if queue is None else str(queue))


def _check_label(label: str) -> str:
    if label not in HAND_LABELS:
        raise LabelError(repr(label), f"not a label (one of {', '.join(HAND_LABELS)})", "fix the label")
    return label


def annotator_problem(annotator: str) -> str | None:
    """Why ``annotator`` (already stripped) is not a valid name, or None: names are shown and stored as given, so
    they must be printable text (no control or format characters such as a newline, an escape or a bidi
    override), non-empty and at most :data:`ANNOTATOR_MAX_CHARS` characters."""
    if not annotator:
        return "empty annotator name"
    if len(annotator) > ANNOTATOR_MAX_CHARS:
        return f"annotator name of {len(annotator)} characters (at most {ANNOTATOR_MAX_CHARS})"
    bad = sorted({f"U+{ord(ch):04X}" for ch in annotator if not ch.isprintable()})
    if bad:
        return f"annotator name with control or non-printable character(s) {', '.join(bad[:5])}"
    return None


def check_annotator(annotator: str) -> str:
    """The annotator name stripped of surrounding spaces, when it is valid (:func:`annotator_problem`).

    Raises:
        LabelError: empty, longer than 64 characters, or holding a control or other non-printable character.
    """
    name = annotator.strip()
    problem = annotator_problem(name)
    if problem is not None:
        raise LabelError(repr(name[:80]) if name else "annotator", problem,
                         f"pass a printable name of 1 to {ANNOTATOR_MAX_CHARS} characters with --annotator NAME")
    return name


def strip_control(text: str) -> str:
    """``text`` without control and other non-printable characters (for terminal output of data strings)."""
    return "".join(ch for ch in text if ch.isprintable())




def _check_source(source: str) -> str:
    if source not in LABEL_SOURCES:
        raise LabelError(repr(source), f"not a label source (one of {', '.join(LABEL_SOURCES)})", "fix the caller")
    return source


def _migrate(con: sqlite3.Connection) -> None:
    """Bring an older store's table to the current definition, every event kept (inside the caller's transaction).

    Version 1 allowed the sources ``app`` and ``import`` only (a CHECK constraint, which SQLite cannot alter): the
    table is rebuilt under the current definition and every row copied.
    """
    row = con.execute("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = ?", (_TABLE,)).fetchone()
    if row is None or "'reattach'" in str(row[0]):
        return
    names = ", ".join(LABEL_EVENTS.names)
    con.execute(f"ALTER TABLE {_TABLE} RENAME TO {_TABLE}_v1")
    con.execute(f"DROP INDEX IF EXISTS {_TABLE}_by_frame")
    con.execute(sqlite_ddl(LABEL_EVENTS))
    con.execute(f"INSERT INTO {_TABLE} ({names}) SELECT {names} FROM {_TABLE}_v1 ORDER BY event_id")
    con.execute(f"DROP TABLE {_TABLE}_v1")


class LabelStore:
    """The append-only label log of one dataset (``DatasetLayout.labels_db``).

    Cheap to construct; every method opens its own short-lived connection, so one instance may be used from
    several threads, and several processes may write the same file at once.
    """

    def __init__(self, path: Path) -> None:
        """Open (creating if needed) the store at ``path``.

        Raises:
            LabelError: the file is not a label store, is corrupt, or was written by a newer version.
        """
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._init_schema()

    # -- connections -------------------------------------------------------------------------------------------
    def _raw_connect(self) -> sqlite3.Connection:
        con = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
        con.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
        con.execute("PRAGMA synchronous = FULL")
        return con

    @contextlib.contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        try:
            con = self._raw_connect()
        except sqlite3.Error as err:
            hint = ("move the file aside (labels can be re-imported from a `labels export`)"
                    if "not a database" in str(err) else "check the file and its folder")
            raise LabelError(self.path, f"cannot open the label store ({err})", hint) from err
        try:
            yield con
        except sqlite3.DatabaseError as err:
            if isinstance(err, sqlite3.OperationalError) and "locked" in str(err):
                raise LabelError(self.path, f"label store busy for over {BUSY_TIMEOUT_S:.0f} s ({err})",
                                 "retry; another process holds a long write") from err
            raise LabelError(self.path, f"label store error ({err})",
                             "check `PRAGMA integrity_check`; restore from `labels export` if corrupt") from err
        finally:
            con.close()

    @contextlib.contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """A write transaction (``BEGIN IMMEDIATE``: takes the write lock up front, waiting up to the timeout)."""
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            try:
                yield con
            except BaseException:
                con.execute("ROLLBACK")
                raise
            con.execute("COMMIT")

    def _init_schema(self) -> None:
        deadline = time.monotonic() + BUSY_TIMEOUT_S
        while True:
            try:
                with self._connect() as con:
                    mode = con.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                    if str(mode).lower() != "wal":
                        raise LabelError(self.path, f"cannot switch the store to WAL mode (got {mode})",
                                         "put the dataset on a local file system")
                    version = int(con.execute("PRAGMA user_version").fetchone()[0])
                    if version > LABEL_EVENTS.version:
                        raise LabelError(self.path, f"label store version {version} is newer than this tool's "
                                         f"{LABEL_EVENTS.version}", "upgrade gonogo-data")
                    con.execute("BEGIN IMMEDIATE")
                    if 0 < version < LABEL_EVENTS.version:
                        _migrate(con)
                    con.execute(sqlite_ddl(LABEL_EVENTS))
                    con.execute(f"CREATE INDEX IF NOT EXISTS {_TABLE}_by_frame "
                                f"ON {_TABLE} (annotator, frame_id, event_id)")
                    if version < LABEL_EVENTS.version:
                        con.execute(f"PRAGMA user_version = {LABEL_EVENTS.version}")
                    con.execute("COMMIT")
                return
            except LabelError as err:
                # journal_mode cannot change while another process holds the file; retry until the timeout
                if "locked" not in err.problem or time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    # -- writes ------------------------------------------------------------------------------------------------
    def add(self, frame_id: str, label: str, annotator: str, *, source: str = "app",
            queue: str | None = None) -> LabelEvent:
        """Append one label event and return it.

        Args:
            frame_id: the frame (a ``:flip`` id is stored as its unflipped twin).
            label: ``go``, ``no_go``, ``unsure`` or ``retract`` (clears the annotator's current label).
            annotator: who labels.
            source: ``app``, ``import`` or ``reattach``.
            queue: the queue the label was given in (e.g. ``train/candidates``), or None.

        Raises:
            LabelError: bad label, empty annotator, or the store cannot be written.
        """
        fid, lab, who, src = unflipped_id(frame_id), _check_label(label), check_annotator(annotator), \
            _check_source(source)
        at = utc_now()
        with self._write() as con:
            cur = con.execute(
                f"INSERT INTO {_TABLE} (frame_id, label, annotator, labeled_at, source, queue) "
                "VALUES (?, ?, ?, ?, ?, ?)", (fid, lab, who, at, src, queue))
            event_id = cur.lastrowid
        assert event_id is not None
        return LabelEvent(int(event_id), fid, lab, who, at, src, queue)

    def add_many(self, items: Iterable[tuple[str, str]], annotator: str, *, source: str = "import",
                 queue: str | None = None) -> int:
        """Append many ``(frame_id, label)`` events in one transaction (all or nothing); returns how many.

        Raises:
            LabelError: any bad label (nothing is written then) or the store cannot be written.
        """
        who, src = check_annotator(annotator), _check_source(source)
        rows = [(unflipped_id(f), lab, who, src, queue) for f, lab in items]
        bad = sorted({lab for _, lab, *_ in rows if lab not in HAND_LABELS})
        if bad:
            raise LabelError(f"labels {bad[:5]}", f"{len(bad)} bad label value(s), nothing written",
                             f"use one of {', '.join(HAND_LABELS)}")
        if not rows:
            return 0
        at = utc_now()
        with self._write() as con:
            con.executemany(
                f"INSERT INTO {_TABLE} (frame_id, label, annotator, labeled_at, source, queue) "
                "VALUES (?, ?, ?, ?, ?, ?)", [(f, lab, w, at, s, q) for f, lab, w, s, q in rows])
        return len(rows)

    def undo_last(self, annotator: str, queue: str | None = None) -> LabelEvent | None:
        """Retract the annotator's most recent still-current label (in ``queue`` if given).

        Repeated calls walk further back. The frame is left without a label by this annotator (a retract is not
        a revert to an older label). Returns the event that was undone, or None when there is nothing to undo.
        """
        who = check_annotator(annotator)
        with self._write() as con:
            sql = (f"SELECT {_COLUMNS} FROM {_TABLE} e WHERE e.annotator = ? AND e.label != 'retract' "
                   f"AND e.event_id = (SELECT MAX(event_id) FROM {_TABLE} x "
                   "WHERE x.annotator = e.annotator AND x.frame_id = e.frame_id)")
            args: tuple[object, ...] = (who,)
            if queue is not None:
                sql += " AND e.queue = ?"
                args = (who, queue)
            row = con.execute(sql + " ORDER BY e.event_id DESC LIMIT 1", args).fetchone()
            if row is None:
                return None
            undone = LabelEvent.from_row(row)
            con.execute(
                f"INSERT INTO {_TABLE} (frame_id, label, annotator, labeled_at, source, queue) "
                "VALUES (?, 'retract', ?, ?, 'app', ?)", (undone.frame_id, who, utc_now(), undone.queue))
        return undone

    def undo_last_batch(self, annotator: str, queue: str) -> list[LabelEvent]:
        """Retract the annotator's most recent still-current batch of labels in ``queue``, in one transaction.

        A batch is what one :meth:`add_many` call wrote (its events share their ``labeled_at``), e.g. a page of
        the app's grid view; a label written alone by :meth:`add` is a batch of one. Repeated calls walk further
        back. Returns the events undone (oldest first; empty when there is nothing to undo).
        """
        who = check_annotator(annotator)
        current = (f"SELECT {_COLUMNS} FROM {_TABLE} e WHERE e.annotator = ? AND e.queue = ? "
                   "AND e.label != 'retract' AND e.event_id = (SELECT MAX(event_id) FROM "
                   f"{_TABLE} x WHERE x.annotator = e.annotator AND x.frame_id = e.frame_id)")
        with self._write() as con:
            last = con.execute(current + " ORDER BY e.event_id DESC LIMIT 1", (who, queue)).fetchone()
            if last is None:
                return []
            at = LabelEvent.from_row(last).labeled_at
            rows = con.execute(current + " AND e.labeled_at = ? ORDER BY e.event_id", (who, queue, at)).fetchall()
            undone = [LabelEvent.from_row(r) for r in rows]
            now = utc_now()
            con.executemany(
                f"INSERT INTO {_TABLE} (frame_id, label, annotator, labeled_at, source, queue) "
                "VALUES (?, 'retract', ?, ?, 'app', ?)", [(e.frame_id, who, now, queue) for e in undone])
        return undone

    # -- reads -------------------------------------------------------------------------------------------------
    def events(self) -> list[LabelEvent]:
        """The full log, oldest first."""
        with self._connect() as con:
            rows = con.execute(f"SELECT {_COLUMNS} FROM {_TABLE} ORDER BY event_id").fetchall()
        return [LabelEvent.from_row(r) for r in rows]

    def current(self, annotator: str | None = None) -> list[LabelEvent]:
        """Current labels: the latest non-retracted event per (frame, annotator), oldest first."""
        sql = (f"SELECT {', '.join('e.' + n for n in LABEL_EVENTS.names)} FROM {_TABLE} e JOIN "
               f"(SELECT MAX(event_id) AS m FROM {_TABLE} GROUP BY annotator, frame_id) latest "
               "ON e.event_id = latest.m WHERE e.label != 'retract'")
        args: tuple[object, ...] = ()
        if annotator is not None:
            sql += " AND e.annotator = ?"
            args = (annotator,)
        with self._connect() as con:
            rows = con.execute(sql + " ORDER BY e.event_id", args).fetchall()
        return [LabelEvent.from_row(r) for r in rows]

    def current_for(self, annotator: str) -> dict[str, LabelEvent]:
        """``frame_id -> event`` of one annotator's current labels."""
        return {e.frame_id: e for e in self.current(annotator)}

    def annotators(self) -> list[str]:
        """Everyone who has written an event, in order of their first event."""
        with self._connect() as con:
            rows = con.execute(f"SELECT annotator FROM {_TABLE} GROUP BY annotator ORDER BY MIN(event_id)").fetchall()
        return [str(r[0]) for r in rows]

    def count(self) -> int:
        """Number of events in the log."""
        with self._connect() as con:
            return int(con.execute(f"SELECT COUNT(*) FROM {_TABLE}").fetchone()[0])

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` result (``ok`` when healthy)."""
        with self._connect() as con:
            return "; ".join(str(r[0]) for r in con.execute("PRAGMA integrity_check").fetchall())
