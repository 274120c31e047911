"""`gonogo-data status`: frames, auto-positives, labels, queues and agreement per building and per split.

The JSON shape is contracts.md's ``status --json``::

    {"dataset": DIR, "buildings": {NAME: {"frames": n, "auto_positive": n, "recordings": n, "hand_labelled": n,
                                          "cmd_vel_recordings": n, "cmd_vel_frames": n}},
     "splits": {"train": {...}, "val": {...}, "test": {...}}, "split": {...} | null}

(``val`` only when the split has validation buildings.)

``cmd_vel_recordings``/``cmd_vel_frames`` count the recordings (and their unflipped frames) whose speed, and so
whose auto-labels, come from commanded speed (``frames.speed_source`` ``cmd_vel``: ``--speed-source cmd_vel`` or
``--odom-topic`` naming a Twist topic), not from odometry; the table says so under the buildings, since a robot
pushing against a wall gets GO labels from its commands.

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
from rich.console import Group
from rich.table import Table
from rich.text import Text

from pipeline.curation.progress import labels_by_annotator, tally
from pipeline.curation.queues import read_queue_ids
from pipeline.curation.sets import select_set
from pipeline.curation.split_frames import check_split_current, frame_roles, split_part, unflipped_frames
from pipeline.curation.split_info import SplitInfo, load_split
from pipeline.dataset.manifest import read_frames
from pipeline.dataset.near_duplicates import representative_mask
from pipeline.errors import SplitError
from pipeline.labels.store import LabelStore, strip_control
from schemas.digest import canonical_sha256
from schemas.layout import DatasetLayout
from schemas.safe_text import rich_safe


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


def cmd_vel_line(buildings: dict[str, dict[str, int]]) -> str:
    """The note under the buildings table when some recordings label from commanded speed (cmd_vel)."""
    n = sum(b["cmd_vel_recordings"] for b in buildings.values())
    frames = sum(b["cmd_vel_frames"] for b in buildings.values())
    where = ", ".join(f"{rich_safe(name)} ({b['cmd_vel_recordings']})" for name, b in buildings.items())
    return (f"[bold yellow]{n} recording{'s' if n != 1 else ''} label{'' if n != 1 else 's'} from commanded speed "
            f"(cmd_vel)[/], not odometry: {frames:,} frames in {where}; a robot pushing against a wall gets GO "
            "labels from its commands")


def near_duplicates_line(splits: dict[str, dict[str, object]]) -> str:
    """How many frames each split collapsed into the view they repeat (robot still, image unchanged)."""
    counts = ", ".join(f"{name} {s.get('near_duplicates', 0)}" for name, s in splits.items())
    return (f"near-duplicate frames collapsed (in no queue or set; one representative per run of near-identical "
            f"views): {counts}")


def _plain(text: str) -> Text:
    """A data string (annotator, building) for the terminal: control characters stripped, no Rich markup."""
    return Text(strip_control(str(text)))


def render_status(status: dict[str, object]) -> Group:
    """Rich tables of a :func:`dataset_status` dictionary."""
    buildings = status["buildings"]
    assert isinstance(buildings, dict)
    split_doc = status.get("split")
    split_of: dict[str, str] = {}
    if isinstance(split_doc, dict):
        split_of = (dict.fromkeys(split_doc["test_buildings"], "test")
                    | dict.fromkeys(split_doc.get("val_buildings", []), "val")
                    | dict.fromkeys(split_doc["train_buildings"], "train"))
    bt = Table(title=f"dataset {status['dataset']}", title_justify="left")
    for col in ("building", "split", "recordings", "frames", "auto-positive", "hand-labelled"):
        bt.add_column(col, justify="left" if col in ("building", "split") else "right")
    for name, b in buildings.items():
        bt.add_row(_plain(name), split_of.get(name, "-"), str(b["recordings"]), str(b["frames"]),
                   str(b["auto_positive"]), str(b["hand_labelled"]))
    parts: list[object] = [bt]
    cmd_vel = {name: b for name, b in buildings.items() if b.get("cmd_vel_recordings")}
    if cmd_vel:
        parts.append(cmd_vel_line(cmd_vel))
    splits = status["splits"]
    assert isinstance(splits, dict)
    if not splits:
        parts.append("no split yet: run `gonogo-data split --dataset DIR --test-buildings A,B`")
        return Group(*parts)  # type: ignore[arg-type]
    assert isinstance(split_doc, dict)
    st = Table(title=f"split {split_doc['fingerprint'][:12]} (seed {split_doc['seed']})", title_justify="left")
    for col in ("split", "frames", "auto-pos", "positives", "NO GO", "go", "unsure", "queue left", "primary",
                "annotators", "kappa"):
        st.add_column(col, justify="left" if col in ("split", "primary", "annotators") else "right")
    for name, s in splits.items():
        kappa = "-" if s["kappa"] is None else f"{s['kappa']:.2f} ({s['overlap']} w/ {s['kappa_with']})"
        st.add_row(name, str(s["frames"]), str(s["auto_positive"]),
                   f"{s['positives_selected']}/{s['target_positives']}",
                   f"{s['negatives_selected']}/{s['target_negatives']}", str(s["hand_go"]), str(s["unsure"]),
                   str(s["candidates_remaining"]), _plain(s["primary_annotator"] or "-"),
                   _plain(", ".join(s["annotators"]) or "-"), _plain(kappa))
    parts.append(st)
    if any(s.get("near_duplicates") for s in splits.values()):
        parts.append(near_duplicates_line(splits))
    cal = split_doc.get("calibration")
    if isinstance(cal, dict):
        ct = Table(title=f"calibration parts {cal['fingerprint'][:12]} (guard {cal['guard_s']:g} s; in no queue or "
                   "set)", title_justify="left")
        for col in ("building", "split", "mode", "calibration recordings", "frames", "auto-pos", "guard",
                    "evaluation"):
            ct.add_column(col, justify="right" if col in ("frames", "auto-pos", "guard", "evaluation") else "left")
        for name, b in cal["buildings"].items():
            ct.add_row(_plain(name), b["split"], b["mode"], _plain(", ".join(b["recordings"]) or "-"),
                       str(b["calibration_frames"]),
                       str(b["calibration_auto_positive"]), str(b["guard_frames"]), str(b["evaluation_frames"]))
        parts.append(ct)
    if split_doc.get("stale"):
        parts.append(f"[bold red]split is stale:[/] {rich_safe(split_doc['stale'])}; re-run `gonogo-data split`")
    return Group(*parts)  # type: ignore[arg-type]
