"""`gonogo-data status`: frames, auto-positives, labels, queues and agreement per building and per split.

The JSON shape is contracts.md's ``status --json``::

    {"dataset": DIR, "buildings": {NAME: {"frames": n, "auto_positive": n, "recordings": n, "hand_labelled": n,
                                          "cmd_vel_recordings": n, "cmd_vel_frames": n}},
     "splits": {"train": {...}, "val": {...}, "test": {...}}, "split": {...} | null}

(``val`` only when the split has validation buildings.)

``cmd_vel_recordings``/``cmd_vel_frames`` count the recordings (and their unflipped frames) whose speed, and so
whose auto-labels, come from commanded speed (``frames.speed_source`` ``cmd_vel``: ``--speed-source cmd_vel`` or
``--odom-topic`` naming a Twist topic), not from odometry; the command line's table says so under the buildings
(:mod:`pipeline.cli.status_view` draws this dictionary), since a robot pushing against a wall gets GO labels from its
commands.

``splits`` is empty before `gonogo-data split`. Per split: ``frames``, ``auto_positive``, ``positives_selected``
(the positives the set would hold now), ``hand_go``, ``hand_no_go``, ``unsure`` (the primary annotator's current
labels on the split's frames), ``candidates_remaining`` (queue frames the primary annotator has not labelled),
``target_positives``, ``target_negatives``, ``annotators`` (everyone with a current label in the split),
``kappa`` (Cohen's kappa of the primary annotator against the annotator overlapping them most; null when fewer
than two annotators overlap), plus ``primary_annotator``, ``kappa_with``, ``overlap`` (frames both labelled),
``negatives_selected``, ``rejected_positives``, ``candidates`` (queue length) and ``unlabeled``. With calibration
parts, every split also has ``calibration_frames``, ``calibration_auto_positive`` and ``guard_frames`` (0 for
train); a validation or test split's labels and queues count only its evaluation part (``frames`` is every frame
of the split). The top-level ``split`` lists the validation buildings (``val_buildings``) and ``calibration``: null,
or per held-out building its calibration part (``mode``, the ``recordings`` holding calibration frames, counts)
with the plan's fingerprint.
"""

from __future__ import annotations

from collections import Counter

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.curation.progress import labels_by_annotator, tally
from pipeline.curation.queues import read_queue_ids
from pipeline.curation.sets import select_set
from pipeline.curation.split_frames import check_split_current, frame_roles, split_part, unflipped_frames
from pipeline.curation.split_info import SplitInfo, load_split
from pipeline.dataset.manifest import read_frames
from pipeline.dataset.near_duplicates import representative_mask
from pipeline.errors import SplitError
from pipeline.labels.store import LabelStore
from schemas.digest import canonical_sha256
from schemas.layout import DatasetLayout


