"""Label file rows to frames: the accepted label names, the row keys matched to frames, every refused row counted.

A row is keyed by ``frame_id`` or by ``recording`` + ``stamp_ns`` (the nearest sampled frame within half its
recording's sampling period); :mod:`pipeline.labels.io` reads the files and writes what this module resolves
(the rules are in its docstring).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import PurePosixPath

import numpy as np

from pipeline.dataset.manifest import read_frames, read_recordings
from pipeline.labels.keys import PRELABEL_SOURCE, PROBLEM_KEY, UNTAGGED_KEY, VALUE_KEY
from pipeline.labels.store import (
    ANNOTATOR_MAX_CHARS,
    LabelStore,
    annotator_problem,
    strip_control,
    unflipped_id,
)
from schemas.layout import DatasetLayout

LABEL_ALIASES: dict[str, str] = {
    "go": "go", "no_go": "no_go", "nogo": "no_go", "no-go": "no_go", "no go": "no_go",
    "unsure": "unsure", "?": "unsure", "retract": "retract",
}



EXAMPLES = 5  # how many offending values a report names



DEFAULT_FPS = 3.0



@dataclass(frozen=True)
class Problem:
    """Rows refused for one reason: how many, and the first few offending values."""

    what: str
    count: int
    examples: tuple[str, ...]

    def line(self) -> str:
        return f"{self.count} row(s) {self.what}: {', '.join(self.examples)}" + (" ..." if self.count > EXAMPLES
                                                                                  else "")



class _Problems:
    def __init__(self) -> None:
        self.found: dict[str, tuple[int, list[str]]] = {}

    def add(self, what: str, value: object) -> None:
        n, ex = self.found.get(what, (0, []))
        shown = strip_control(str(value))  # a value from the file reaches the terminal: no control characters
        if len(ex) < EXAMPLES and shown not in ex:
            ex.append(shown)
        self.found[what] = (n + 1, ex)

    def frozen(self) -> tuple[Problem, ...]:
        return tuple(Problem(w, n, tuple(ex)) for w, (n, ex) in self.found.items())



def normalise_label(value: object) -> str | None:
    """An accepted label value (see the module docstring) as its canonical name, else None."""
    return LABEL_ALIASES.get(" ".join(str(value).strip().lower().split()))



@dataclass(frozen=True)
class _Recording:
    recording_id: str
    stamps: np.ndarray  # sorted int64 stamps of the unflipped sampled frames
    frame_ids: tuple[str, ...]
    tolerance_ns: int



def _recording_index(layout: DatasetLayout) -> tuple[dict[str, _Recording], dict[str, set[str]]]:
    """Per recording, its sampled stamps; and every accepted recording key -> recording ids."""
    frames = read_frames(layout, columns=["frame_id", "recording_id", "stamp_ns", "flipped"])
    recs = read_recordings(layout)
    # the recording's own sample rate (a 2.5 Hz camera is sampled at 2.5 Hz); the target fps for older rows
    fps = {str(r["recording_id"]): r.get("sample_hz") or r["fps"] for r in recs.to_pylist()}
    keys: dict[str, set[str]] = {}
    for r in recs.to_pylist():
        name, path, rid = str(r["name"]), str(r["path"]), str(r["recording_id"])
        pure = PurePosixPath(path.replace("\\", "/"))
        for k in {rid, name, PurePosixPath(name).stem, path, pure.as_posix(), f"{r['building']}/{name}",
                  f"{r['building']}/{PurePosixPath(name).stem}", "/".join(pure.parts[-2:])}:
            keys.setdefault(k, set()).add(rid)
    by_rec: dict[str, list[tuple[int, str]]] = {}
    for fid, rid, stamp, flipped in zip(*(frames.column(c).to_pylist() for c in ("frame_id", "recording_id",
                                                                              "stamp_ns", "flipped")), strict=True):
        if not flipped:
            by_rec.setdefault(str(rid), []).append((int(stamp), str(fid)))
    index: dict[str, _Recording] = {}
    for rid, items in by_rec.items():
        items.sort()
        rate = float(fps.get(rid) or DEFAULT_FPS)
        index[rid] = _Recording(rid, np.array([s for s, _ in items], np.int64), tuple(f for _, f in items),
                                round(1e9 / (2.0 * rate)))
        keys.setdefault(rid, set()).add(rid)
    return index, keys



def _nearest(rec: _Recording, stamp: int) -> tuple[str, int] | None:
    """(frame_id, |dt|) of the nearest sampled frame within the tolerance, else None."""
    if not len(rec.stamps):
        return None
    i = int(np.searchsorted(rec.stamps, stamp))
    best: tuple[str, int] | None = None
    for j in (i - 1, i):
        if 0 <= j < len(rec.stamps):
            dt = abs(int(rec.stamps[j]) - stamp)
            if dt <= rec.tolerance_ns and (best is None or dt < best[1]):
                best = (rec.frame_ids[j], dt)
    return best



@dataclass(frozen=True)
class ResolvedLabels:
    labels: dict[tuple[str, str], str]  # (annotator, frame_id) -> label
    rows: int
    matched: int
    superseded: int
    problems: tuple[Problem, ...]
    prelabels_unchanged: int = 0  # Algorithm 1 pre-labels the file gives back unchanged (not a person's label)
    conflicts: int = 0  # (annotator, frame) pairs the file gives different labels (the nearest / newest row won)



class _Resolver:
    """Row keys to frame ids: ``frame_id`` first, else ``recording`` + ``stamp_ns`` (nearest sampled frame)."""

    def __init__(self, layout: DatasetLayout) -> None:
        frames = read_frames(layout, columns=["frame_id", "auto_label", "flipped"])
        self.known: set[str] = set()
        self.positive: set[str] = set()
        for fid, auto, flipped in zip(*(frames.column(c).to_pylist() for c in ("frame_id", "auto_label", "flipped")),
                                      strict=True):
            self.known.add(unflipped_id(str(fid)))
            if auto == "positive" and not flipped:
                self.positive.add(str(fid))
        self.layout = layout
        self.index: dict[str, _Recording] | None = None
        self.keys: dict[str, set[str]] = {}
        self._current: dict[tuple[str, str], str] | None = None
        self._labelled: set[str] = set()

    def _labels(self) -> dict[tuple[str, str], str]:
        if self._current is None:
            store = LabelStore(self.layout.labels_db) if self.layout.labels_db.exists() else None
            self._current = {(e.annotator, e.frame_id): e.label for e in store.current()} if store else {}
            self._labelled = {f for _, f in self._current}
        return self._current

    def current_label(self, annotator: str, frame_id: str) -> str | None:
        """``annotator``'s current label of ``frame_id`` in the store (None without one)."""
        return self._labels().get((annotator, frame_id))

    def hand_labelled(self, frame_id: str) -> bool:
        """Whether anyone has a current label on ``frame_id`` (an export gives such a frame no pre-label)."""
        self._labels()
        return frame_id in self._labelled

    def resolve(self, row: Mapping[str, str], problems: _Problems) -> tuple[str, int] | None:
        """(frame_id, |dt| in ns) of a row, or None (the reason added to ``problems``)."""
        fid_raw = row.get("frame_id", "")
        rec_key = row.get("recording", "") or row.get("recording_id", "")
        stamp_raw = row.get("stamp_ns", "")
        if fid_raw:
            fid = unflipped_id(fid_raw)
            if fid in self.known:
                return fid, 0
            if not (rec_key and stamp_raw):
                problems.add("with an unknown frame_id", fid_raw)
                return None
        try:
            stamp = int(stamp_raw)
        except ValueError:
            problems.add("with a bad stamp_ns (an integer in ns)", f"{rec_key}@{stamp_raw}")
            return None
        if self.index is None:
            self.index, self.keys = _recording_index(self.layout)
        rids = self.keys.get(rec_key) or self.keys.get(rec_key.replace("\\", "/")) or set()
        if not rids:
            problems.add("with an unknown recording", rec_key)
            return None
        hits = [h for h in (_nearest(self.index[r], stamp) for r in sorted(rids) if r in self.index) if h is not None]
        if not hits:
            problems.add("with no sampled frame within half a sampling period", f"{rec_key}@{stamp}")
            return None
        if len(hits) > 1:
            problems.add("matching frames of several recordings of that name (use the recording_id)",
                         f"{rec_key}@{stamp}")
            return None
        return hits[0]



