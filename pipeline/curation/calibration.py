"""Calibration parts of the validation and test buildings, fixed at split time.

A robot in a new building produces GO examples on its own (Algorithm 1's auto-positives), so a model may adapt to
the building from them. To keep that honest, `gonogo-data split` sets aside, per validation and test building, a
*calibration part* that no evaluation set draws from:

- a building with two or more recordings gives whole recordings: one in ``RECORDING_SHARE`` (at least one), or
  the number the split asks for (``gonogo-data split --calibration-recordings N``: N of them, but never the last
  one, which stays for evaluation), chosen in the seeded order ``sha256(seed, "calibration", recording_id)``;
- a building with one recording gives the first ``HEAD_FRACTION`` of it (by the time of its sampled frames), and
  the frames within ``guard_s`` (at least ``MIN_GUARD_S``) on either side of that boundary are dropped: they are in
  neither part.

Every other frame of the building is its *evaluation part*: the split's ``positives`` and ``candidates`` (and so
every replacement of a rejected positive) come only from there. A calibration frame is therefore in another
recording than every evaluation frame, or at least ``2 x guard_s`` away from it. The plan is a pure function of
the unflipped frames, the seed and the settings (it reads no label), so the same inputs give the same plan; it is
stored in ``split.json`` and covered by the split fingerprint.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NotRequired, TypedDict

import pyarrow as pa

MIN_GUARD_S = 30.0  # the protocol's least guard either side of a head boundary
HEAD_FRACTION = 0.25  # a one-recording building gives the first quarter of it
RECORDING_SHARE = 4  # a building with several recordings gives one in four (at least one)
ROLES = ("calibration", "guard", "evaluation")
MODES = ("recordings", "head")


class RecordingPartJson(TypedDict):
    """One recording of a calibration plan in ``split.json``."""

    recording_id: str
    role: str  # calibration | evaluation (whole recording) | head (split in time)
    calibration_end_ns: int | None  # head: frames stamped before this are calibration
    evaluation_start_ns: int | None  # head: frames stamped at or after this are evaluation


class BuildingCalibrationJson(TypedDict):
    """One building of a calibration plan in ``split.json``."""

    split: str
    mode: str
    recordings: list[RecordingPartJson]


class CalibrationJson(TypedDict):
    """The plan part of ``split.json``'s ``calibration`` (the fingerprinted content)."""

    guard_s: float
    head_fraction: float
    recording_share: int
    calibration_recordings: NotRequired[int]  # written only where the split asked for a count of recordings
    buildings: dict[str, BuildingCalibrationJson]


@dataclass(frozen=True)
class RecordingPart:
    """How one recording of a validation or test building divides into calibration, guard and evaluation."""

    recording_id: str
    role: str  # "calibration" or "evaluation" (the whole recording), or "head" (split in time)
    calibration_end_ns: int | None = None
    evaluation_start_ns: int | None = None

    def role_of(self, stamp_ns: int) -> str:
        """``calibration``, ``guard`` or ``evaluation`` for a frame of this recording stamped ``stamp_ns``."""
        if self.role != "head":
            return self.role
        assert self.calibration_end_ns is not None and self.evaluation_start_ns is not None
        if stamp_ns < self.calibration_end_ns:
            return "calibration"
        return "evaluation" if stamp_ns >= self.evaluation_start_ns else "guard"

    def to_json(self) -> RecordingPartJson:
        return RecordingPartJson(recording_id=self.recording_id, role=self.role,
                                 calibration_end_ns=self.calibration_end_ns,
                                 evaluation_start_ns=self.evaluation_start_ns)


@dataclass(frozen=True)
class BuildingCalibration:
    """The calibration part of one validation or test building."""

    building: str
    split: str  # "val" or "test"
    mode: str  # "recordings" (whole recordings) or "head" (the first part of each recording)
    recordings: tuple[RecordingPart, ...]

    @property
    def calibration_recordings(self) -> tuple[str, ...]:
        """Recordings that hold calibration frames (whole, or their head)."""
        return tuple(r.recording_id for r in self.recordings if r.role in ("calibration", "head"))

    def to_json(self) -> BuildingCalibrationJson:
        return BuildingCalibrationJson(split=self.split, mode=self.mode,
                                       recordings=[r.to_json() for r in self.recordings])