def _building_stats(frames: pa.Table, labelled: set[str]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    n_labelled = Counter(b for f, b in zip(frames.column("frame_id").to_pylist(),
                                           frames.column("building").to_pylist(), strict=True) if f in labelled)
    counts = Counter(zip(frames.column("building").to_pylist(), frames.column("auto_label").to_pylist(),
                         strict=True))
    recs: dict[str, set[str]] = {}
    for b, r in zip(frames.column("building").to_pylist(), frames.column("recording_id").to_pylist(), strict=True):
        recs.setdefault(b, set()).add(r)
    for b in sorted(recs):
        out[b] = {"frames": counts[(b, "positive")] + counts[(b, "unlabeled")],
                  "auto_positive": counts[(b, "positive")], "recordings": len(recs[b]),
                  "hand_labelled": n_labelled[b]}
    return out


def _cmd_vel_stats(layout: DatasetLayout) -> dict[str, tuple[int, int]]:
    """Building -> (recordings, unflipped frames) labelled from commanded speed (``speed_source`` ``cmd_vel``)."""
    frames = read_frames(layout, columns=["recording_id", "building", "flipped", "speed_source"])
    frames = frames.filter(pc.and_(pc.invert(frames.column("flipped")),
                                   pc.fill_null(pc.equal(frames.column("speed_source"), "cmd_vel"), False)))
    recs: dict[str, set[str]] = {}
    n_frames: Counter[str] = Counter()
    for b, r in zip(frames.column("building").to_pylist(), frames.column("recording_id").to_pylist(), strict=True):
        recs.setdefault(b, set()).add(r)
        n_frames[b] += 1
    return {b: (len(recs[b]), n_frames[b]) for b in recs}


def dataset_status(layout: DatasetLayout) -> dict[str, object]:
    """The status of a dataset, as the ``status --json`` dictionary (see the module docstring)."""
    frames = unflipped_frames(layout)
    store = LabelStore(layout.labels_db) if layout.labels_db.exists() else None
    events = store.events() if store else []
    current = store.current() if store else []
    buildings = _building_stats(frames, {e.frame_id for e in current})
    cmd_vel = _cmd_vel_stats(layout)
    for name, stats in buildings.items():
        stats["cmd_vel_recordings"], stats["cmd_vel_frames"] = cmd_vel.get(name, (0, 0))
    status: dict[str, object] = {"dataset": str(layout.root), "buildings": buildings, "splits": {}, "split": None}
    if not layout.split_json.exists():
        return status
    info = load_split(layout)
    try:
        check_split_current(layout, info, frames)
        stale: str | None = None
    except SplitError as err:
        stale = err.problem
    roles = frame_roles(frames, info)
    status["split"] = {"test_buildings": list(info.test_buildings), "train_buildings": list(info.train_buildings),
                       "val_buildings": list(info.val_buildings), "seed": info.seed, "fingerprint": info.fingerprint,
                       "stale": stale, "calibration": _calibration_status(frames, roles, info)}
    frames = frames.append_column("_role", pa.array(roles, pa.string()))
    splits: dict[str, object] = {}
    for split in info.splits:
        whole = split_part(frames, info, split, evaluation_only=False)
        part = whole.filter(pc.equal(whole.column("_role"), "evaluation"))
        ids = set(part.column("frame_id").to_pylist())
        positives = [f for f in read_queue_ids(layout, split, "positives") if f in ids]
        queue = read_queue_ids(layout, split, "candidates")
        sel = select_set(info, part, positives, events, current, None)
        by_annotator = labels_by_annotator(current, ids)
        counts = tally(sel.annotator, sel.labels, by_annotator, set(queue))
        entry: dict[str, object] = {
            "frames": whole.num_rows,
            "auto_positive": len(positives),
            "positives_selected": len(sel.positives),
            "hand_go": counts.hand_go,
            "hand_no_go": counts.hand_no_go,
            "unsure": counts.unsure,
            "candidates_remaining": counts.candidates_remaining,
            "target_positives": info.target_positives,
            "target_negatives": info.target_negatives,
            "annotators": sorted(by_annotator),
            "kappa": counts.kappa,
            "primary_annotator": sel.annotator,
            "kappa_with": counts.kappa_with,
            "overlap": counts.overlap,
            "negatives_selected": len(sel.negatives),
            "rejected_positives": sel.rejected,
            "candidates": len(queue),
            "unlabeled": int(pc.sum(pc.equal(part.column("auto_label"), "unlabeled")).as_py() or 0),
            "buildings": list(info.buildings(split)),
            "near_duplicates": int((~representative_mask(part)).sum()),
        }
        if info.calibration is not None:  # every split gets the keys (train's are 0)
            role = Counter(whole.column("_role").to_pylist())
            entry |= {
                "calibration_frames": role["calibration"], "guard_frames": role["guard"],
                "calibration_auto_positive": int(pc.sum(pc.and_(pc.equal(whole.column("_role"), "calibration"),
                                                                pc.equal(whole.column("auto_label"), "positive")))
                                                 .as_py() or 0)}
        splits[split] = entry
    status["splits"] = splits
    return status


def _calibration_status(frames: pa.Table, roles: list[str], info: SplitInfo) -> dict[str, object] | None:
    """The split's calibration parts for ``status``: per held-out building its mode, recordings and counts."""
    plan = info.calibration
    if plan is None:
        return None
    counts: dict[str, Counter[str]] = {b.building: Counter() for b in plan.buildings}
    for building, auto, role in zip(frames.column("building").to_pylist(), frames.column("auto_label").to_pylist(),
                                    roles, strict=True):
        if building in counts:
            counts[building][role] += 1
            counts[building]["calibration_auto_positive"] += role == "calibration" and auto == "positive"
    return {"fingerprint": canonical_sha256(plan.to_json()), "guard_s": plan.guard_s,
            "buildings": {b.building: {"split": b.split, "mode": b.mode,
                                       "recordings": list(b.calibration_recordings),
                                       "calibration_frames": counts[b.building]["calibration"],
                                       "calibration_auto_positive": counts[b.building]["calibration_auto_positive"],
                                       "guard_frames": counts[b.building]["guard"],
                                       "evaluation_frames": counts[b.building]["evaluation"]}
                          for b in plan.buildings}}








