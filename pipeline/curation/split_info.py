"""The typed records of a split: ``split.json``'s TypedDicts, :class:`SplitInfo` and its loading and checks, and
:class:`SplitReport`, what :func:`pipeline.curation.split.make_split` did.

``split.json`` is written by :func:`pipeline.curation.split.make_split` (see that module for what a split is);
this module reads it back as a frozen :class:`SplitInfo` and answers which split a building is in.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NotRequired, TypedDict

from pipeline.curation.calibration import CalibrationJson, CalibrationPlan
from pipeline.curation.queues import (
    check_split_name,
)
from pipeline.errors import SplitError
from schemas.digest import canonical_sha256
from schemas.layout import DatasetLayout
from schemas.tables import SPLITS

SPLIT_FORMAT_VERSION = 2  # 2: validation buildings and calibration parts (a split with neither is written as 1)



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



def format_version(val: Sequence[str], calibration: CalibrationPlan | None) -> int:
    """The ``split.json`` format a split is written in: 1 without validation buildings and calibration parts."""
    return 1 if not val and calibration is None else SPLIT_FORMAT_VERSION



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
                whole = [b for b in self.info.calibration.buildings if b.split == c.split and b.mode == "recordings"]
                given = sum(len(b.calibration_recordings) for b in whole)
                held = sum(len(b.recordings) for b in whole)
                lines.append(f"        calibration part {c.calibration_frames} frames ({c.calibration_auto_positive} "
                             f"auto-positive), {c.guard_frames} guard frames dropped; queues from the rest"
                             + (f" ({given} of {held} recordings given whole)" if whole else ""))
        if self.previous_fingerprint is None:
            lines.append("  first split of this dataset")
        elif not self.changes:
            lines.append("  unchanged: same inputs and seed as the previous split")
        else:
            lines.append(f"  changed from split {self.previous_fingerprint[:12]}:")
            lines.extend(f"    {c}" for c in self.changes)
        return "\n".join(lines)
