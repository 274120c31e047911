"""A recording's state in the dataset: its row in ``recordings.parquet``, its part and images, its hand labels.

:class:`RecordingStore` answers what an ingest of one source finds in the dataset (up to date, only relabelling,
the same log under another building, an older ingest algorithm) and makes the changes of the source's own files:
hand labels of vanishing frames re-attached (before the new part is written). The row in ``recordings.parquet``
is not written there: the ingest hands a :class:`RowCommit` to its driver, and the driver alone commits it
(:func:`commit_rows`, under the dataset's lock file), then removes the files the new part no longer references.
So a worker, in another process or on another host, writes its recording's images and part and never the shared
table. A recording is the file at one path: rows of an older recording id at that path are *replaced*, their
files removed only once the new part is in.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from pipeline.dataset.directory import dataset_lock
from pipeline.dataset.manifest import read_recordings, write_recordings
from pipeline.errors import SourceError
from pipeline.ingest.params import ALGORITHM_VERSION, LABEL_KEYS, Report, SourceResult, json_default
from pipeline.ingest.reattach import apply_reattach, plan_reattach
from pipeline.labels.store import LabelStore
from schemas.io import read_parquet
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES, RECORDINGS


@dataclass(frozen=True)
class RowCommit:
    """What one source's ingest leaves for its driver to commit to ``recordings.parquet``.

    ``row`` is the recording's whole new row, which replaces the rows of its id and of older ids at its path;
    ``keep`` names the images its part references (the others in its folder are removed after the commit). A
    *move* (``move=True``) only gives an up-to-date recording found at a new path that path (``row`` holds
    ``path`` and ``name``).
    """

    path: Path
    recording_id: str
    row: Mapping[str, Any]
    keep: frozenset[str] = frozenset()
    move: bool = False


class RecordingStore:
    """The dataset's view of the recording of one source (``spec``); ``warn`` takes messages without the path."""

    def __init__(self, spec: Any, layout: DatasetLayout, warn: Report) -> None:
        self.spec = spec
        self.path = Path(spec.path)
        self.layout = layout
        self.warn = warn
        self._rows: list[dict[str, Any]] | None = None

    def _recordings(self) -> list[dict[str, Any]]:
        """``recordings.parquet`` as this ingest found it: read once for all its checks (it grows with the
        dataset); :func:`commit_rows` re-reads it under the lock, since other writers may have added rows."""
        if self._rows is None:
            self._rows = read_recordings(self.layout).to_pylist()
        return self._rows

    def row(self, rid: str) -> dict[str, Any] | None:
        """The recording's row in ``recordings.parquet``, if it has one."""
        return next((dict(r) for r in self._recordings() if r["recording_id"] == rid), None)

    def up_to_date(self, rid: str, params_json: str, *,
                   dry_run: bool) -> tuple[SourceResult, RowCommit | None] | None:
        """The result of an ingest with nothing to do (same parameters, part and images present), else None.

        A recording found at a new path (moved) comes with a move commit giving its row that path, except on a
        dry run.
        """
        row = self.row(rid)
        if row is None or row.get("params") != params_json or not self.layout.frames_part(rid).exists():
            return None
        if _png_count(self.layout, rid) != row["frames"]:
            return None
        move: RowCommit | None = None
        if row["path"] != str(self.spec.path) and _same_path(row["path"], self.path.resolve()):
            pass  # the same file named from another folder
        elif row["path"] != str(self.spec.path) and Path(row["path"]).exists():
            self.warn(f"same content as {row['path']} (recording {rid}), which stays the recording's path")
        elif row["path"] != str(self.spec.path) and not dry_run:  # moved: note the new path
            move = RowCommit(self.path, rid, {"path": str(self.spec.path), "name": self.path.name}, move=True)
        return (SourceResult(self.path, "up to date", rid, row["building"], row["frames"], row["auto_positive"],
                             row["time_base"], _speed_source_of(self.layout, rid), row["camera_profile"]), move)

    def relabel_candidate(self, rid: str, key: dict[str, Any], video: bool) -> dict[str, Any] | None:
        """The recording's row if only labelling parameters changed (so its images can be kept), else None."""
        row = self.row(rid)
        if row is None or not row.get("params") or not self.layout.frames_part(rid).exists():
            return None
        old = json.loads(str(row["params"]))
        new = json.loads(json.dumps(key, default=json_default))
        changed = {k for k in old.keys() | new.keys() if old.get(k) != new.get(k)}
        allowed = LABEL_KEYS if video else LABEL_KEYS | {"odom_topic", "motion_topic"}
        if not changed or not changed <= allowed:
            return None
        return row if _png_count(self.layout, rid) == row["frames"] else None

    def note_upgrade(self, rid: str) -> None:
        """Say so when a recording is re-ingested because the ingest itself changed (e.g. its sampling)."""
        row = self.row(rid)
        if row is None or not row.get("params"):
            return
        old = json.loads(str(row["params"])).get("algorithm")
        if old != ALGORITHM_VERSION:
            self.warn(f"ingested by an older ingest (algorithm {old or 'before versions'}, now {ALGORITHM_VERSION}: "
                      "sampling at the camera's own rate, video frame ids from presentation times); re-ingesting, "
                      "and hand labels of frames that change are re-attached to the nearest new frame")

    def check_one_building(self, rid: str, building: str) -> None:
        """The same log content under two buildings is an error, not a silent move between splits."""
        row = self.row(rid)
        if row is None or row["building"] == building or _same_path(str(row["path"]), self.path.resolve()):
            return
        if Path(str(row["path"])).exists():
            raise SourceError(
                self.path, f"same content as {row['path']} (recording {rid}), which is in building "
                f"{row['building']!r}, not {building!r}; one log cannot be in two buildings",
                f"remove one of the copies, or pass --building {row['building']} to keep it where it is")
        self.warn(f"moved from building {row['building']!r} (at {row['path']}, now gone) to {building!r}")

    def old_frames(self, rid: str) -> tuple[list[tuple[str, int]], set[str]]:
        """The unflipped ``(frame_id, stamp_ns)`` and image paths this recording has now: its own part and the
        parts of the recordings it replaces (an older id of the file at this path)."""
        me = self.path.resolve()
        rids = [rid] + [str(r["recording_id"]) for r in self._recordings()
                        if r["recording_id"] != rid and _same_path(str(r["path"]), me)]
        frames: list[tuple[str, int]] = []
        images: set[str] = set()
        for r in rids:
            part = self.layout.frames_part(r)
            if not part.exists():
                continue
            t = read_parquet(FRAMES, part, columns=["frame_id", "stamp_ns", "flipped", "image_path"])
            for fid, stamp, flipped, img in zip(*(t.column(c).to_pylist() for c in
                                                  ("frame_id", "stamp_ns", "flipped", "image_path")), strict=True):
                images.add(str(img))
                if not flipped:
                    frames.append((str(fid), int(stamp)))
        return frames, images

    def reattach(self, rid: str, table: pa.Table, half_ns: int, written: set[str], *, force: bool) -> None:
        """Move the hand labels of frames this ingest makes vanish (see :mod:`pipeline.ingest.reattach`), or
        refuse (nothing changed: the images just written are removed) when some cannot be placed."""
        if not self.layout.labels_db.exists():
            return
        old, old_images = self.old_frames(rid)
        if not old:
            return
        flipped = table.column("flipped").to_pylist()
        new = [(str(f), int(s)) for f, s, fl in zip(table.column("frame_id").to_pylist(),
                                                    table.column("stamp_ns").to_pylist(), flipped, strict=True)
               if not fl]
        store = LabelStore(self.layout.labels_db)
        plan = plan_reattach(store, old, new, half_ns)
        if not plan.needed:
            return
        if plan.unplaced and not force:
            for rel in written - old_images:
                with contextlib.suppress(FileNotFoundError):
                    self.layout.resolve(rel).unlink()
            raise SourceError(
                self.path, f"re-ingesting would detach {len(plan.unplaced)} hand label(s) that no new frame can take "
                f"({plan.describe_unplaced()}); {len(plan.moves)} others could be re-attached; nothing was changed",
                "keep the old parameters, or pass --force to ingest anyway (the detached labels stay in "
                "labels.sqlite; `gonogo-data labels export --events` lists them)")
        moved = apply_reattach(store, plan)
        if moved:
            worst = max(abs(m.shift_ns) for m in plan.moves) / 1e6
            self.warn(f"re-attached {moved} hand label(s) to the nearest new frame (source reattach; the largest "
                      f"shift {worst:.0f} ms, within half a sampling period, {half_ns / 1e6:.0f} ms)")
        if plan.unplaced:
            self.warn(f"--force: {len(plan.unplaced)} hand label(s) are detached and stay in labels.sqlite: "
                      f"{plan.describe_unplaced()}")

    def commit(self, rid: str, row: dict[str, Any], keep: set[str]) -> RowCommit:
        """The commit of the new row, for the driver (:func:`commit_rows`); the part must be in place."""
        return RowCommit(self.path, rid, row, frozenset(Path(k).name for k in keep))