def resolve_rows(layout: DatasetLayout, rows: Sequence[Mapping[str, str]], annotator: str | None) -> ResolvedLabels:
    """Resolve file rows to ``(annotator, frame) -> label``, collecting every refused row by reason.

    A row with both a ``frame_id`` and ``recording`` + ``stamp_ns`` whose frame id is gone (a re-ingest with other
    sampling) goes to the nearest sampled frame in time. A row an export wrote and nobody changed is counted, not
    written: ``label_source`` ``algorithm1`` still saying GO on an auto-positive frame (Algorithm 1's pre-label), or
    ``hand`` still saying its ``annotator``'s current label. The annotator ``algorithm1`` is no person: such a row,
    once edited, needs ``--annotator``.
    """
    problems = _Problems()
    res = _Resolver(layout)
    best: dict[tuple[str, str], tuple[int, int, str]] = {}  # key -> (distance, -row number, label)
    matched = unchanged = 0
    given: dict[tuple[str, str], set[str]] = {}
    for n, row in enumerate(rows):
        if row.get(PROBLEM_KEY):
            problems.add(row[PROBLEM_KEY], row.get(VALUE_KEY, ""))
            continue
        if row.get(UNTAGGED_KEY):
            hit = res.resolve(row, _Problems())
            if hit is not None and hit[0] in res.positive and not res.hand_labelled(hit[0]):
                problems.add("of auto-positive frames whose Algorithm 1 tag was removed and no label given (a "
                             "removed tag is not a NO GO: tag them go, no_go or unsure)", hit[0])
            continue
        label = normalise_label(row.get("label", ""))
        if label is None:
            problems.add("with a bad label (accepted: go, no_go/nogo/no-go, unsure, retract)", row.get("label", ""))
            continue
        hit = res.resolve(row, problems)
        if hit is None:
            continue
        fid, distance = hit
        source, named = row.get("label_source", ""), row.get("annotator", "").strip()
        if source == PRELABEL_SOURCE and label == "go" and fid in res.positive:
            unchanged += 1
            continue
        if source == "hand" and named and res.current_label(named, fid) == label:
            unchanged += 1  # a hand label an export wrote, given back as its annotator's current label
            continue
        who = annotator if annotator is not None else "" if named == PRELABEL_SOURCE else named  # not a person
        if not who:
            problems.add("without an annotator (pass --annotator or add an `annotator` column)", n + 1)
            continue
        if annotator_problem(who) is not None:
            problems.add(f"with a bad annotator name (printable, at most {ANNOTATOR_MAX_CHARS} characters, no "
                         "control characters)", repr(who[:80]))
            continue
        matched += 1
        key = (who, fid)
        given.setdefault(key, set()).add(label)
        cand = (distance, -n, label)
        if key not in best or cand < best[key]:
            best[key] = cand
    return ResolvedLabels({k: v[2] for k, v in best.items()}, len(rows), matched, matched - len(best),
                          problems.frozen(), unchanged, sum(len(v) > 1 for v in given.values()))
