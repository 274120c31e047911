"""Data access of the labelling app: cached, read-only wrappers over the pipeline library.

The page never touches a file itself. Manifests are read once per dataset version and shared by every session
(``st.cache_resource``; the arrays are made read-only), queues are re-read only when their file changes, and every
label goes straight to the append-only :class:`pipeline.labels.store.LabelStore` (one SQLite transaction per key
press, committed before the next frame is shown). Images are loaded with
:func:`pipeline.dataset.images.load_frame_image`, which refuses any manifest path that leaves the dataset directory.
"""

from __future__ import annotations

import functools
import itertools
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow.compute as pc
import streamlit as st

from pipeline.curation.calibration import CalibrationPlan
from pipeline.curation.split import RankingInfo
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.images import encode_png, load_frame_image
from pipeline.dataset.manifest import read_frames, read_recordings
from pipeline.errors import DatasetError, SplitError
from pipeline.labels.store import LabelEvent, LabelStore
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout
from schemas.tables import SPLITS

SCALE = 4  # 128 px -> 512 px, nearest neighbour
NEIGHBOUR_SCALE = 2
TRACE_HALF_WIDTH = 24  # samples either side of the frame in the speed trace
IMAGE_CACHE_ENTRIES = 2048  # 128 px images (about 50 kB each with their PNG) and traces
PREFETCH_AHEAD = 4

_FRAME_COLUMNS = ["frame_id", "recording_id", "building", "sample_index", "stamp_ns", "log_time_ns",
                  "source_index", "lens", "image_path", "speed_mps", "auto_label"]


# -- identities of what is on disk (cheap: a few stat calls), used as cache keys ------------------------------------
def _stat_key(path: Path) -> tuple[str, int, int]:
    try:
        st_ = path.stat()
    except OSError:
        return (path.name, 0, -1)
    return (path.name, st_.st_mtime_ns, st_.st_size)


def manifest_signature(layout: DatasetLayout) -> tuple[tuple[str, int, int], ...]:
    """Changes whenever ``recordings.parquet`` or a frames part is rewritten (e.g. a re-ingest)."""
    parts = sorted(layout.frames_dir.glob("*.parquet")) if layout.frames_dir.exists() else []
    return (_stat_key(layout.recordings), *(_stat_key(p) for p in parts))


def file_signature(path: Path) -> tuple[str, int, int]:
    return _stat_key(path)


# -- dataset, manifest ------------------------------------------------------------------------------------------------
def open_layout(root: Path) -> DatasetLayout:
    """The dataset's layout, with a clear error when ``root`` is not a dataset or has no frames.

    Raises:
        DatasetError: missing directory, not a dataset, or nothing ingested yet.
    """
    if not root.exists():
        raise DatasetError(root, "no such directory", "pass the dataset written by `gonogo-data ingest`")
    if not root.is_dir():
        raise DatasetError(root, "not a directory", "pass the dataset directory, not a file in it")
    layout = open_dataset(root)
    if not layout.recordings.exists():
        raise DatasetError(layout.recordings, "no recordings ingested yet",
                           "run `gonogo-data ingest --dataset DIR LOGS...` first")
    return layout


@dataclass(frozen=True)
class RecordingInfo:
    """What the page shows about a recording, and the Algorithm 1 parameters used to ingest it."""

    recording_id: str
    name: str
    path: str
    building: str
    format: str
    camera_topic: str
    fps: float
    v_th: float
    past: int
    future: int
    first_stamp_ns: int


@dataclass(frozen=True)
class Manifest:
    """The unflipped frames of a dataset as read-only arrays, indexed by ``frame_id``.

    ``order[rec]`` holds the rows of a recording sorted by ``sample_index``; ``pos[row]`` is a row's place there.
    """

    frame_ids: npt.NDArray[np.object_]
    columns: Mapping[str, npt.NDArray[Any]]
    index: Mapping[str, int]
    order: Mapping[str, npt.NDArray[np.int64]]
    pos: npt.NDArray[np.int64]
    recordings: Mapping[str, RecordingInfo]

    def __len__(self) -> int:
        return int(self.frame_ids.shape[0])

    def row(self, frame_id: str) -> int | None:
        return self.index.get(frame_id)

    def value(self, name: str, row: int) -> Any:
        return self.columns[name][row]


