"""The frames of a split: the unflipped frames, the seeded order, the fingerprint and each split's parts.

The helpers :func:`pipeline.curation.split.make_split` and every reader of a split (sets, status, export) use to
pick a split's frames: the seeded order by ``sha256(seed, kind, frame_id)``, the split fingerprint, the part of a
split its queues draw from, and the checks that no building, recording or frame is on two sides and that the
dataset has not changed since the split.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.curation.calibration import CalibrationPlan, plan_calibration
from pipeline.curation.split_info import SplitInfo, format_version
from pipeline.dataset.manifest import read_frames
from pipeline.dataset.near_duplicates import representatives
from pipeline.errors import SplitError
from pipeline.labels.store import unflipped_id
from schemas.digest import canonical_sha256
from schemas.layout import DatasetLayout

_FRAME_COLUMNS = ["frame_id", "recording_id", "building", "flipped", "auto_label", "stamp_ns", "image_path",
                  "sample_index", "view_group"]



def order_key(seed: int, kind: str, frame_id: str) -> str:
    """The seeded sort key of a frame in the ``kind`` order (``positives``, ``candidates``, ``overlap``)."""
    return hashlib.sha256(f"{seed}\x00{kind}\x00{frame_id}".encode()).hexdigest()



def seeded_order(frame_ids: Iterable[str], seed: int, kind: str) -> list[str]:
    """``frame_ids`` in the seeded ``kind`` order (independent of the input order)."""
    return sorted(set(frame_ids), key=lambda f: (order_key(seed, kind, f), f))



def unflipped_frames(layout: DatasetLayout) -> pa.Table:
    """Every unflipped frame (``frame_id``, ``recording_id``, ``building``, ``auto_label``, ``stamp_ns``,
    ``image_path``), sorted by ``frame_id``."""
    frames = read_frames(layout, columns=_FRAME_COLUMNS)
    frames = frames.filter(pc.invert(frames.column("flipped"))).drop_columns(["flipped"])
    return frames.sort_by("frame_id")



def split_fingerprint(frames: pa.Table, test: Sequence[str], train: Sequence[str], seed: int, positives: int,
                      negatives: int, val: Sequence[str] = (), calibration: CalibrationPlan | None = None) -> str:
    """Fingerprint of the split inputs (see the module docstring; a format-1 split keeps its format-1 value)."""
    rows = list(zip(frames.column("frame_id").to_pylist(), frames.column("building").to_pylist(),
                    frames.column("auto_label").to_pylist(), strict=True))
    doc: dict[str, object] = {
        "format_version": format_version(val, calibration), "test_buildings": sorted(test),
        "train_buildings": sorted(train), "seed": seed, "target_positives": positives,
        "target_negatives": negatives, "frames": sorted(rows),
    }
    if val:
        doc["val_buildings"] = sorted(val)
    if calibration is not None:
        doc["calibration"] = calibration.to_json()
    return canonical_sha256(doc)



def frame_roles(frames: pa.Table, info: SplitInfo) -> list[str]:
    """Each frame's part: ``calibration``, ``guard`` or ``evaluation`` (every frame without calibration parts)."""
    if info.calibration is None:
        return ["evaluation"] * frames.num_rows
    return info.calibration.table_roles(frames)



def split_part(frames: pa.Table, info: SplitInfo, split: str, *, evaluation_only: bool = True) -> pa.Table:
    """The frames of ``split`` (needs ``building``; with ``evaluation_only``, also ``recording_id`` and
    ``stamp_ns``): by default only its evaluation part, the frames its queues and sets may hold."""
    part = frames.filter(pc.is_in(frames.column("building"), pa.array(info.buildings(split), pa.string())))
    if not evaluation_only or info.calibration is None or split == "train":
        return part
    return part.filter(pa.array([r == "evaluation" for r in frame_roles(part, info)], pa.bool_()))



def queue_part(frames: pa.Table, info: SplitInfo, split: str) -> pa.Table:
    """The evaluation part of ``split`` less the near-duplicates of another frame's view
    (:mod:`pipeline.dataset.near_duplicates`): the frames its queues are drawn from."""
    return representatives(split_part(frames, info, split))[0]



def check_no_overlap(frames: pa.Table, test_buildings: Sequence[str], val_buildings: Sequence[str] = ()) -> None:
    """Refuse a split where a building, recording, frame or flipped twin would be in two of train, val and test.

    ``frames`` may hold flipped rows too (a ``:flip`` id is checked through its unflipped twin).

    Raises:
        SplitError: naming the first few items found on two sides.
    """
    test_set, val_set = set(test_buildings), set(val_buildings)
    sides: dict[str, dict[str, set[str]]] = {"building": {}, "recording": {}, "frame": {}}
    for fid, rec, building in zip(frames.column("frame_id").to_pylist(), frames.column("recording_id").to_pylist(),
                                  frames.column("building").to_pylist(), strict=True):
        side = "test" if building in test_set else "val" if building in val_set else "train"
        sides["building"].setdefault(building, set()).add(side)
        sides["recording"].setdefault(rec, set()).add(side)
        sides["frame"].setdefault(unflipped_id(fid), set()).add(side)
    for what, seen in sides.items():
        both = sorted(k for k, v in seen.items() if len(v) > 1)
        if both:
            where = "both train and test" if not val_set else "two of train, val and test"
            raise SplitError(f"{what}s {both[:5]}", f"{len(both)} {what}(s) would be in {where}",
                             "a recording ingested under two buildings must be re-ingested under one")






def check_split_current(layout: DatasetLayout, info: SplitInfo, frames: pa.Table | None = None) -> None:
    """Refuse a split whose inputs changed since (frames re-ingested, recordings added or removed).

    Raises:
        SplitError: the dataset changed since the split.
    """
    frames = unflipped_frames(layout) if frames is None else frames
    known = set(frames.column("building").to_pylist())
    new_buildings = sorted(known - set(info.test_buildings) - set(info.train_buildings) - set(info.val_buildings))
    if new_buildings:
        raise SplitError(layout.split_json, f"building(s) {', '.join(new_buildings)} were ingested after the split",
                         "re-run `gonogo-data split` (labels are kept)")
    plan = info.calibration
    if plan is not None:  # redrawn from today's frames: a new or changed recording of a held-out building shows
        plan = plan_calibration(frames, {b.building: b.split for b in plan.buildings}, seed=info.seed,
                                guard_s=plan.guard_s, head_fraction=plan.head_fraction,
                                recording_share=plan.recording_share, recordings=plan.recordings)
    fp = split_fingerprint(frames, info.test_buildings, info.train_buildings, info.seed, info.target_positives,
                           info.target_negatives, info.val_buildings, plan)
    if fp != info.fingerprint:
        raise SplitError(layout.split_json, "the dataset's frames changed since the split",
                         "re-run `gonogo-data split` with the same options (labels are kept)")
