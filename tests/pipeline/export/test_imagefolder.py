# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""The imagefolder export: opened with `datasets`' imagefolder loader; labels edited in metadata.csv come back."""

from __future__ import annotations

import csv
from pathlib import Path

import pyarrow.compute as pc
import pytest

from pipeline.dataset.manifest import read_frames, write_frames_part
from pipeline.errors import ExportError
from pipeline.export.run import export_dataset
from pipeline.export.select import ExportOptions, select_frames
from pipeline.labels.io import import_labels
from pipeline.labels.store import LabelStore
from schemas.tables import IMAGEFOLDER_METADATA
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template, tree_bytes  # noqa: F401
from tests.pipeline.export.test_hf import offline  # noqa: F401


def test_imagefolder_layout_opens_with_the_imagefolder_loader(labelled_template: Labelled, tmp_path: Path,
                                                              offline: None) -> None:
    import datasets

    t = labelled_template
    out = tmp_path / "folders"
    export_dataset(t.ds.layout, "imagefolder", out, ExportOptions())
    sel = select_frames(t.ds.layout, ExportOptions())
    want = {f.frame_id: f.label for f in sel.frames()}
    for split in ("train", "test"):
        rows = list(csv.DictReader((out / split / "metadata.csv").open()))
        assert list(rows[0]) == IMAGEFOLDER_METADATA.names
        for r in rows:
            assert ":" not in r["file_name"] and (out / split / r["file_name"]).is_file()
            assert r["file_name"].split("/")[0] == r["label"] == want[r["frame_id"]]
    # class folders as torchvision / Keras read them: split/<class>/*.png
    assert {p.name for p in (out / "train").iterdir() if p.is_dir()} == {"go", "no_go"}
    loaded = datasets.load_dataset("imagefolder", data_dir=str(out))
    assert sorted(loaded) == ["test", "train"]
    assert sum(loaded[s].num_rows for s in loaded) == len(sel)
    got = {r["frame_id"]: r["label"] for s in loaded for r in loaded[s].remove_columns("image")}
    assert got == want  # metadata.csv joined on file_name
    assert loaded["train"][0]["image"].size == (128, 128)


def test_imagefolder_refuses_frames_without_a_class(labelled_template: Labelled, tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="imagefolder has a folder per class and none for frames without a class"):
        export_dataset(labelled_template.ds.layout, "imagefolder", tmp_path / "f", ExportOptions(include="all"))
    assert not (tmp_path / "f").exists()


def test_imagefolder_is_reproducible(labelled_template: Labelled, tmp_path: Path) -> None:
    export_dataset(labelled_template.ds.layout, "imagefolder", tmp_path / "a", ExportOptions())
    export_dataset(labelled_template.ds.layout, "imagefolder", tmp_path / "b", ExportOptions())
    assert tree_bytes(tmp_path / "a") == tree_bytes(tmp_path / "b")


def test_labels_edited_in_metadata_csv_come_back_even_after_a_re_ingest(labelled: Labelled, tmp_path: Path) -> None:
    t = labelled
    out = tmp_path / "folders"
    export_dataset(t.ds.layout, "imagefolder", out, ExportOptions(split="train"))
    path = out / "train" / "metadata.csv"
    rows = list(csv.DictReader(path.open()))
    algo = [r for r in rows if r["label_source"] == "algorithm1"]
    assert {r["annotator"] for r in algo} == {"algorithm1"}
    hand = [r for r in rows if r["label_source"] == "hand"]
    edits = {algo[0]["frame_id"]: "no_go", algo[1]["frame_id"]: "unsure", hand[0]["frame_id"]: "go"}
    assert hand[0]["label"] == "no_go"
    for r in rows:
        if r["frame_id"] in edits:
            r["label"] = edits[r["frame_id"]]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    # a re-ingest with other sampling: every frame of the recording moves by 1 ms, so their ids change, and (as
    # ingest does) the hand labels re-attach to the new frames
    rid = algo[0]["recording_id"]
    assert all(f.startswith(rid) for f in edits)
    part = read_frames(t.ds.layout, filter_expr=pc.field("recording_id") == rid)
    stamps = pc.add(part.column("stamp_ns"), 1_000_000)
    flips = part.column("flipped").to_pylist()
    ids = [f"{rid}:{s}:front" + (":flip" if fl else "") for s, fl in zip(stamps.to_pylist(), flips, strict=True)]
    write_frames_part(t.ds.layout, rid, part.set_column(part.schema.get_field_index("stamp_ns"), "stamp_ns", stamps)
                      .set_column(0, "frame_id", [ids]))
    store = LabelStore(t.ds.layout.labels_db)

    def moved(fid: str) -> str:
        return f"{rid}:{int(fid.split(':')[1]) + 1_000_000}:front"

    for e in store.current():
        if e.frame_id.startswith(rid):
            store.add(moved(e.frame_id), e.label, e.annotator, source="reattach")
    before = store.count()

    refused = import_labels(t.ds.layout, path)  # the edited algorithm1 rows need to say who edited them
    assert [p.count for p in refused.problems if "without an annotator" in p.what] == [2]
    assert refused.written == 1  # ann's own row, changed
    report = import_labels(t.ds.layout, path, annotator="ann")
    assert report.written == 2 and report.prelabels_unchanged == len(rows) - 2  # ann's row is now current
    new = store.events()[before:]
    assert sorted((e.frame_id, e.label, e.annotator) for e in new) == \
        sorted((moved(f), lab, "ann") for f, lab in edits.items())
    again = import_labels(t.ds.layout, path, annotator="ann")
    assert again.written == 0
