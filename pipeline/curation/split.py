"""`gonogo-data split`: train/val/test by building, the seeded positive sample and the NO GO candidate queue.

Every frame goes to ``train``, ``val`` (only with validation buildings) or ``test`` by its building. With
calibration parts (the default when there are validation buildings; see :mod:`pipeline.curation.calibration`), each
validation and test building also sets aside a calibration part that no queue draws from: the ``val`` and
``test`` queues hold only the building's evaluation part. Per split, two ordered lists of unflipped frame ids
are written (tables ``positives`` and ``candidates``):

- ``sets/<split>/positives.parquet``: *every* auto-positive frame of the split in a seeded order; the set is the
  first ``target_positives`` of them that the primary annotator did not reject.
- ``sets/<split>/candidates.parquet``: a prefix of the seeded order of the split's unlabelled (``auto_label ==
  'unlabeled'``) frames: the queue a person labels to find the NO GO frames. Its initial length is
  ``CANDIDATE_FACTOR`` x the NO GO target (at least every already hand-labelled candidate); it grows on demand.

The seeded order is by ``sha256(seed, kind, frame_id)``: it depends only on the seed and the frame ids, so the
order of a building's frames does not change when another building moves to the other split or a new recording
is ingested (its frames slot in between). The split fingerprint is the sha256 of the canonical JSON of every
input (the unflipped frames with building and auto label, the buildings, the seed, the targets and, when there
are any, the validation buildings and the calibration plan): the same inputs give byte-identical files and the
same fingerprint. A split without validation buildings or calibration parts is written exactly as by format 1.
Labels live in ``labels.sqlite`` and are never touched by a split, so re-splitting keeps every hand label.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NotRequired, TypedDict

import pyarrow as pa
import pyarrow.compute as pc

from pipeline import __version__
from pipeline.curation.calibration import MIN_GUARD_S, CalibrationJson, CalibrationPlan, plan_calibration
from pipeline.curation.queues import (
    check_split_name,
    initial_queue_length,
    read_queue_ids,
    write_candidates,
    write_positives,
)
from pipeline.dataset.manifest import read_frames
from pipeline.dataset.near_duplicates import representatives
from pipeline.errors import SplitError
from pipeline.labels.store import LabelStore, unflipped_id
from schemas.digest import canonical_sha256
from schemas.errors import GoNoGoError
from schemas.io import atomic_write_json
from schemas.layout import DatasetLayout
from schemas.tables import SPLITS

SPLIT_FORMAT_VERSION = 2  # 2: validation buildings and calibration parts (a split with neither is written as 1)
_FRAME_COLUMNS = ["frame_id", "recording_id", "building", "flipped", "auto_label", "stamp_ns", "image_path",
                  "sample_index", "view_group"]


class SplitJsonPart(TypedDict):
    """One split's entry in ``split.json``."""

    buildings: list[str]
    recordings: int
    frames: int  # unflipped frames
    auto_positive: int  # unflipped auto-positive frames (length of positives.parquet)
    unlabeled: int  # unflipped unlabelled frames (the pool the candidate queue is drawn from)
    calibration_frames: NotRequired[int]  # unflipped frames of the calibration parts (val/test, with calibration)
    calibration_auto_positive: NotRequired[int]  # their auto-positives (what a calibration may read)
    guard_frames: NotRequired[int]  # unflipped frames dropped around head boundaries
    near_duplicates: NotRequired[int]  # frames collapsed into another frame's view (pipeline.dataset.near_duplicates)


class CalibrationDoc(CalibrationJson):
    """``split.json``'s ``calibration``: the plan, its fingerprint and per-building counts (not fingerprinted)."""

    fingerprint: str  # sha256 of the canonical JSON of the plan
    counts: dict[str, dict[str, int]]  # building -> calibration_frames, calibration_auto_positive, guard_frames


class RankingJson(TypedDict):
    """``split.json``'s ``ranking``: which model ordered a split's candidate queue (not part of the fingerprint)."""

    split: str  # the ranked split (train: a ranked evaluation set would be biased)
    order: str  # anomaly (the unsupervised anomaly score A) or model (P(NO GO) of an FC variant)
    model: str  # the run directory, as given
    variant: str  # the variant scored (`gan+invgen` for the anomaly score)
    fingerprint: str  # sha256 of the scoring checkpoints' bytes
    scored: int  # candidates scored (every unlabelled frame of the split)
    ranked_at: str  # UTC, ISO 8601