@dataclass(frozen=True)
class CalibrationPlan:
    """Every validation and test building's calibration part, and the settings that drew them."""

    guard_s: float
    head_fraction: float
    recording_share: int
    buildings: tuple[BuildingCalibration, ...]
    recordings: int | None = None  # whole recordings a building gives (all but one at most); None: the share

    def __post_init__(self) -> None:
        if self.recordings is not None and self.recordings < 1:
            raise ValueError(f"calibration recordings {self.recordings} < 1")

    def building(self, name: str) -> BuildingCalibration | None:
        """The calibration part of ``name`` (None for a train building)."""
        return next((b for b in self.buildings if b.building == name), None)

    def to_json(self) -> CalibrationJson:
        """The plan as stored in ``split.json`` (and fingerprinted), buildings in name order."""
        doc = CalibrationJson(guard_s=float(self.guard_s), head_fraction=float(self.head_fraction),
                              recording_share=int(self.recording_share),
                              buildings={b.building: b.to_json() for b in sorted(self.buildings,
                                                                                 key=lambda b: b.building)})
        if self.recordings is not None:  # absent otherwise: a split made before the option keeps its fingerprint
            doc["calibration_recordings"] = int(self.recordings)
        return doc

    @classmethod
    def from_json(cls, doc: CalibrationJson) -> CalibrationPlan:
        """Read the plan back from ``split.json``'s ``calibration``.

        Raises:
            KeyError, TypeError, ValueError: a malformed plan (the caller names the file).
        """
        out = []
        for name, b in sorted(doc["buildings"].items()):
            parts = tuple(RecordingPart(str(r["recording_id"]), str(r["role"]),
                                        None if r["calibration_end_ns"] is None else int(r["calibration_end_ns"]),
                                        None if r["evaluation_start_ns"] is None else int(r["evaluation_start_ns"]))
                          for r in b["recordings"])
            if str(b["mode"]) not in MODES or any(p.role not in ("calibration", "evaluation", "head") for p in parts):
                raise ValueError(f"calibration of {name}: unknown mode or role")
            if any(p.role == "head" and (p.calibration_end_ns is None or p.evaluation_start_ns is None) for p in parts):
                raise ValueError(f"calibration of {name}: a head part without its boundaries")
            out.append(BuildingCalibration(str(name), str(b["split"]), str(b["mode"]), parts))
        count = doc.get("calibration_recordings")
        return cls(float(doc["guard_s"]), float(doc["head_fraction"]), int(doc["recording_share"]), tuple(out),
                   None if count is None else int(count))

    def roles(self, recording_ids: Sequence[str], stamps_ns: Sequence[int]) -> list[str]:
        """The role of each frame (``calibration``, ``guard`` or ``evaluation``); frames of recordings outside the
        plan (train buildings) are ``evaluation``."""
        parts = {r.recording_id: r for b in self.buildings for r in b.recordings}
        out = []
        for rec, stamp in zip(recording_ids, stamps_ns, strict=True):
            part = parts.get(rec)
            out.append("evaluation" if part is None else part.role_of(int(stamp)))
        return out

    def table_roles(self, frames: pa.Table) -> list[str]:
        """:meth:`roles` of a frames table (columns ``recording_id`` and ``stamp_ns``)."""
        return self.roles(frames.column("recording_id").to_pylist(), frames.column("stamp_ns").to_pylist())


def recording_order_key(seed: int, recording_id: str) -> str:
    """The seeded sort key of a recording in the calibration choice."""
    return hashlib.sha256(f"{seed}\x00calibration\x00{recording_id}".encode()).hexdigest()


def plan_calibration(frames: pa.Table, split_of: Mapping[str, str], *, seed: int, guard_s: float = MIN_GUARD_S,
                     head_fraction: float = HEAD_FRACTION, recording_share: int = RECORDING_SHARE,
                     recordings: int | None = None) -> CalibrationPlan:
    """Draw the calibration part of every building in ``split_of`` (building -> ``val`` or ``test``).

    Args:
        frames: unflipped frames with ``recording_id``, ``building`` and ``stamp_ns``.
        split_of: the validation and test buildings and their split.
        seed: seed of the choice of whole recordings.
        guard_s: seconds of frames dropped on either side of a head boundary.
        head_fraction: share of a lone recording's time that goes to calibration.
        recording_share: one recording in this many goes to calibration (at least one).
        recordings: instead of the share, this many whole recordings go to calibration, all but one at most (a
            building's evaluation part always keeps a recording).

    Raises:
        ValueError: ``recordings`` below 1.
    """
    stamps: dict[str, dict[str, list[int]]] = {}
    for rec, building, stamp in zip(frames.column("recording_id").to_pylist(), frames.column("building").to_pylist(),
                                    frames.column("stamp_ns").to_pylist(), strict=True):
        if building in split_of:
            stamps.setdefault(building, {}).setdefault(rec, []).append(int(stamp))
    guard_ns = round(guard_s * 1e9)
    out = []
    for building in sorted(split_of):
        recs = stamps.get(building, {})
        if len(recs) >= 2:
            order = sorted(recs, key=lambda r: (recording_order_key(seed, r), r))
            n = max(1, len(recs) // recording_share) if recordings is None else min(recordings, len(recs) - 1)
            chosen = set(order[:n])
            parts = tuple(RecordingPart(r, "calibration" if r in chosen else "evaluation") for r in sorted(recs))
            out.append(BuildingCalibration(building, split_of[building], "recordings", parts))
            continue
        heads = []
        for rec, times in sorted(recs.items()):
            first, last = min(times), max(times)
            boundary = first + round(head_fraction * (last - first))
            heads.append(RecordingPart(rec, "head", boundary - guard_ns, boundary + guard_ns))
        out.append(BuildingCalibration(building, split_of[building], "head", tuple(heads)))
    return CalibrationPlan(float(guard_s), float(head_fraction), int(recording_share), tuple(out), recordings)
