# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""The labelstudio export, checked against Label Studio's documented task and config formats with json and
xml.etree (label-studio-sdk cannot be installed beside this project's pins), and its round trip back."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from pipeline.export.run import FormatOptions, export_dataset
from pipeline.export.select import ExportOptions, select_frames
from pipeline.labels.io import import_labels
from pipeline.labels.store import LabelStore
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template, tree_bytes  # noqa: F401


def _config(out: Path) -> tuple[dict[str, dict[str, str]], dict[str, str]]:
    """Tags by name, and choice value -> hotkey, from label_config.xml."""
    root = ElementTree.parse(out / "label_config.xml").getroot()
    assert root.tag == "View"
    tags = {el.get("name", ""): {"tag": el.tag, **el.attrib} for el in root.iter() if el.get("name")}
    choices = {c.get("value", ""): c.get("hotkey", "") for c in root.iter("Choice")}
    return tags, choices


def test_tasks_match_the_labelling_config_and_reference_real_images(labelled_template: Labelled,
                                                                      tmp_path: Path) -> None:
    t = labelled_template
    out = tmp_path / "ls"
    export_dataset(t.ds.layout, "labelstudio", out, ExportOptions(include="all"))
    tags, choices = _config(out)
    assert choices == {"GO": "g", "NO GO": "n", "unsure": "u"}
    image_tag = next(v for v in tags.values() if v["tag"] == "Image")
    choice_tag = next(v for v in tags.values() if v["tag"] == "Choices")
    assert choice_tag["toName"] == image_tag["name"] and image_tag["value"] == "$image"
    tasks = json.loads((out / "tasks.json").read_text())
    sel = select_frames(t.ds.layout, ExportOptions(include="all"))
    assert len(tasks) == len(sel)
    by_id = {task["data"]["frame_id"]: task for task in tasks}
    n_pred = 0
    for f in sel.frames():
        task = by_id[f.frame_id]
        ref = task["data"]["image"]
        assert ref.startswith("/data/local-files/?d=images/")
        assert (out / ref.split("?d=")[1]).read_bytes() == sel.image_bytes(f)
        assert task["data"]["hand_label"] == f.hand_label
        preds = task.get("predictions", [])
        assert bool(preds) == (f.auto_label == "positive")
        for p in preds:
            n_pred += 1
            assert p["model_version"] == "algorithm1 v_th=0.3 past=5 future=3" and p["score"] == 1.0
            (r,) = p["result"]
            assert (r["from_name"], r["to_name"], r["type"]) == (choice_tag["name"], image_tag["name"], "choices")
            assert r["value"]["choices"] == ["GO"] and set(r["value"]["choices"]) <= set(choices)
        assert "annotations" not in task
    assert n_pred == len(t.positives)


def test_embed_puts_the_png_in_a_data_url_and_exports_are_reproducible(labelled_template: Labelled,
                                                                       tmp_path: Path) -> None:
    t = labelled_template
    extra = FormatOptions(embed=True)
    export_dataset(t.ds.layout, "labelstudio", tmp_path / "a", ExportOptions(split="test"), extra)
    export_dataset(t.ds.layout, "labelstudio", tmp_path / "b", ExportOptions(split="test"), extra)
    assert tree_bytes(tmp_path / "a") == tree_bytes(tmp_path / "b")
    assert not (tmp_path / "a" / "images").exists()
    tasks = json.loads((tmp_path / "a" / "tasks.json").read_text())
    head, data = tasks[0]["data"]["image"].split(",", 1)
    assert head == "data:image/png;base64" and base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n"


def _annotate(task: dict[str, Any], choice: str, user: Any, *, at: str, cancelled: bool = False) -> None:
    """What Label Studio's JSON export holds after a person picked ``choice`` (its documented task format)."""
    task.setdefault("annotations", []).append({
        "id": len(task.get("annotations", [])) + 1, "completed_by": user, "was_cancelled": cancelled,
        "ground_truth": False, "created_at": at, "updated_at": at, "lead_time": 2.5, "task": 1,
        "result": [] if cancelled else [{"id": "x1", "from_name": "label", "to_name": "image", "type": "choices",
                                         "origin": "manual", "value": {"choices": [choice]}}]})


def test_label_studio_round_trip_stores_exactly_the_edits(labelled: Labelled, tmp_path: Path) -> None:
    t = labelled
    out = tmp_path / "ls"
    export_dataset(t.ds.layout, "labelstudio", out, ExportOptions(include="all", split="train"))
    tasks = json.loads((out / "tasks.json").read_text())
    by_id = {task["data"]["frame_id"]: task for task in tasks}
    unl = [f for f in t.unlabelled if f in by_id and f not in t.hand][:3]
    pos = [f for f in t.positives if f in by_id and f not in t.hand][:2]
    _annotate(by_id[unl[0]], "NO GO", 7, at="2026-01-01T10:00:00Z")
    _annotate(by_id[unl[1]], "GO", {"id": 8, "email": "eve@example.org"}, at="2026-01-01T10:01:00Z")
    _annotate(by_id[pos[0]], "NO GO", 7, at="2026-01-01T10:02:00Z")  # rejects Algorithm 1's prediction
    _annotate(by_id[pos[1]], "GO", 7, at="2026-01-01T10:03:00Z")  # accepts it
    _annotate(by_id[unl[2]], "unsure", 7, at="2026-01-01T10:04:00Z")
    _annotate(by_id[unl[2]], "NO GO", 7, at="2026-01-01T10:09:00Z")  # the same person, later: this one counts
    _annotate(by_id[unl[0]], "GO", 9, at="2026-01-01T10:05:00Z", cancelled=True)  # skipped
    for task in tasks:  # Label Studio adds its own keys to an export
        task.update(id=1, project=3, created_at="2026-01-01T09:00:00Z")
    edited = tmp_path / "project-3-at-2026.json"
    edited.write_text(json.dumps(tasks))
    store = LabelStore(t.ds.layout.labels_db)
    before = store.count()
    report = import_labels(t.ds.layout, edited)
    new = {(e.frame_id, e.label, e.annotator) for e in store.events()[before:]}
    assert new == {(unl[0], "no_go", "label-studio-user-7"), (unl[1], "go", "eve@example.org"),
                   (pos[0], "no_go", "label-studio-user-7"), (pos[1], "go", "label-studio-user-7"),
                   (unl[2], "no_go", "label-studio-user-7")}
    assert report.superseded == 1
    assert [(p.what, p.count) for p in report.problems] == [("of annotations skipped (cancelled) in Label Studio", 1)]
    assert import_labels(t.ds.layout, edited).written == 0  # idempotent
    bob = import_labels(t.ds.layout, edited, annotator="bob")  # --annotator names who labelled the whole file
    assert bob.written == 5 and {e.annotator for e in store.events()[-5:]} == {"bob"}


def test_label_studio_json_min_export_imports_too(labelled: Labelled, tmp_path: Path) -> None:
    t = labelled
    rows = [{"id": 1, "image": "/data/local-files/?d=images/x.png", "frame_id": t.unlabelled[9], "label": "NO GO",
             "annotator": "ann@example.org", "annotation_id": 3, "lead_time": 1.0},
            {"id": 2, "image": f"/data/local-files/?d=images/{t.unlabelled[8].replace(':', '_')}.png",
             "label": {"choices": ["GO"]}, "annotator": 4}]
    path = tmp_path / "min.json"
    path.write_text(json.dumps(rows))
    import_labels(t.ds.layout, path)
    store = LabelStore(t.ds.layout.labels_db)
    assert store.current_for("ann@example.org")[t.unlabelled[9]].label == "no_go"
    assert store.current_for("label-studio-user-4")[t.unlabelled[8]].label == "go"  # frame from the image name
