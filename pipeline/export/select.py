"""Which frames an export holds, and with which label: shared by every export format.

A frame's exported label is its hand label where a person gave one (``go`` / ``no_go``; an ``unsure`` leaves the
frame without a class), else Algorithm 1's (``go`` for an auto-positive frame), else none. The hand labels are
those of ``--annotator`` or, without it, of each split's primary annotator (the first to label a frame of the split,
as for `gonogo-data sets`). ``--include auto`` keeps every frame with a label from either, ``labeled`` only frames a
person labelled, ``all`` every frame (the unlabelled ones carry no class). Flipped twins are an augmentation and are
left out unless ``--flipped``. Every frame left out is counted, by reason (:class:`LeftOut`).

Frames come out in a fixed order (split, building, recording, time, twin), read in batches, so an export of
100,000 frames holds one batch of images at a time.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, fields

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.curation.sets import primary_from_events
from pipeline.curation.split_frames import frame_roles
from pipeline.curation.split_info import SplitInfo, check_split_present, load_split
from pipeline.dataset.images import encode_png, load_frame_image
from pipeline.dataset.manifest import read_frames, read_recordings
from pipeline.errors import ExportError
from pipeline.labels.keys import export_name
from pipeline.labels.store import LabelStore, unflipped_id
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout
from schemas.tables import SPLITS

SPLIT_CHOICES = (*SPLITS, "all")
INCLUDE_CHOICES = ("auto", "labeled", "all")
CLASS_NAMES = ("no_go", "go")  # class index 0 and 1 (a frame without a class is -1)
UNSPLIT = "unsplit"  # the split name of frames outside any split (no split.json, or a building added since)
ALGORITHM1 = "algorithm1"
HAND = "hand"
LABEL_SOURCES_EXPORTED = (ALGORITHM1, HAND)
BATCH_ROWS = 256  # frames read (and images held) at a time


@dataclass(frozen=True)
class ExportOptions:
    """What to export (the options of `gonogo-data export`)."""

    split: str = "all"
    include: str = "auto"
    flipped: bool = False
    annotator: str | None = None

    def __post_init__(self) -> None:
        if self.split not in SPLIT_CHOICES:
            raise ExportError("--split", f"unknown split {self.split!r}", f"use one of {', '.join(SPLIT_CHOICES)}")
        if self.include not in INCLUDE_CHOICES:
            raise ExportError("--include", f"unknown value {self.include!r}",
                              f"use one of {', '.join(INCLUDE_CHOICES)}")
        if self.annotator is not None and not self.annotator.strip():
            raise ExportError("--annotator", "empty annotator name", "pass --annotator NAME or leave it out")


@dataclass(frozen=True)
class ExportFrame:
    """One exported frame: its manifest row, its split and its resolved label."""

    frame_id: str
    recording_id: str
    recording: str  # the source's file or folder name
    building: str
    split: str  # train, val, test or unsplit
    part: str  # evaluation, calibration or guard (see data/README.md, "Splits")
    sample_index: int
    stamp_ns: int
    lens: str
    flipped: bool
    image_path: str
    image_size: int
    speed_mps: float
    speed_source: str | None
    x_m: float
    y_m: float
    yaw_rad: float
    auto_label: str
    label: str | None  # go, no_go, or None (no class)
    label_source: str | None  # algorithm1, hand, or None
    annotator: str | None  # whose hand label (None for Algorithm 1 and unlabelled frames)
    hand_label: str | None  # the annotator's current label, unsure included

    @property
    def name(self) -> str:
        """The file-system-safe name of the frame's exported image (no extension)."""
        return export_name(self.frame_id)

    @property
    def class_index(self) -> int:
        """1 for go, 0 for no_go, -1 without a class."""
        return -1 if self.label is None else CLASS_NAMES.index(self.label)


_FIELDS = [f.name for f in fields(ExportFrame)]