class SplitJson(TypedDict):
    """``split.json``: written last by `gonogo-data split`, so its presence means the split is complete."""

    format_version: int
    tool_version: str
    test_buildings: list[str]
    train_buildings: list[str]
    seed: int
    target_positives: int
    target_negatives: int
    fingerprint: str  # sha256 of the canonical JSON of the inputs
    splits: dict[str, SplitJsonPart]
    val_buildings: NotRequired[list[str]]  # format 2, only with validation buildings
    calibration: NotRequired[CalibrationDoc]  # format 2, only with calibration parts
    ranking: NotRequired[RankingJson]  # only after `gonogo-train rank --order anomaly|model`


@dataclass(frozen=True)
class RankingInfo:
    """Typed view of ``split.json``'s ``ranking``."""

    split: str
    order: str
    model: str
    variant: str
    fingerprint: str
    scored: int
    ranked_at: str

    @property
    def model_name(self) -> str:
        """The run directory's last part (for short displays)."""
        return self.model.rstrip("/").rsplit("/", 1)[-1] or self.model

    @classmethod
    def from_json(cls, doc: RankingJson) -> RankingInfo:
        return cls(str(doc["split"]), str(doc["order"]), str(doc["model"]), str(doc["variant"]),
                   str(doc["fingerprint"]), int(doc["scored"]), str(doc["ranked_at"]))


@dataclass(frozen=True)
class SplitInfo:
    """Typed view of ``split.json``."""

    test_buildings: tuple[str, ...]
    train_buildings: tuple[str, ...]
    seed: int
    target_positives: int
    target_negatives: int
    fingerprint: str
    val_buildings: tuple[str, ...] = ()
    calibration: CalibrationPlan | None = None
    ranking: RankingInfo | None = None  # how the train candidates were ranked (None: seeded random order)

    @property
    def splits(self) -> tuple[str, ...]:
        """The splits this split has, in :data:`SPLITS` order (``val`` only with validation buildings)."""
        return tuple(s for s in SPLITS if s != "val" or self.val_buildings)

    def buildings(self, split: str) -> tuple[str, ...]:
        """The buildings of ``split`` (``train``, ``val`` or ``test``; ``val`` is empty without validation
        buildings)."""
        check_split_name(split)
        return {"test": self.test_buildings, "val": self.val_buildings}.get(split, self.train_buildings)

    def split_of(self, building: str) -> str | None:
        """The split of ``building`` (None for a building outside the split)."""
        for split in self.splits:
            if building in self.buildings(split):
                return split
        return None


@dataclass(frozen=True)
class SplitCounts:
    """Sizes of one split after `split`."""

    split: str
    buildings: tuple[str, ...]
    recordings: int
    frames: int
    auto_positive: int
    unlabeled: int
    candidates: int  # length of the candidate queue written
    calibration_frames: int = 0  # unflipped frames of the calibration parts (val/test with calibration)
    calibration_auto_positive: int = 0
    guard_frames: int = 0
    near_duplicates: int = 0  # frames collapsed into another frame's view, in no queue


@dataclass(frozen=True)
class SplitReport:
    """What `make_split` did."""

    info: SplitInfo
    counts: tuple[SplitCounts, ...]
    warnings: tuple[str, ...]
    changes: tuple[str, ...] = field(default=())  # what changed against the previous split (empty if none)
    previous_fingerprint: str | None = None

    def render(self) -> str:
        """Human-readable summary (one line per split, then the changes)."""
        lines = [f"split {self.info.fingerprint[:12]} (seed {self.info.seed}, targets "
                 f"{self.info.target_positives} positives / {self.info.target_negatives} NO GO)"]
        for c in self.counts:
            lines.append(f"  {c.split:5s} {', '.join(c.buildings)}: {c.recordings} recordings, {c.frames} frames, "
                         f"{c.auto_positive} auto-positive, {c.unlabeled} unlabelled, queue of {c.candidates}"
                         + (f"; {c.near_duplicates} near-duplicate frames collapsed into the view they repeat"
                            if c.near_duplicates else ""))
            if self.info.calibration is not None and c.split != "train":
                lines.append(f"        calibration part {c.calibration_frames} frames ({c.calibration_auto_positive} "
                             f"auto-positive), {c.guard_frames} guard frames dropped; queues from the rest")
        if self.previous_fingerprint is None:
            lines.append("  first split of this dataset")
        elif not self.changes:
            lines.append("  unchanged: same inputs and seed as the previous split")
        else:
            lines.append(f"  changed from split {self.previous_fingerprint[:12]}:")
            lines.extend(f"    {c}" for c in self.changes)
        return "\n".join(lines)


