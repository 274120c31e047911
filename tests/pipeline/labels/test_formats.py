# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""Hostile Label Studio and CVAT files (written here): bounded memory, one-line errors, the newest label winning,
and a file's own problems reported before a missing annotator."""

from __future__ import annotations

import json
import tracemalloc
import zipfile
from pathlib import Path
from typing import Any

import pytest

from pipeline.errors import LabelError
from pipeline.labels.formats import read_cvat, read_labelstudio
from pipeline.labels.io import import_labels
from pipeline.labels.store import LabelStore
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template  # noqa: F401

MIB = 1 << 20


def _image(frame_id: str, label: str = "go") -> str:
    name = frame_id.replace(":", "_") + ".png"
    return f'<image id="0" name="{name}" width="128" height="128"><tag label="{label}" source="manual"/></image>'


def _cvat_zip(path: Path, xml: bytes) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("annotations.xml", xml)
    return path


def test_cvat_zip_decompressing_past_the_limit_is_refused_while_streaming(labelled: Labelled, tmp_path: Path
                                                                         ) -> None:
    padding = b" " * (8 * MIB)  # whitespace compresses to almost nothing: 8 MiB of XML in a small zip
    bomb = _cvat_zip(tmp_path / "bomb.zip",
                     b"<annotations><version>1.1</version>" + padding + _image(labelled.positives[0]).encode()
                     + b"</annotations>")
    assert bomb.stat().st_size < 64 * 1024
    tracemalloc.start()
    try:
        with pytest.raises(LabelError, match=r"bomb\.zip: annotations\.xml holds more than 1,048,576 bytes .*; "
                                             r"split the CVAT task"):
            read_cvat(bomb, max_bytes=MIB)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2 * MIB


def test_cvat_whitespace_inside_and_between_images_costs_no_memory(labelled: Labelled, tmp_path: Path) -> None:
    pad = b" " * (6 * MIB)
    fids = labelled.unlabelled[5:7]
    xml = (b"<annotations><version>1.1</version><meta><task><assignee><username>carol" + pad
           + b"</username></assignee></task></meta>" + pad + _image(fids[0], "no_go").replace("<tag", " " * MIB
                                                                                            + "<tag").encode()
           + pad + _image(fids[1], "unsure").encode() + b"</annotations>")
    path = _cvat_zip(tmp_path / "padded.zip", xml)
    tracemalloc.start()
    try:
        rows = read_cvat(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 4 * MIB  # the old iterparse kept every run of whitespace: 20 MB here
    assert [(r["frame_id"], r["label"], r["annotator"]) for r in rows] == [
        (fids[0], "no_go", "carol"), (fids[1], "unsure", "carol")]


def test_cvat_element_count_limit_is_a_clear_error_and_stores_nothing(labelled: Labelled, tmp_path: Path) -> None:
    xml = tmp_path / "many.xml"
    xml.write_text("<annotations>" + "<image name='x.png'/>" * 2000 + "</annotations>")
    with pytest.raises(LabelError, match=r"many\.xml: annotations\.xml holds more than 1,000 elements"):
        read_cvat(xml, max_elements=1000)
    store = LabelStore(labelled.ds.layout.labels_db)
    before = store.count()
    with pytest.raises(LabelError, match="no row matched"):  # under the default limits it is just foreign names
        import_labels(labelled.ds.layout, xml, annotator="a")
    assert store.count() == before


def _ls_file(path: Path, doc: Any) -> Path:
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


@pytest.mark.parametrize(("name", "doc", "why"), [
    ("data_string", [{"id": 1, "data": "frame", "annotations": []}], "of tasks whose `data` is not an object"),
    ("value_string", [{"id": 1, "data": {"frame_id": "f"}, "annotations": [
        {"result": [{"type": "choices", "value": "GO"}], "completed_by": 1}]}],
     "of annotations whose choices `value` is not an object"),
    ("deep", "[" * 100_000 + "]" * 100_000, "JSON nested too deep to be a Label Studio export"),
])
def test_label_studio_files_of_the_wrong_shape_are_one_line_errors(labelled: Labelled, tmp_path: Path, name: str,
                                                                   doc: Any, why: str) -> None:
    path = _ls_file(tmp_path / f"{name}.json", doc)
    store = LabelStore(labelled.ds.layout.labels_db)
    before = store.count()
    with pytest.raises(LabelError, match=why):
        import_labels(labelled.ds.layout, path, annotator="a")
    assert store.count() == before


def test_label_studio_choices_as_a_string_reports_the_rows_problem_not_a_missing_annotator(
        labelled: Labelled, tmp_path: Path) -> None:
    fid = labelled.unlabelled[5]
    path = _ls_file(tmp_path / "choices.json", [{"id": 1, "data": {"frame_id": fid}, "annotations": [
        {"result": [{"type": "choices", "value": {"choices": "NO GO"}}]}]}])
    with pytest.raises(LabelError, match=r"1 row\(s\) of annotations whose `choices` is not a list") as err:
        import_labels(labelled.ds.layout, path)
    assert "annotator" not in str(err.value).split(";")[0]


def _task(fid: str, choice: str, at: str, user: str = "carol@example.org") -> dict[str, Any]:
    return {"id": abs(hash((fid, at))) % 1000, "data": {"frame_id": fid}, "annotations": [
        {"id": 1, "result": [{"type": "choices", "value": {"choices": [choice]}}], "completed_by": {"email": user},
         "updated_at": at, "created_at": at}]}


def test_two_tasks_of_one_frame_keep_the_newest_by_updated_at_and_count_the_conflict(labelled: Labelled,
                                                                                    tmp_path: Path) -> None:
    fid, other = labelled.unlabelled[5], labelled.unlabelled[6]
    path = _ls_file(tmp_path / "dup.json", [
        _task(fid, "NO GO", "2024-05-02T10:00:00.000000Z"),  # newer, but first in the file
        _task(other, "GO", "2024-05-01T09:00:00.000000Z"),
        _task(fid, "GO", "2024-05-01T10:00:00.000000Z"),  # older, last in the file
    ])
    assert [r["label"] for r in read_labelstudio(path)] == ["GO", "GO", "NO GO"]  # oldest first
    report = import_labels(labelled.ds.layout, path)
    current = {e.frame_id: e.label for e in LabelStore(labelled.ds.layout.labels_db).current()
               if e.annotator == "carol@example.org"}
    assert current == {fid: "no_go", other: "go"}
    assert report.conflicts == 1
    assert "1 frame(s) given conflicting labels by one annotator" in report.render()
