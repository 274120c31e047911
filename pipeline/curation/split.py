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

This module makes the split (:func:`make_split` and its steps); the ``split.json`` records, their loading and the
report of a split are in :mod:`pipeline.curation.split_info`, the seeded order, the fingerprint and the split parts
in :mod:`pipeline.curation.split_frames`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pyarrow as pa
import pyarrow.compute as pc

from pipeline import __version__
from pipeline.curation.calibration import MIN_GUARD_S, CalibrationPlan, plan_calibration
from pipeline.curation.queues import initial_queue_length, read_queue_ids, write_candidates, write_positives
from pipeline.curation.split_frames import (
    check_no_overlap,
    frame_roles,
    queue_part,
    seeded_order,
    split_fingerprint,
    split_part,
    unflipped_frames,
)
from pipeline.curation.split_info import (
    CalibrationDoc,
    SplitCounts,
    SplitInfo,
    SplitJson,
    SplitJsonPart,
    SplitReport,
    format_version,
    load_split,
)
from pipeline.dataset.manifest import read_frames
from pipeline.errors import SplitError
from pipeline.labels.store import LabelStore
from schemas.digest import canonical_sha256
from schemas.errors import GoNoGoError
from schemas.io import atomic_write_json
from schemas.layout import DatasetLayout
from schemas.tables import SPLITS

# `load_split` is read by most stages (training, export, the app) from here, where the split is made; the report
# records are what `make_split` returns.
__all__ = ["SplitCounts", "SplitReport", "hand_labelled", "load_split", "make_split"]









































def _check_buildings(names: Sequence[str], known: Sequence[str]) -> list[str]:
    names = sorted({b.strip() for b in names if b.strip()})
    unknown = [b for b in names if b not in known]
    if unknown:
        raise SplitError(", ".join(unknown), f"unknown building(s) (known: {', '.join(known)})",
                         "pass names from the known buildings")
    return names


def make_split(layout: DatasetLayout, test_buildings: Sequence[str], *, val_buildings: Sequence[str] = (),
               seed: int = 0, positives: int = 400, negatives: int = 400, calibration: bool | None = None,
               guard_s: float = MIN_GUARD_S, calibration_recordings: int | None = None) -> SplitReport:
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
        calibration_recordings: whole recordings a held-out building with several gives to its calibration part
            (all but one at most); default one in four, at least one.

    Raises:
        SplitError: no frames, unknown or no test buildings, a building in both test and val, no train building
            left, bad targets or guard, or overlap.
    """
    _check_targets(positives, negatives, guard_s)
    frames = unflipped_frames(layout)
    test, val, train = _choose_buildings(layout, frames, test_buildings, val_buildings)
    use_calibration = bool(val) if calibration is None else calibration
    _check_calibration_recordings(calibration_recordings, use_calibration)
    plan = plan_calibration(frames, dict.fromkeys(test, "test") | dict.fromkeys(val, "val"), seed=seed,
                            guard_s=guard_s, recordings=calibration_recordings) if use_calibration else None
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


def _check_calibration_recordings(count: int | None, use_calibration: bool) -> None:
    """Step 1 of :func:`make_split`, continued: a count of calibration recordings needs calibration parts."""
    if count is None:
        return
    if count < 1:
        raise SplitError("--calibration-recordings", f"{count} recordings", "pass 1 or more (default: one in four)")
    if not use_calibration:
        raise SplitError("--calibration-recordings", "this split sets aside no calibration part",
                         "pass --val-buildings or --calibration, or leave --calibration-recordings out")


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


def hand_labelled(layout: DatasetLayout) -> set[str]:
    """Frames with a current hand label by anyone (empty when there is no label store yet)."""
    if not layout.labels_db.exists():
        return set()
    return {e.frame_id for e in LabelStore(layout.labels_db).current()}