def check_split_present(info: SplitInfo, split: str) -> str:
    """Refuse a split name this split does not have (``val`` without validation buildings).

    Raises:
        SplitError: not a split name, or ``val`` of a split without validation buildings.
    """
    check_split_name(split)
    if split not in info.splits:
        raise SplitError(split, "this dataset's split has no validation buildings",
                         "re-run `gonogo-data split` with --val-buildings B (labels are kept)")
    return split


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


def format_version(val: Sequence[str], calibration: CalibrationPlan | None) -> int:
    """The ``split.json`` format a split is written in: 1 without validation buildings and calibration parts."""
    return 1 if not val and calibration is None else SPLIT_FORMAT_VERSION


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


def hand_labelled(layout: DatasetLayout) -> set[str]:
    """Frames with a current hand label by anyone (empty when there is no label store yet)."""
    if not layout.labels_db.exists():
        return set()
    return {e.frame_id for e in LabelStore(layout.labels_db).current()}


def _check_buildings(names: Sequence[str], known: Sequence[str]) -> list[str]:
    names = sorted({b.strip() for b in names if b.strip()})
    unknown = [b for b in names if b not in known]
    if unknown:
        raise SplitError(", ".join(unknown), f"unknown building(s) (known: {', '.join(known)})",
                         "pass names from the known buildings")
    return names


def make_split(layout: DatasetLayout, test_buildings: Sequence[str], *, val_buildings: Sequence[str] = (),
               seed: int = 0, positives: int = 400, negatives: int = 400, calibration: bool | None = None,
               guard_s: float = MIN_GUARD_S) -> SplitReport:
    """Split the dataset by building and write ``split.json`` and the per-split queues.

    Args:
        layout: the dataset.
        test_buildings: buildings held out for test.
        val_buildings: buildings held out for validation (none: no ``val`` split); every other building is train.
        seed: seed of the positive order, the candidate queue and the calibration recordings.
        positives: target number of auto-positive frames per split.
        negatives: target number of hand NO GO frames per split.
        calibration: set aside a calibration part of every validation and test building (default: only when
            there are validation buildings).
        guard_s: seconds of frames dropped either side of a calibration boundary inside a recording (at least
            30).

    Raises:
        SplitError: no frames, unknown or no test buildings, a building in both test and val, no train building
            left, bad targets or guard, or overlap.
    """
    _check_targets(positives, negatives, guard_s)
    frames = unflipped_frames(layout)
    test, val, train = _choose_buildings(layout, frames, test_buildings, val_buildings)
    use_calibration = bool(val) if calibration is None else calibration
    plan = plan_calibration(frames, dict.fromkeys(test, "test") | dict.fromkeys(val, "val"), seed=seed,
                            guard_s=guard_s) if use_calibration else None
    info = SplitInfo(tuple(test), tuple(train), seed, positives, negatives,
                     split_fingerprint(frames, test, train, seed, positives, negatives, val, plan), tuple(val), plan)
    warnings: list[str] = []
    previous, old_queues = _previous_split(layout, warnings)
    labelled = hand_labelled(layout)
    building_of = dict(zip(frames.column("frame_id").to_pylist(), frames.column("building").to_pylist(),
                           strict=True))
    roles = frame_roles(frames, info)
    cal_counts = _calibration_counts(frames, roles, plan) if plan is not None else {}
    counts: list[SplitCounts] = []
    parts: dict[str, SplitJsonPart] = {}
    for split in info.splits:
        counts.append(_write_queues(layout, frames, info, split, labelled, building_of, cal_counts, warnings))
        parts[split] = _split_part_json(counts[-1], plan)
    _write_split_json(layout, info, parts, _calibration_doc(plan, cal_counts, warnings))

    changes: list[str] = []
    if previous is not None:
        changes = _describe_changes(layout, previous, info, old_queues, building_of, labelled)
        if changes and (removed := _remove_stale_sets(layout)):
            changes.append(f"removed {removed} materialised set file(s) of the old split; run `gonogo-data sets`")
    if plan is not None:
        in_cal = sorted(f for f, r in zip(frames.column("frame_id").to_pylist(), roles, strict=True)
                        if r != "evaluation" and f in labelled)
        if in_cal:
            warnings.append(f"{len(in_cal)} hand-labelled frame(s) lie in a calibration part or its guard and are "
                            f"in no queue or set (first: {', '.join(in_cal[:3])})")
    return SplitReport(info, tuple(counts), tuple(warnings), tuple(changes),
                       previous.fingerprint if previous else None)


