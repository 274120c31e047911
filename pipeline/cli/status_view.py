"""`gonogo-data status`'s tables: the rich view of a :func:`pipeline.curation.status.dataset_status` dictionary.

The library returns the status as data (the ``status --json`` dictionary); only the command line draws it.
"""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text

from pipeline.labels.store import strip_control
from schemas.safe_text import rich_safe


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