def commit_rows(layout: DatasetLayout, commits: Sequence[RowCommit]) -> list[str]:
    """Record the rows of ``commits`` in ``recordings.parquet`` (one read-modify-write under the dataset's lock),
    then remove what the new parts no longer reference. Returns the warnings, each naming its source.

    The driver of an ingest calls it, and only the driver: the workers of a parallel or cluster ingest write
    their images and parts, never this table (a file lock is not reliable across hosts).
    """
    notes: list[str] = []
    with dataset_lock(layout):
        rows = read_recordings(layout).to_pylist()
        for c in commits:
            if c.move:
                for r in rows:
                    if r["recording_id"] == c.recording_id:
                        r.update(c.row)
                continue
            me = c.path.resolve()
            replaced = [r["recording_id"] for r in rows
                        if r["recording_id"] != c.recording_id and _same_path(r["path"], me)]
            for old in replaced:  # the new part is in place: the old recording's files can go
                with contextlib.suppress(FileNotFoundError):
                    layout.frames_part(old).unlink()
                shutil.rmtree(layout.images_dir(old), ignore_errors=True)
            rows = [r for r in rows if r["recording_id"] != c.recording_id and r["recording_id"] not in replaced]
            rows.append(dict(c.row))
            if replaced:
                notes.append(f"{c.path}: replaced recording {', '.join(replaced)} (the file at this path changed)")
        write_recordings(layout, RECORDINGS.from_rows(rows, layout.recordings))
    for c in commits:
        img_dir = layout.images_dir(c.recording_id)
        if c.move or not img_dir.exists():
            continue
        for e in os.scandir(img_dir):
            if e.name.endswith(".png") and e.name not in c.keep:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(e.path)
    return notes


def _png_count(layout: DatasetLayout, rid: str) -> int:
    """The PNGs in the recording's image folder (0 if it has none)."""
    img_dir = layout.images_dir(rid)
    return sum(1 for e in os.scandir(img_dir) if e.name.endswith(".png")) if img_dir.exists() else 0


def _same_path(stored: str, resolved: Path) -> bool:
    try:
        return Path(stored).resolve() == resolved
    except OSError:
        return False


def _speed_source_of(layout: DatasetLayout, rid: str) -> str:
    import pyarrow.parquet as pq

    try:
        col = pq.read_table(layout.frames_part(rid), columns=["speed_source"]).column("speed_source")
    except (OSError, pa.ArrowInvalid):
        return ""
    vals = [v for v in col.unique().to_pylist() if v]
    return ",".join(sorted(vals))