def _check_targets(positives: int, negatives: int, guard_s: float) -> None:
    """Step 1 of :func:`make_split`: the targets and the calibration guard."""
    if positives < 0 or negatives < 0:
        raise SplitError("targets", f"negative target ({positives} positives, {negatives} NO GO)",
                         "pass --positives and --negatives >= 0")
    if not guard_s >= MIN_GUARD_S:
        raise SplitError("--calibration-guard-s", f"a guard of {guard_s:g} s is below the protocol's "
                         f"{MIN_GUARD_S:g} s", f"pass {MIN_GUARD_S:g} or more")


def _choose_buildings(layout: DatasetLayout, frames: pa.Table, test_buildings: Sequence[str],
                      val_buildings: Sequence[str]) -> tuple[list[str], list[str], list[str]]:
    """Step 2 of :func:`make_split`: the test, validation and train buildings, checked (no recording in two)."""
    if frames.num_rows == 0:
        raise SplitError(layout.root, "no frames in the dataset", "run `gonogo-data ingest` first")
    known = sorted(set(frames.column("building").to_pylist()))
    test = _check_buildings(test_buildings, known)
    if not test:
        raise SplitError("--test-buildings", "no test building given", f"pick from the known buildings: "
                         f"{', '.join(known)}")
    val = _check_buildings(val_buildings, known)
    both = [b for b in val if b in test]
    if both:
        raise SplitError(", ".join(both), "building(s) given as both test and validation buildings",
                         "put each building in only one of --test-buildings and --val-buildings")
    train = [b for b in known if b not in test and b not in val]
    if not train:
        held = "test and validation" if val else "test"
        raise SplitError("--test-buildings", f"every building ({', '.join(known)}) is a {held} building",
                         "leave at least one building for train")
    check_no_overlap(read_frames(layout, columns=["frame_id", "recording_id", "building"]), test, val)
    return test, val, train


def _previous_split(layout: DatasetLayout,
                    warnings: list[str]) -> tuple[SplitInfo | None, dict[str, tuple[list[str], list[str]]]]:
    """Step 3 of :func:`make_split`: the split this one replaces and its queues (an unreadable one is replaced,
    not a dead end), with a warning when its train candidates were ranked."""
    previous: SplitInfo | None = None
    old_queues: dict[str, tuple[list[str], list[str]]] = {}
    if layout.split_json.exists():
        try:
            previous = load_split(layout)
            old_queues = {s: (read_queue_ids(layout, s, "positives"), read_queue_ids(layout, s, "candidates"))
                          for s in previous.splits}
        except GoNoGoError as err:
            previous = None
            warnings.append(f"previous split unreadable and replaced ({err})")
    if previous is not None and previous.ranking is not None:
        warnings.append(f"the {previous.ranking.split} candidates were ranked by {previous.ranking.order} "
                        f"({previous.ranking.model}); they are back in the seeded order: re-run `gonogo-train rank "
                        f"--order {previous.ranking.order} --model RUN --dataset DIR` to rank them again")
    return previous, old_queues


def _write_queues(layout: DatasetLayout, frames: pa.Table, info: SplitInfo, split: str, labelled: set[str],
                  building_of: dict[str, str], cal_counts: Mapping[str, Mapping[str, int]],
                  warnings: list[str]) -> SplitCounts:
    """Step 4 of :func:`make_split`, per split: its seeded positive order and first candidate queue, written."""
    buildings = info.buildings(split)
    whole = split_part(frames, info, split, evaluation_only=False)
    part = queue_part(frames, info, split)
    collapsed = split_part(frames, info, split).num_rows - part.num_rows
    auto = part.column("auto_label")
    pos_ids = part.filter(pc.equal(auto, "positive")).column("frame_id").to_pylist()
    unl_ids = part.filter(pc.equal(auto, "unlabeled")).column("frame_id").to_pylist()
    pos_order = seeded_order(pos_ids, info.seed, "positives")
    cand_order = seeded_order(unl_ids, info.seed, "candidates")
    queue = cand_order[: initial_queue_length(cand_order, info.target_negatives, labelled)]
    write_positives(layout, split, pos_order, building_of)
    write_candidates(layout, split, queue, building_of)
    if len(pos_order) < info.target_positives:
        warnings.append(f"{split}: only {len(pos_order)} auto-positive frames for a target of "
                        f"{info.target_positives} (buildings {', '.join(buildings)})")
    if len(cand_order) < info.target_negatives:
        warnings.append(f"{split}: only {len(cand_order)} unlabelled frames to find {info.target_negatives} NO GO "
                        f"in (buildings {', '.join(buildings)})")
    n_rec = len(set(whole.column("recording_id").to_pylist()))
    cal = [sum(cal_counts[b][k] for b in buildings if b in cal_counts)
           for k in ("calibration_frames", "calibration_auto_positive", "guard_frames")]
    return SplitCounts(split, buildings, n_rec, whole.num_rows, len(pos_order), len(cand_order), len(queue),
                       calibration_frames=cal[0], calibration_auto_positive=cal[1], guard_frames=cal[2],
                       near_duplicates=collapsed)