@dataclass(frozen=True)
class LeftOut:
    """Frames of the dataset an export does not hold, by reason."""

    flipped: int = 0  # flipped twins (without --flipped)
    other_split: int = 0  # frames of the splits not asked for
    unlabeled: int = 0  # no label from a person nor from Algorithm 1
    unsure: int = 0  # the annotator said unsure
    algorithm1_only: int = 0  # --include labeled: an Algorithm 1 label without a hand label

    def lines(self) -> list[str]:
        why = {"flipped": "flipped twins (pass --flipped to export them)",
               "other_split": "frames of other splits",
               "unlabeled": "frames without a label (pass --include all to export them without a class)",
               "unsure": "frames the annotator marked unsure (no class; --include all exports them)",
               "algorithm1_only": "frames labelled by Algorithm 1 only (--include labeled)"}
        return [f"{getattr(self, k)} {text}" for k, text in why.items() if getattr(self, k)]


@dataclass(frozen=True)
class SplitCounts:
    """Exported frames of one split: by class and by label source."""

    split: str
    frames: int
    go: int
    no_go: int
    no_class: int
    algorithm1: int
    hand: int
    annotator: str | None


@dataclass(frozen=True)
class Algorithm1Params:
    """One set of Algorithm 1 parameters used by recordings of the export."""

    v_th: float
    past: int
    future: int
    fps: float
    recordings: int


@dataclass(frozen=True)
class Selection:
    """The frames of an export, in order, with the counts of what was kept and left out."""

    layout: DatasetLayout
    options: ExportOptions
    table: pa.Table  # one row per exported frame, the columns of ExportFrame, in export order
    counts: tuple[SplitCounts, ...]
    left_out: LeftOut
    algorithm1: tuple[Algorithm1Params, ...]
    split_info: SplitInfo | None
    warnings: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.table.num_rows)

    @property
    def splits(self) -> tuple[str, ...]:
        """The splits holding at least one exported frame, in export order."""
        return tuple(c.split for c in self.counts if c.frames)

    def frames(self, split: str | None = None, *, sort_by_name: bool = False) -> Iterator[ExportFrame]:
        """The exported frames (of ``split`` only, if given), :data:`BATCH_ROWS` at a time from the table."""
        table = self.table
        if split is not None:
            table = table.filter(pc.equal(table.column("split"), split))
        if sort_by_name:
            names = [export_name(str(f)) for f in table.column("frame_id").to_pylist()]
            order = sorted(range(len(names)), key=names.__getitem__)
            table = table.take(pa.array(order, pa.int64()))
        for batch in table.to_batches(max_chunksize=BATCH_ROWS):
            for row in batch.to_pylist():
                yield ExportFrame(**row)

    def image_bytes(self, frame: ExportFrame) -> bytes:
        """The frame's PNG: the dataset's file as it is, or mirrored (and re-encoded) for a flipped twin.

        Raises:
            ExportError: the image is missing or unreadable.
        """
        try:
            if frame.flipped:
                return encode_png(load_frame_image(self.layout, frame.image_path, flipped=True))
            return self.layout.resolve(frame.image_path).read_bytes()
        except (OSError, GoNoGoError) as err:
            raise ExportError(frame.image_path, f"image of frame {frame.frame_id} missing or unreadable ({err})",
                              "re-run `gonogo-data ingest` for its recording") from err


def _annotators(store: LabelStore | None, options: ExportOptions, groups: dict[str, set[str]]
                ) -> tuple[dict[str, str | None], dict[str, dict[str, str]]]:
    """Per split, whose hand labels count; and those annotators' current labels (frame -> label)."""
    if store is None:
        if options.annotator is not None:
            raise ExportError(options.annotator, "annotator has no labels in this dataset (no labels yet)",
                              "leave out --annotator")
        return dict.fromkeys(groups), {}
    events = store.events()
    if options.annotator is not None:
        who = options.annotator.strip()
        known = sorted({e.annotator for e in events})
        if who not in known:
            raise ExportError(who, "annotator has no labels in this dataset",
                              f"pick one of: {', '.join(known) or '(none yet)'}")
        chosen: dict[str, str | None] = dict.fromkeys(groups, who)
    else:
        chosen = {split: primary_from_events(events, ids) for split, ids in groups.items()}
    current: dict[str, dict[str, str]] = {}
    for e in store.current():
        if e.annotator in chosen.values():
            current.setdefault(e.annotator, {})[e.frame_id] = e.label
    return chosen, current


