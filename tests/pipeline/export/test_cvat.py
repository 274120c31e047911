# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""The cvat export, checked against CVAT's documented "CVAT for images 1.1" format with zipfile and xml.etree
(datumaro cannot be installed beside this project's pins), and its round trip back."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from PIL import Image

from pipeline.errors import ExportError, LabelError
from pipeline.export.run import export_dataset
from pipeline.export.select import ExportOptions, select_frames
from pipeline.labels.io import import_labels
from pipeline.labels.store import LabelStore
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template  # noqa: F401


def test_cvat_zip_follows_the_cvat_for_images_layout(labelled_template: Labelled, tmp_path: Path) -> None:
    t = labelled_template
    out = tmp_path / "cvat.zip"
    export_dataset(t.ds.layout, "cvat", out, ExportOptions(include="all"))
    sel = select_frames(t.ds.layout, ExportOptions(include="all"))
    with zipfile.ZipFile(out) as zf:
        assert zf.testzip() is None
        names = zf.namelist()
        assert names[0] == "annotations.xml" and len(names) == len(sel) + 1
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        root = ElementTree.fromstring(zf.read("annotations.xml"))
        assert root.tag == "annotations" and root.findtext("version") == "1.1"
        task = root.find("meta/task")
        assert task is not None and task.findtext("mode") == "annotation" and task.findtext("size") == str(len(sel))
        labels = {lab.findtext("name"): lab.findtext("type") for lab in task.iter("label")}
        assert labels == {"go": "tag", "no_go": "tag", "unsure": "tag"}
        images = root.findall("image")
        assert [int(i.get("id", "")) for i in images] == list(range(len(sel)))
        assert [i.get("name") for i in images] == sorted(i.get("name", "") for i in images)  # ids: lexical order
        want = {f.name + ".png": f for f in sel.frames()}
        for el in images:
            f = want[el.get("name", "")]
            png = Image.open(io.BytesIO(zf.read(f"images/{el.get('name')}")))
            assert png.size == (int(el.get("width", "")), int(el.get("height", ""))) == (128, 128)
            tags = [(tag.get("label"), tag.get("source")) for tag in el.findall("tag")]
            assert tags == ([("go", "auto")] if f.label_source == "algorithm1" else [])
            assert all(tag[0] in labels for tag in tags)


def test_cvat_export_is_reproducible_and_needs_a_zip_name(labelled_template: Labelled, tmp_path: Path) -> None:
    t = labelled_template
    export_dataset(t.ds.layout, "cvat", tmp_path / "a.zip", ExportOptions())
    export_dataset(t.ds.layout, "cvat", tmp_path / "b.zip", ExportOptions())
    assert (tmp_path / "a.zip").read_bytes() == (tmp_path / "b.zip").read_bytes()
    export_dataset(t.ds.layout, "cvat", tmp_path / "a.zip", ExportOptions())  # replaces its own earlier export
    with pytest.raises(ExportError, match="the cvat export is a zip file"):
        export_dataset(t.ds.layout, "cvat", tmp_path / "c", ExportOptions())
    (tmp_path / "other.zip").write_bytes(b"not ours")
    with pytest.raises(ExportError, match="exists and is not an earlier gonogo-data cvat export"):
        export_dataset(t.ds.layout, "cvat", tmp_path / "other.zip", ExportOptions())


def _cvat_download(xml: bytes, path: Path) -> Path:
    """What CVAT's "Export task dataset" (CVAT for images 1.1, without images) downloads: a zip of annotations.xml."""
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("annotations.xml", xml)
    return path


def test_cvat_round_trip_stores_exactly_the_edits(labelled: Labelled, tmp_path: Path) -> None:
    t = labelled
    out = tmp_path / "cvat.zip"
    export_dataset(t.ds.layout, "cvat", out, ExportOptions(include="all", split="train"))
    with zipfile.ZipFile(out) as zf:
        root = ElementTree.fromstring(zf.read("annotations.xml"))
    # as CVAT exports it: its own meta (owner, assignee, dates), the images by the names we gave
    task = root.find("meta/task")
    assert task is not None
    owner = ElementTree.SubElement(task, "owner")
    ElementTree.SubElement(owner, "username").text = "admin"
    assignee = ElementTree.SubElement(task, "assignee")
    ElementTree.SubElement(assignee, "username").text = "carol"
    images = {el.get("name", "").removesuffix(".png").replace("_", ":"): el for el in root.findall("image")}
    auto = [f for f, el in images.items() if el.find("tag") is not None]
    bare = [f for f, el in images.items() if el.find("tag") is None and f not in t.hand]
    images[auto[0]].find("tag").set("label", "no_go")  # type: ignore[union-attr]  # a person corrects GO
    images[auto[0]].find("tag").set("source", "semi-auto")  # type: ignore[union-attr]
    images[auto[1]].find("tag").set("source", "file")  # type: ignore[union-attr]  # untouched, re-sourced
    images[auto[2]].remove(images[auto[2]].find("tag"))  # type: ignore[arg-type]  # removed, no label given
    images[auto[3]].find("tag").set("source", "manual")  # type: ignore[union-attr]  # confirmed by hand
    ElementTree.SubElement(images[bare[0]], "tag", label="no_go", source="manual")
    ElementTree.SubElement(images[bare[1]], "tag", label="unsure", source="manual")
    ElementTree.SubElement(images[bare[2]], "tag", label="no_go", source="manual")
    ElementTree.SubElement(images[bare[2]], "tag", label="go", source="manual")  # two tags: refused
    download = _cvat_download(ElementTree.tostring(root, xml_declaration=True, encoding="utf-8"),
                              tmp_path / "task_7_dataset.zip")
    store = LabelStore(t.ds.layout.labels_db)
    before = store.count()
    report = import_labels(t.ds.layout, download)
    new = {(e.frame_id, e.label, e.annotator) for e in store.events()[before:]}
    assert new == {(auto[0], "no_go", "carol"), (auto[3], "go", "carol"), (bare[0], "no_go", "carol"),
                   (bare[1], "unsure", "carol")}
    assert report.prelabels_unchanged == len(auto) - 3  # all but the changed, removed and confirmed
    problems = {p.what: p.examples for p in report.problems}
    assert problems["of images with several tags (keep one: go, no_go or unsure)"] == (
        bare[2].replace(":", "_") + ".png",)
    removed = next(v for k, v in problems.items() if "Algorithm 1 tag was removed" in k)
    assert removed == (auto[2],)
    assert import_labels(t.ds.layout, download).written == 0  # idempotent
    # the bare annotations.xml works as well, and --annotator overrides the file's user
    xml = tmp_path / "annotations.xml"
    xml.write_bytes(zipfile.ZipFile(download).read("annotations.xml"))
    assert import_labels(t.ds.layout, xml, annotator="dan").written == 4


def test_cvat_video_exports_and_foreign_names_are_refused(labelled: Labelled, tmp_path: Path) -> None:
    video = tmp_path / "video.xml"
    video.write_text('<?xml version="1.0"?><annotations><version>1.1</version><meta/>'
                     '<track id="0" label="go" source="manual"><box frame="0"/></track></annotations>')
    with pytest.raises(LabelError, match="a CVAT for video export"):
        import_labels(labelled.ds.layout, video, annotator="a")
    foreign = tmp_path / "foreign.xml"
    foreign.write_text('<annotations><version>1.1</version><image id="0" name="IMG_0001.jpg" width="1" height="1">'
                       '<tag label="go" source="manual"/></image></annotations>')
    with pytest.raises(LabelError, match=r"no row matched .*image name is not an exported frame's.*IMG_0001\.jpg"):
        import_labels(labelled.ds.layout, foreign, annotator="a")