def _split_part_json(c: SplitCounts, plan: CalibrationPlan | None) -> SplitJsonPart:
    """A split's entry of ``split.json`` from its counts."""
    part = SplitJsonPart(buildings=list(c.buildings), recordings=c.recordings, frames=c.frames,
                         auto_positive=c.auto_positive, unlabeled=c.unlabeled,
                         near_duplicates=c.near_duplicates)
    if plan is not None and c.split != "train":
        part["calibration_frames"], part["calibration_auto_positive"], part["guard_frames"] = \
            c.calibration_frames, c.calibration_auto_positive, c.guard_frames
    return part


def _calibration_doc(plan: CalibrationPlan | None, cal_counts: dict[str, dict[str, int]],
                     warnings: list[str]) -> CalibrationDoc | None:
    """Step 5 of :func:`make_split`: the calibration entry of ``split.json``, with a warning for every calibration
    part that holds no auto-positive frame."""
    if plan is None:
        return None
    for b in plan.buildings:
        c = cal_counts[b.building]
        if c["calibration_auto_positive"] == 0:
            why = (f"a lone recording needs well over 4 x {plan.guard_s:g} s to give one" if b.mode == "head"
                   else "its calibration recording(s) have none")
            warnings.append(f"{b.building}: its calibration part has no auto-positive frame "
                            f"({c['calibration_frames']} frames; {why})")
    return CalibrationDoc(**plan.to_json(), fingerprint=canonical_sha256(plan.to_json()), counts=cal_counts)


def _write_split_json(layout: DatasetLayout, info: SplitInfo, parts: dict[str, SplitJsonPart],
                      cal_doc: CalibrationDoc | None) -> None:
    """Step 6 of :func:`make_split`: ``split.json``, after removing the queues of a split this one no longer has."""
    val, plan = list(info.val_buildings), info.calibration
    doc = SplitJson(format_version=format_version(val, plan), tool_version=__version__,
                    test_buildings=list(info.test_buildings), train_buildings=list(info.train_buildings),
                    seed=info.seed, target_positives=info.target_positives, target_negatives=info.target_negatives,
                    fingerprint=info.fingerprint, splits=parts)
    if val:
        doc["val_buildings"] = val
    if cal_doc is not None:
        doc["calibration"] = cal_doc
    for split in SPLITS:
        if split not in info.splits:
            for path in (layout.positives(split), layout.candidates(split)):
                path.unlink(missing_ok=True)
    atomic_write_json(layout.split_json, doc)


def _calibration_counts(frames: pa.Table, roles: Sequence[str], plan: CalibrationPlan) -> dict[str, dict[str, int]]:
    counts = {b.building: {"calibration_frames": 0, "calibration_auto_positive": 0, "guard_frames": 0}
              for b in plan.buildings}
    for building, auto, role in zip(frames.column("building").to_pylist(), frames.column("auto_label").to_pylist(),
                                    roles, strict=True):
        if building in counts and role == "calibration":
            counts[building]["calibration_frames"] += 1
            counts[building]["calibration_auto_positive"] += auto == "positive"
        elif building in counts and role == "guard":
            counts[building]["guard_frames"] += 1
    return counts