def _check_split(info: SplitInfo | None, split: str) -> None:
    if split == "all":
        return
    if info is None:
        raise ExportError(f"--split {split}", "the dataset has no split yet",
                          "run `gonogo-data split` first, or pass --split all")
    try:
        check_split_present(info, split)
    except GoNoGoError as err:
        raise ExportError(f"--split {split}", err.problem, err.hint) from err


def _frame_label(hand: str | None, auto_label: object) -> tuple[str | None, str | None]:
    """A frame's exported ``(label, label_source)``: a hand GO / NO GO, a hand unsure (no label), Algorithm 1's GO
    on an auto-positive frame, else none."""
    if hand in ("go", "no_go"):
        return hand, HAND
    if hand == "unsure":
        return None, HAND
    if auto_label == "positive":
        return "go", ALGORITHM1
    return None, None


def select_frames(layout: DatasetLayout, options: ExportOptions, *, recording_ids: set[str] | None = None
                  ) -> Selection:
    """Resolve the frames, splits and labels of an export (see the module docstring).

    Args:
        layout: the dataset.
        options: split, include, flipped and annotator.
        recording_ids: only these recordings (the mcap export's one recording).

    Raises:
        ExportError: a split asked for that the dataset does not have, an unknown annotator, or a missing image.
    """
    info = load_split(layout) if layout.split_json.exists() else None
    _check_split(info, options.split)
    frames = read_frames(layout)
    if recording_ids is not None:
        frames = frames.filter(pc.is_in(frames.column("recording_id"), pa.array(sorted(recording_ids))))
    recs = read_recordings(layout).to_pylist()
    rec_name = {str(r["recording_id"]): str(r["name"]) for r in recs}
    rec_size = {str(r["recording_id"]): int(r["image_size"]) for r in recs}
    cols = {n: frames.column(n).to_pylist() for n in frames.column_names}
    n = frames.num_rows
    splits = [(info.split_of(b) if info is not None else None) or UNSPLIT for b in cols["building"]]
    parts = frame_roles(frames, info) if info is not None else ["evaluation"] * n
    groups: dict[str, set[str]] = {}
    for fid, split, flipped in zip(cols["frame_id"], splits, cols["flipped"], strict=True):
        if not flipped:
            groups.setdefault(split, set()).add(str(fid))
    store = LabelStore(layout.labels_db) if layout.labels_db.exists() else None
    chosen, current = _annotators(store, options, groups)

    left = {f.name: 0 for f in fields(LeftOut)}
    out: dict[str, list[object]] = {k: [] for k in (*_FIELDS, "_rank")}
    split_rank = {s: i for i, s in enumerate((*SPLITS, UNSPLIT))}
    for i in range(n):
        split, flipped, fid = splits[i], bool(cols["flipped"][i]), str(cols["frame_id"][i])
        if options.split != "all" and split != options.split:
            left["other_split"] += 1
            continue
        if flipped and not options.flipped:
            left["flipped"] += 1
            continue
        who = chosen.get(split)
        hand = current.get(who, {}).get(unflipped_id(fid)) if who is not None else None
        label, source = _frame_label(hand, cols["auto_label"][i])
        if options.include != "all":
            if label is None:
                left["unsure" if hand == "unsure" else "unlabeled"] += 1
                continue
            if options.include == "labeled" and source != HAND:
                left["algorithm1_only"] += 1
                continue
        rid = str(cols["recording_id"][i])
        row: dict[str, object] = {
            "frame_id": fid, "recording_id": rid, "recording": rec_name.get(rid, rid),
            "building": cols["building"][i], "split": split, "part": parts[i],
            "sample_index": cols["sample_index"][i], "stamp_ns": cols["stamp_ns"][i], "lens": cols["lens"][i],
            "flipped": flipped, "image_path": cols["image_path"][i], "image_size": rec_size.get(rid, 128),
            "speed_mps": cols["speed_mps"][i], "speed_source": cols["speed_source"][i], "x_m": cols["x_m"][i],
            "y_m": cols["y_m"][i], "yaw_rad": cols["yaw_rad"][i], "auto_label": cols["auto_label"][i],
            "label": label, "label_source": source, "annotator": who if source == HAND else None,
            "hand_label": hand, "_rank": split_rank[split],
        }
        for k, v in row.items():
            out[k].append(v)
    table = pa.table(out).sort_by([("_rank", "ascending"), ("building", "ascending"),
                                   ("recording_id", "ascending"), ("stamp_ns", "ascending"),
                                   ("flipped", "ascending")]).drop_columns(["_rank"]) if out["frame_id"] else \
        pa.table({k: pa.array([], _ARROW_TYPES[k]) for k in _FIELDS})
    table = table.cast(pa.schema([(k, _ARROW_TYPES[k]) for k in _FIELDS]))
    _check_images(layout, table)
    counts = _counts(table, chosen)
    used = set(table.column("recording_id").to_pylist())
    return Selection(layout, options, table, counts, LeftOut(**left), _algorithm1(recs, used), info)