def _readonly(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
    a.setflags(write=False)
    return a


def build_manifest(layout: DatasetLayout) -> Manifest:
    """Read the frames (unflipped) and recordings of a dataset into a :class:`Manifest`."""
    table = read_frames(layout, columns=[*_FRAME_COLUMNS, "flipped"])
    table = table.filter(pc.invert(table["flipped"])).select(_FRAME_COLUMNS)
    cols: dict[str, npt.NDArray[Any]] = {}
    for name in _FRAME_COLUMNS:
        arr = table[name].to_numpy(zero_copy_only=False)
        cols[name] = _readonly(np.asarray(arr).copy())
    frame_ids = cols["frame_id"]
    index = {str(f): i for i, f in enumerate(frame_ids)}
    rec = cols["recording_id"]
    sample = cols["sample_index"].astype(np.int64)
    by = np.lexsort((sample, rec))  # rows grouped by recording, each group sorted by sample_index
    pos = np.empty(len(frame_ids), np.int64)
    order: dict[str, npt.NDArray[np.int64]] = {}
    if len(by):
        rec_sorted = rec[by]
        starts = np.flatnonzero(np.r_[True, rec_sorted[1:] != rec_sorted[:-1]])
        ends = np.r_[starts[1:], len(by)]
        for s, e in zip(starts, ends, strict=True):
            rows = _readonly(by[s:e].astype(np.int64))
            order[str(rec_sorted[s])] = rows
            pos[rows] = np.arange(e - s)
    recs: dict[str, RecordingInfo] = {}
    rtab = read_recordings(layout).to_pylist()
    for r in rtab:
        rid = str(r["recording_id"])
        rec_rows = order.get(rid)
        first = int(cols["stamp_ns"][rec_rows[0]]) if rec_rows is not None and len(rec_rows) else 0
        recs[rid] = RecordingInfo(rid, str(r["name"]), str(r["path"]), str(r["building"]), str(r["format"]),
                                  str(r["camera_topic"]), float(r["fps"]), float(r["v_th"]), int(r["past"]),
                                  int(r["future"]), first)
    return Manifest(_readonly(frame_ids), MappingProxyType(cols), MappingProxyType(index),
                    MappingProxyType(order), _readonly(pos), MappingProxyType(recs))


@st.cache_resource(show_spinner="Reading the frame manifest…", max_entries=4)
def load_manifest(root: str, signature: tuple[tuple[str, int, int], ...]) -> Manifest:
    """One shared, read-only :class:`Manifest` per dataset version (``signature`` from :func:`manifest_signature`)."""
    del signature  # part of the cache key only
    return build_manifest(DatasetLayout(Path(root)))


# -- split, queues ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SplitView:
    """The split as the app needs it."""

    test_buildings: frozenset[str]
    train_buildings: frozenset[str]
    target_positives: int
    target_negatives: int
    seed: int
    val_buildings: frozenset[str] = frozenset()
    calibration: CalibrationPlan | None = None  # the held-out buildings' calibration parts (in no queue)
    ranking: RankingInfo | None = None  # the model that ranked the train candidates (None: seeded order)

    @property
    def splits(self) -> tuple[str, ...]:
        """The dataset's splits in order: train, val (with validation buildings), test."""
        return tuple(s for s in SPLITS if s != "val" or self.val_buildings)

    def of_building(self, building: str) -> str:
        if building in self.test_buildings:
            return "test"
        return "val" if building in self.val_buildings else "train"


@st.cache_resource(show_spinner=False, max_entries=8)
def load_split_view(root: str, signature: tuple[str, int, int]) -> SplitView:
    """The dataset's split (re-read when ``split.json`` changes).

    Raises:
        SplitError: no split yet (the message says which command makes one).
    """
    del signature
    from pipeline.curation.split import load_split

    layout = DatasetLayout(Path(root))
    if not layout.split_json.exists():
        raise SplitError(layout.split_json, "no split yet",
                         "run `gonogo-data split --dataset DIR --test-buildings A,B` first")
    info = load_split(layout)
    return SplitView(frozenset(info.test_buildings), frozenset(info.train_buildings), int(info.target_positives),
                     int(info.target_negatives), int(info.seed), frozenset(info.val_buildings), info.calibration,
                     info.ranking)


@st.cache_resource(show_spinner=False, max_entries=32)
def load_queue(root: str, split: str, kind: str, signature: tuple[str, int, int]) -> tuple[str, ...]:
    """A split's ``positives`` or ``candidates`` order (re-read when its file changes)."""
    del signature
    from pipeline.curation.sets import read_queue

    return tuple(read_queue(DatasetLayout(Path(root)), split, kind))


@st.cache_resource(show_spinner=False, max_entries=8)
def load_scores(root: str, split: str, signature: tuple[str, int, int]) -> Mapping[str, float]:
    """A ranked candidate queue's scores (re-read when its file changes; empty in the seeded order)."""
    del signature
    from pipeline.curation.split import read_candidate_scores

    return MappingProxyType(read_candidate_scores(DatasetLayout(Path(root)), split))


def queue_file(layout: DatasetLayout, split: str, kind: str) -> Path:
    return layout.positives(split) if kind == "positives" else layout.candidates(split)


def positives_review_queue(order: Sequence[str], target: int, mine: Mapping[str, LabelEvent]) -> list[str]:
    """The auto-positives an annotator reviews: the seeded order up to ``target`` not rejected by them.

    A rejected positive (a label in :data:`pipeline.curation.sets.REJECTING`) leaves the set and the next one of the
    order takes its place, so the queue grows by one for every rejection.
    """
    from pipeline.curation.sets import REJECTING

    out: list[str] = []
    kept = 0
    for fid in order:
        if kept >= target:
            break
        out.append(fid)
        ev = mine.get(fid)
        if ev is None or ev.label not in REJECTING:
            kept += 1
    return out


def overlap_ids(layout: DatasetLayout, split: str, annotator: str, size: int, seed: int) -> list[str]:
    """The frames of a split's seeded double-annotation subset that ``annotator`` has not labelled yet."""
    from pipeline.curation.sets import overlap_queue

    return list(overlap_queue(layout, split, annotator, size=size, seed=seed))


def primary_of(layout: DatasetLayout, split: str) -> str | None:
    from pipeline.curation.sets import primary_annotator

    return primary_annotator(layout, split)


def extend_queue(layout: DatasetLayout, split: str, n: int) -> int:
    """Append ``n`` more negative candidates to a split's queue; returns how many were added."""
    from pipeline.curation.sets import extend_candidates

    return int(extend_candidates(layout, split, n))


# -- labels -----------------------------------------------------------------------------------------------------------
@st.cache_resource(show_spinner=False, max_entries=8)
def get_store(root: str) -> LabelStore:
    """The dataset's label store (one per dataset; every call opens its own SQLite connection)."""
    return LabelStore(DatasetLayout(Path(root)).labels_db)


def labels_signature(layout: DatasetLayout) -> tuple[tuple[str, int, int], ...]:
    """Changes with every committed label (by any session or process): stat of the database and its WAL."""
    db = layout.labels_db
    return (_stat_key(db), _stat_key(db.with_name(db.name + "-wal")))


@st.cache_data(show_spinner=False, max_entries=16, ttl=600)
def dataset_status_cached(root: str, labels_sig: tuple[tuple[str, int, int], ...],
                          sets_sig: tuple[tuple[str, int, int], ...]) -> dict[str, Any]:
    """``gonogo-data status --json`` of the dataset, recomputed only when labels or sets change."""
    del labels_sig, sets_sig
    from pipeline.curation.status import dataset_status

    return dict(dataset_status(DatasetLayout(Path(root))))


def sets_signature(layout: DatasetLayout) -> tuple[tuple[str, int, int], ...]:
    return (_stat_key(layout.split_json), *(_stat_key(queue_file(layout, s, k)) for s in SPLITS
                                            for k in ("positives", "candidates")))


@dataclass(frozen=True)
class SplitIndex:
    """Which frames belong to each split, and which of them Algorithm 1 left unlabelled (NO GO candidates).

    A validation or test split holds only its evaluation part: its buildings' calibration parts and guards are in
    no split here, as in ``gonogo-data status``.
    """

    frames: Mapping[str, frozenset[str]]
    unlabeled: Mapping[str, frozenset[str]]


@st.cache_resource(show_spinner=False, max_entries=4)
def split_index(root: str, manifest_sig: tuple[tuple[str, int, int], ...], split_sig: tuple[str, int, int],
                _m: Manifest, _split: SplitView) -> SplitIndex:
    """Per split frame sets of one manifest and split version (the underscored arguments are not hashed)."""
    del root, manifest_sig, split_sig
    frames: dict[str, set[str]] = {s: set() for s in _split.splits}
    unl: dict[str, set[str]] = {s: set() for s in _split.splits}
    roles = _split.calibration.roles([str(r) for r in _m.columns["recording_id"]],
                                     [int(t) for t in _m.columns["stamp_ns"]]) \
        if _split.calibration is not None else ["evaluation"] * len(_m)
    for fid, building, auto, role in zip(_m.frame_ids, _m.columns["building"], _m.columns["auto_label"], roles,
                                         strict=True):
        if role != "evaluation":
            continue
        split = _split.of_building(str(building))
        frames[split].add(str(fid))
        if auto == "unlabeled":
            unl[split].add(str(fid))
    return SplitIndex(MappingProxyType({k: frozenset(v) for k, v in frames.items()}),
                      MappingProxyType({k: frozenset(v) for k, v in unl.items()}))


@dataclass(frozen=True)
class SplitProgress:
    """A split's progress toward its targets, counted like ``gonogo-data status`` (the primary annotator's labels).

    ``negatives`` counts the primary annotator's NO GO on Algorithm 1's unlabelled frames (what the NO GO target
    needs; ``hand_no_go`` also counts rejected auto-positives).
    """

    primary: str | None
    hand_go: int
    hand_no_go: int
    unsure: int
    negatives: int
    positives_selected: int
    rejected_positives: int
    candidates_remaining: int
    target_positives: int
    target_negatives: int
    kappa: float | None
    kappa_with: str | None
    overlap: int


@functools.lru_cache(maxsize=32)
def frozen(order: tuple[str, ...], within: frozenset[str] | None = None) -> frozenset[str]:
    """The ids of a queue as a set (restricted to ``within``), computed once per queue version: queues come from
    :func:`load_queue` as cached tuples, so the per-key work is a hash of the tuple, not a set of it."""
    return frozenset(order) if within is None else frozenset(f for f in order if f in within)


def split_progress(index: SplitIndex, split: SplitView, split_name: str, events: Sequence[LabelEvent],
                   current: Sequence[LabelEvent], positives_order: Sequence[str],
                   candidates: Sequence[str]) -> SplitProgress:
    """Progress of one split from the label log, fast enough to recompute on every key press: the rule of
    ``gonogo-data status`` (:mod:`pipeline.curation.progress`) on the app's cached sets.

    The work grows with the labels, not with the dataset: the split's frame set and the queues' sets are built
    once per version (:func:`frozen`), and only the labels are walked.
    """
    from pipeline.curation.progress import labels_by_annotator, rejected_positives, tally
    from pipeline.curation.sets import primary_from_events

    ids = index.frames[split_name]
    who = primary_from_events(list(events), ids)
    by = labels_by_annotator(current, ids)
    labels = by.get(who, {}) if who else {}
    positives = frozen(tuple(positives_order), ids)
    rejected = rejected_positives(labels, positives)
    counts = tally(who, labels, by, frozen(tuple(candidates)))
    unl = index.unlabeled[split_name]
    return SplitProgress(
        who, counts.hand_go, counts.hand_no_go, counts.unsure,
        sum(1 for f, lab in labels.items() if lab == "no_go" and f in unl),
        min(split.target_positives, len(positives) - rejected), rejected, counts.candidates_remaining,
        split.target_positives, split.target_negatives, counts.kappa, counts.kappa_with, counts.overlap)


# -- images -----------------------------------------------------------------------------------------------------------
def upscale(rgb: npt.NDArray[np.uint8], factor: int) -> npt.NDArray[np.uint8]:
    """Nearest-neighbour upscale: every pixel becomes a ``factor`` x ``factor`` block (no smoothing)."""
    if factor <= 1:
        return rgb
    out = np.repeat(np.repeat(rgb, factor, axis=0), factor, axis=1)
    return np.ascontiguousarray(out)


@dataclass(frozen=True)
class ImageResult:
    """A loaded image (its pixels and the PNG the page sends), or the reason it could not be shown."""

    image: npt.NDArray[np.uint8] | None
    error: str | None = None
    png: bytes | None = None  # the image as stored (128 px): the browser enlarges it, nearest neighbour

    def width(self, scale: int) -> int:
        """Display width in CSS pixels at ``scale``."""
        return int(self.image.shape[1]) * scale if self.image is not None else 0


class ImageCache:
    """A thread-safe LRU of frame images (pixels + PNG bytes) and speed traces, plus a one-thread prefetcher,
    shared by all sessions.

    The page sends each frame's 128 px PNG as it is and the browser enlarges it with ``image-rendering:
    pixelated`` (nearest neighbour): no per-key upscale or PNG encoding of a 512 px image on the server.
    """

    def __init__(self, root: Path, entries: int = IMAGE_CACHE_ENTRIES) -> None:
        self.layout = DatasetLayout(root)
        self.entries = entries
        self._lock = threading.Lock()
        self._items: OrderedDict[tuple[str, str], ImageResult] = OrderedDict()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gonogo-prefetch")

    def _cached(self, key: tuple[str, str]) -> ImageResult | None:
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
            return hit

    def _store(self, key: tuple[str, str], result: ImageResult) -> ImageResult:
        with self._lock:
            self._items[key] = result
            while len(self._items) > self.entries:
                self._items.popitem(last=False)
        return result

    def get(self, image_path: str) -> ImageResult:
        """The frame image at ``image_path`` (relative to the dataset; never outside it)."""
        key = ("image", image_path)
        hit = self._cached(key)
        if hit is not None:
            return hit
        try:
            img = _readonly(load_frame_image(self.layout, image_path, flipped=False))
            result = ImageResult(img, None, encode_png(img))
        except GoNoGoError as err:
            result = ImageResult(None, str(err))
        return self._store(key, result)

    def trace(self, info: FrameInfo) -> bytes:
        """The speed trace of a frame as PNG (drawn once per frame)."""
        key = ("trace", info.frame_id)
        hit = self._cached(key)
        if hit is not None and hit.png is not None:
            return hit.png
        png = encode_png(render_trace(info.trace))
        self._store(key, ImageResult(None, None, png))
        return png

    def prefetch(self, paths: Sequence[str], traces: Sequence[FrameInfo] = ()) -> None:
        """Load images and draw traces in the background (errors are cached like results)."""
        with self._lock:
            todo = [p for p in paths if ("image", p) not in self._items]
            todo_traces = [i for i in traces if ("trace", i.frame_id) not in self._items]
        for p in todo:
            self._pool.submit(self.get, p)
        for info in todo_traces:
            self._pool.submit(self.trace, info)


@st.cache_resource(show_spinner=False, max_entries=4)
def image_cache(root: str, signature: tuple[tuple[str, int, int], ...]) -> ImageCache:
    """The shared image cache of one dataset version."""
    del signature
    return ImageCache(Path(root))


# -- one frame with its context ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeedTrace:
    """Speed around a frame, with Algorithm 1's window ``[i - past, i + future]`` and threshold ``v_th``."""

    sample_index: npt.NDArray[np.int64]
    speed_mps: npt.NDArray[np.float64]
    center: int
    window: tuple[int, int]
    v_th: float


@dataclass(frozen=True)
class FrameInfo:
    """What the page shows next to a frame."""

    frame_id: str
    row: int
    recording: RecordingInfo | None
    recording_id: str
    building: str
    sample_index: int
    stamp_ns: int
    time_utc: str
    t_rel_s: float
    speed_mps: float
    auto_label: str
    image_path: str
    source_index: int
    previous: str | None
    next: str | None
    trace: SpeedTrace


def frame_info(m: Manifest, frame_id: str) -> FrameInfo | None:
    """The frame's metadata, its neighbours in the recording and its speed trace (None for an unknown id)."""
    row = m.row(frame_id)
    if row is None:
        return None
    rid = str(m.value("recording_id", row))
    rows = m.order[rid]
    p = int(m.pos[row])
    prev_id = str(m.frame_ids[rows[p - 1]]) if p > 0 else None
    next_id = str(m.frame_ids[rows[p + 1]]) if p + 1 < len(rows) else None
    rec = m.recordings.get(rid)
    lo, hi = max(0, p - TRACE_HALF_WIDTH), min(len(rows), p + TRACE_HALF_WIDTH + 1)
    around = rows[lo:hi]
    sample = int(m.value("sample_index", row))
    past, future = (rec.past, rec.future) if rec else (5, 3)
    trace = SpeedTrace(m.columns["sample_index"][around].astype(np.int64),
                       m.columns["speed_mps"][around].astype(np.float64), sample,
                       (sample - past, sample + future), rec.v_th if rec else float("nan"))
    stamp = int(m.value("stamp_ns", row))
    when = datetime.fromtimestamp(stamp / 1e9, UTC).isoformat(timespec="milliseconds")
    t_rel = (stamp - rec.first_stamp_ns) / 1e9 if rec else float("nan")
    return FrameInfo(frame_id, row, rec, rid, str(m.value("building", row)), sample, stamp, when, t_rel,
                     float(m.value("speed_mps", row)), str(m.value("auto_label", row)),
                     str(m.value("image_path", row)), int(m.value("source_index", row)), prev_id, next_id, trace)


TRACE_SIZE = (960, 190)  # width, height in pixels
_INK, _GRID, _WINDOW = (40, 40, 40), (225, 225, 225), (214, 230, 250)
_VTH, _CENTER = (214, 39, 40), (255, 127, 14)


def render_trace(trace: SpeedTrace, size: tuple[int, int] = TRACE_SIZE) -> npt.NDArray[np.uint8]:
    """The speed trace as an RGB image (drawn here, so the browser has no chart to lay out on every key).

    Shaded: Algorithm 1's window ``[i - past, i + future]``; dashed red: ``v_th``; orange: the frame; black: speed.
    """
    import cv2

    w, h = size
    left, right, top, bottom = 52, 12, 22, 30
    img = np.full((h, w, 3), 255, np.uint8)
    xs, vs = trace.sample_index.astype(np.float64), trace.speed_mps.astype(np.float64)
    finite = vs[np.isfinite(vs)]
    vth = trace.v_th if np.isfinite(trace.v_th) else 0.0
    y_lo = min(0.0, float(finite.min()) if finite.size else 0.0)
    y_hi = max(vth * 1.5, float(finite.max()) if finite.size else 0.0, 0.1) * 1.1
    x_lo = float(min(xs.min(), trace.window[0])) - 0.5 if xs.size else trace.center - 1.0
    x_hi = float(max(xs.max(), trace.window[1])) + 0.5 if xs.size else trace.center + 1.0

    def px(x: float) -> int:
        return round(left + (x - x_lo) / (x_hi - x_lo) * (w - left - right))

    def py(v: float) -> int:
        return round(h - bottom - (v - y_lo) / (y_hi - y_lo) * (h - top - bottom))

    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
    cv2.rectangle(img, (px(trace.window[0] - 0.5), top), (px(trace.window[1] + 0.5), h - bottom), _WINDOW, -1)
    tick = next(t for t in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0) if (y_hi - y_lo) / t <= 5)
    for v in np.arange(np.ceil(y_lo / tick) * tick, y_hi, tick):
        cv2.line(img, (left, py(v)), (w - right, py(v)), _GRID, 1)
        cv2.putText(img, f"{v:.1f}", (6, py(v) + 4), font, scale, _INK, 1, cv2.LINE_AA)
    step = max(1, int(np.ceil((x_hi - x_lo) / 16)))
    for x in range(int(np.ceil(x_lo)), int(x_hi) + 1):
        if x % step == 0:
            cv2.line(img, (px(x), h - bottom), (px(x), h - bottom + 4), _INK, 1)
            cv2.putText(img, str(x), (px(x) - 8, h - bottom + 17), font, scale, _INK, 1, cv2.LINE_AA)
    if np.isfinite(trace.v_th):
        for x0 in range(left, w - right, 14):
            cv2.line(img, (x0, py(vth)), (min(x0 + 8, w - right), py(vth)), _VTH, 2)
    cv2.line(img, (px(trace.center), top), (px(trace.center), h - bottom), _CENTER, 2)
    pts = [(px(x), py(v)) if np.isfinite(v) else None for x, v in zip(xs, vs, strict=True)]
    for a, b in itertools.pairwise(pts):
        if a is not None and b is not None:
            cv2.line(img, a, b, _INK, 2, cv2.LINE_AA)
    for p in pts:
        if p is not None:
            cv2.circle(img, p, 3, _INK, -1, cv2.LINE_AA)
    label = (f"speed (m/s) by sample (3 fps) | shaded: Algorithm 1 window [i-{trace.center - trace.window[0]}, "
             f"i+{trace.window[1] - trace.center}] | dashed: v_th = {trace.v_th:g} m/s | orange: this frame")
    cv2.putText(img, label, (left, 15), font, scale, _INK, 1, cv2.LINE_AA)
    cv2.line(img, (left, h - bottom), (w - right, h - bottom), _INK, 1)
    return img