def _describe_changes(layout: DatasetLayout, old: SplitInfo, new: SplitInfo,
                      old_queues: dict[str, tuple[list[str], list[str]]], building_of: dict[str, str],
                      labelled: set[str]) -> list[str]:
    if old.fingerprint == new.fingerprint:
        return []
    out: list[str] = []
    if old.test_buildings != new.test_buildings:
        out.append(f"test buildings {', '.join(old.test_buildings)} -> {', '.join(new.test_buildings)}")
    if old.val_buildings != new.val_buildings:
        out.append(f"validation buildings {', '.join(old.val_buildings) or '(none)'} -> "
                   f"{', '.join(new.val_buildings) or '(none)'}")
    old_cal = None if old.calibration is None else canonical_sha256(old.calibration.to_json())
    new_cal = None if new.calibration is None else canonical_sha256(new.calibration.to_json())
    if old_cal != new_cal:
        out.append(f"calibration parts {old_cal[:12] if old_cal else '(none)'} -> "
                   f"{new_cal[:12] if new_cal else '(none)'}")
    if old.seed != new.seed:
        out.append(f"seed {old.seed} -> {new.seed}")
    if (old.target_positives, old.target_negatives) != (new.target_positives, new.target_negatives):
        out.append(f"targets {old.target_positives}/{old.target_negatives} -> "
                   f"{new.target_positives}/{new.target_negatives}")
    for split in new.splits:
        old_pos, old_cand = old_queues.get(split, ([], []))
        new_pos = read_queue_ids(layout, split, "positives")
        new_cand = read_queue_ids(layout, split, "candidates")
        kept = len(set(old_pos[: new.target_positives]) & set(new_pos[: new.target_positives]))
        out.append(f"{split}: {kept} of the first {new.target_positives} positives kept, "
                   f"queue {len(old_cand)} -> {len(new_cand)} candidates "
                   f"({len(set(old_cand) & set(new_cand))} in both)")
    moved = sorted(f for f in labelled if f in building_of
                   and old.split_of(building_of[f]) != new.split_of(building_of[f]))
    gone = sorted(f for f in labelled if f not in building_of)
    out.append(f"hand labels: all kept (labels.sqlite untouched); {len(moved)} labelled frame(s) changed split")
    if gone:
        out.append(f"{len(gone)} labelled frame(s) are no longer in the dataset (first: {', '.join(gone[:3])})")
    return out


def _remove_stale_sets(layout: DatasetLayout) -> int:
    stale = [p for p in (*(layout.labeled(s) for s in SPLITS), layout.gan_pool, layout.sets_json) if p.exists()]
    for p in stale:
        p.unlink()
    return len(stale)


def load_split(layout: DatasetLayout) -> SplitInfo:
    """Read ``split.json``.

    Raises:
        SplitError: there is no split yet, or the file is unreadable or of a newer format.
    """
    path = layout.split_json
    if not path.exists():
        raise SplitError(layout.root, "no split yet", "run `gonogo-data split` first")
    try:
        doc = json.loads(path.read_text())
        version = int(doc["format_version"])
        if version > SPLIT_FORMAT_VERSION:
            raise SplitError(path, f"split format {version} is newer than this tool's {SPLIT_FORMAT_VERSION}",
                             "upgrade gonogo-data")
        cal = doc.get("calibration")
        plan = None if cal is None else CalibrationPlan.from_json(cal)
        if plan is not None and canonical_sha256(plan.to_json()) != cal["fingerprint"]:
            raise SplitError(path, "the calibration plan does not match its fingerprint (edited by hand?)",
                             "re-run `gonogo-data split` with the same options")
        ranking = RankingInfo.from_json(doc["ranking"]) if doc.get("ranking") else None
        return SplitInfo(tuple(str(b) for b in doc["test_buildings"]), tuple(str(b) for b in doc["train_buildings"]),
                         int(doc["seed"]), int(doc["target_positives"]), int(doc["target_negatives"]),
                         str(doc["fingerprint"]), tuple(str(b) for b in doc.get("val_buildings", [])),
                         plan, ranking)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise SplitError(path, f"unreadable split.json ({err})", "re-run `gonogo-data split`") from err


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
                                recording_share=plan.recording_share)
    fp = split_fingerprint(frames, info.test_buildings, info.train_buildings, info.seed, info.target_positives,
                           info.target_negatives, info.val_buildings, plan)
    if fp != info.fingerprint:
        raise SplitError(layout.split_json, "the dataset's frames changed since the split",
                         "re-run `gonogo-data split` with the same options (labels are kept)")


def split_of_building(info: SplitInfo, building: str) -> str:
    """``train``, ``val`` or ``test`` for a building of the split.

    Raises:
        SplitError: the building is in no split (ingested after the split).
    """
    split = info.split_of(building)
    if split is None:
        where = "in no split" if info.val_buildings else "in neither split"
        raise SplitError(building, f"building is {where} (ingested after the split?)",
                         "re-run `gonogo-data split`")
    return split