_ARROW_TYPES: dict[str, pa.DataType] = {
    "frame_id": pa.string(), "recording_id": pa.string(), "recording": pa.string(), "building": pa.string(),
    "split": pa.string(), "part": pa.string(), "sample_index": pa.int32(), "stamp_ns": pa.int64(),
    "lens": pa.string(), "flipped": pa.bool_(), "image_path": pa.string(), "image_size": pa.int32(),
    "speed_mps": pa.float64(), "speed_source": pa.string(), "x_m": pa.float64(), "y_m": pa.float64(),
    "yaw_rad": pa.float64(), "auto_label": pa.string(), "label": pa.string(), "label_source": pa.string(),
    "annotator": pa.string(), "hand_label": pa.string(),
}


def _check_images(layout: DatasetLayout, table: pa.Table) -> None:
    """Refuse, before anything is written, an export some of whose images are missing."""
    missing = [p for p in dict.fromkeys(str(x) for x in table.column("image_path").to_pylist())
               if not layout.resolve(p).is_file()]
    if missing:
        raise ExportError(layout.root, f"{len(missing)} image(s) of exported frames are missing "
                          f"(first: {', '.join(missing[:3])})", "re-run `gonogo-data ingest` for their recordings")


def _counts(table: pa.Table, chosen: dict[str, str | None]) -> tuple[SplitCounts, ...]:
    tally: dict[str, list[int]] = {}
    for split, label, source in zip(*(table.column(c).to_pylist() for c in ("split", "label", "label_source")),
                                    strict=True):
        t = tally.setdefault(split, [0, 0, 0, 0, 0, 0])
        t[0] += 1
        t[1 if label == "go" else 2 if label == "no_go" else 3] += 1
        t[4] += source == ALGORITHM1
        t[5] += source == HAND
    return tuple(SplitCounts(s, tally[s][0], tally[s][1], tally[s][2], tally[s][3], tally[s][4], tally[s][5],
                             chosen.get(s)) for s in (*SPLITS, UNSPLIT) if s in tally)


def _algorithm1(recs: list[dict[str, object]], used: set[object]) -> tuple[Algorithm1Params, ...]:
    combos: dict[tuple[float, int, int, float], int] = {}
    for r in recs:
        if r["recording_id"] in used:
            key = (float(str(r["v_th"])), int(str(r["past"])), int(str(r["future"])),
                   float(str(r.get("sample_hz") or r["fps"])))
            combos[key] = combos.get(key, 0) + 1
    return tuple(Algorithm1Params(*k, v) for k, v in sorted(combos.items()))