def image_path_of(m: Manifest, frame_id: str) -> str | None:
    row = m.row(frame_id)
    return None if row is None else str(m.value("image_path", row))


# -- the uncropped source frame ----------------------------------------------------------------------------------------
def source_candidates(path: str, dataset_root: Path) -> list[Path]:
    """Where a recording's log may be: its path as given at ingest (relative paths were relative to where ingest
    ran, so also try them next to the dataset)."""
    p = Path(path)
    if p.is_absolute():
        return [p]
    out: list[Path] = []
    for base in (Path.cwd(), dataset_root, dataset_root.parent):
        cand = base / p
        if cand not in out:
            out.append(cand)
    return out


def source_frame(m: Manifest, info: FrameInfo, dataset_root: Path | None = None) -> ImageResult:
    """The uncropped camera frame from the original log, when that log is still readable and unchanged.

    Only the log named in ``recordings.parquet`` is opened, only when the person asks, only through the pipeline's
    log readers (never as a plain file), and only after its content-derived id matches the recording's: a file
    that was replaced or edited since ingest is not shown.
    """
    from pipeline.readers import decode_frame, discover_sources, open_source, recording_identity

    rec = info.recording
    if rec is None:
        return ImageResult(None, f"{info.recording_id}: recording not in recordings.parquet")
    found = [p for p in source_candidates(rec.path, dataset_root or Path.cwd()) if p.exists()]
    if not found:
        return ImageResult(None, f"{rec.path}: source log not found (moved or deleted since ingest)")
    try:
        spec = None
        for src in found:
            specs, _ = discover_sources([src])
            if specs and recording_identity(specs[0]).recording_id == rec.recording_id:
                spec = specs[0]
                break
        if spec is None:
            return ImageResult(None, f"{found[0]}: the file changed since ingest (its content id differs)")
        src = spec.path
        with open_source(spec) as reader:
            for raw in reader.iter_camera(rec.camera_topic):
                if raw.index == info.source_index:
                    return ImageResult(np.ascontiguousarray(decode_frame(raw, source=src)))
                if raw.index > info.source_index:
                    break
    except GoNoGoError as err:
        return ImageResult(None, str(err))
    except (OSError, ValueError) as err:
        return ImageResult(None, f"{rec.path}: cannot read the source frame ({err})")
    return ImageResult(None, f"{rec.path}: camera message {info.source_index} not found")
