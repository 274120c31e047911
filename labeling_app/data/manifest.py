"""The dataset and its frame manifest as the app reads them: one shared, read-only :class:`Manifest` per
dataset version, and what the page shows about one frame (:func:`frame_info`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow.compute as pc
import streamlit as st

from labeling_app.data.speed_chart import SpeedTrace
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.manifest import read_frames, read_recordings
from pipeline.errors import DatasetError
from schemas.layout import DatasetLayout

SCALE = 4  # 128 px -> 512 px, nearest neighbour

NEIGHBOUR_SCALE = 2

TRACE_HALF_WIDTH = 24  # samples either side of the frame in the speed trace

_FRAME_COLUMNS = ["frame_id", "recording_id", "building", "sample_index", "stamp_ns", "log_time_ns",
                  "source_index", "lens", "image_path", "speed_mps", "auto_label"]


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


def readonly(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
    a.setflags(write=False)
    return a


def build_manifest(layout: DatasetLayout) -> Manifest:
    """Read the frames (unflipped) and recordings of a dataset into a :class:`Manifest`."""
    table = read_frames(layout, columns=[*_FRAME_COLUMNS, "flipped"])
    table = table.filter(pc.invert(table["flipped"])).select(_FRAME_COLUMNS)
    cols: dict[str, npt.NDArray[Any]] = {}
    for name in _FRAME_COLUMNS:
        arr = table[name].to_numpy(zero_copy_only=False)
        cols[name] = readonly(np.asarray(arr).copy())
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
            rows = readonly(by[s:e].astype(np.int64))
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
    return Manifest(readonly(frame_ids), MappingProxyType(cols), MappingProxyType(index),
                    MappingProxyType(order), readonly(pos), MappingProxyType(recs))


@st.cache_resource(show_spinner="Reading the frame manifest…", max_entries=4)
def load_manifest(root: str, signature: tuple[tuple[str, int, int], ...]) -> Manifest:
    """One shared, read-only :class:`Manifest` per dataset version (``signature`` from :func:`manifest_signature`)."""
    del signature  # part of the cache key only
    return build_manifest(DatasetLayout(Path(root)))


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


def image_path_of(m: Manifest, frame_id: str) -> str | None:
    row = m.row(frame_id)
    return None if row is None else str(m.value("image_path", row))
