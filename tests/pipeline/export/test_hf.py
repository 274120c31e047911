# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""The hf export, opened with the real `datasets` library (offline, a private cache)."""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline.dataset.images import load_frame_image
from pipeline.errors import ExportError
from pipeline.export.hf import write_hf
from pipeline.export.run import export_dataset
from pipeline.export.select import ExportOptions, select_frames
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template, tree_bytes  # noqa: F401


@pytest.fixture
def offline(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf-home"))
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf-cache"))
    yield


def test_hf_export_loads_with_datasets_images_labels_and_counts(labelled_template: Labelled, tmp_path: Path,
                                                                offline: None) -> None:
    import datasets

    t = labelled_template
    sel = select_frames(t.ds.layout, ExportOptions())
    out = tmp_path / "hf"
    report = write_hf(sel, out, license_id="cc-by-4.0", rows_per_shard=10)
    loaded = datasets.load_dataset(str(out))
    assert sorted(loaded) == ["test", "train"]
    for c in sel.counts:
        assert loaded[c.split].num_rows == c.frames
    train = loaded["train"]
    assert train.features["label"].names == ["no_go", "go"]
    assert isinstance(train.features["image"], datasets.Image)
    want = {f.frame_id: f for f in sel.frames()}
    for row in train:
        f = want[row["frame_id"]]
        assert row["label"] == f.class_index and row["label_source"] == f.label_source
        assert row["annotator"] == f.annotator and row["stamp_ns"] == f.stamp_ns
        expected = load_frame_image(t.ds.layout, f.image_path)
        assert np.array_equal(np.asarray(row["image"].convert("RGB")), expected)
    assert train.features["label"].int2str(train[0]["label"]) in ("go", "no_go")
    assert report.frames == len(sel) and len(list((out / "data").glob("train-*-of-*.parquet"))) == 3  # 26 rows

    card = (out / "README.md").read_text()
    meta = yaml.safe_load(card.split("---")[1])
    assert meta["annotations_creators"] == ["machine-generated", "expert-generated"]
    assert meta["license"] == "cc-by-4.0" and meta["task_categories"] == ["image-classification"]
    assert meta["size_categories"] == ["n<1K"]
    assert meta["configs"][0]["data_files"] == [{"split": "train", "path": "data/train-*.parquet"},
                                                {"split": "test", "path": "data/test-*.parquet"}]
    assert "| 0.3 | 5 | 3 | 3 | 3 |" in card  # Algorithm 1 parameters of the 3 recordings
    assert "test beta" in card

    # the same features through the plain parquet loader (they live in each shard's metadata too)
    plain = datasets.load_dataset("parquet", data_files={"test": str(out / "data" / "test-*.parquet")})
    assert plain["test"].features == loaded["test"].features


def test_hf_include_all_marks_frames_without_a_class(labelled_template: Labelled, tmp_path: Path,
                                                     offline: None) -> None:
    import datasets

    t = labelled_template
    export_dataset(t.ds.layout, "hf", tmp_path / "hf", ExportOptions(include="all", split="train"))
    train = datasets.load_dataset(str(tmp_path / "hf"), split="train")
    labels = dict(zip(train["frame_id"], train["label"], strict=True))
    assert labels[t.positives[2]] == -1 and labels[t.unlabelled[5]] == -1  # unsure; nobody's label
    assert labels[t.positives[0]] == 0 and labels[t.positives[3]] == 1


def test_hf_export_is_reproducible_and_replaces_only_an_earlier_export(labelled_template: Labelled,
                                                                      tmp_path: Path) -> None:
    t = labelled_template
    sel = select_frames(t.ds.layout, ExportOptions(flipped=True))
    write_hf(sel, tmp_path / "a")
    write_hf(sel, tmp_path / "b")
    first = tree_bytes(tmp_path / "a")
    assert first == tree_bytes(tmp_path / "b")
    write_hf(sel, tmp_path / "a")  # a re-run replaces its own earlier export, with the same bytes
    assert tree_bytes(tmp_path / "a") == first
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(ExportError, match="exists and is not an earlier gonogo-data export"):
        write_hf(sel, tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left


def test_hf_flipped_twins_are_mirrored(labelled_template: Labelled, tmp_path: Path) -> None:
    import pyarrow.parquet as pq
    from PIL import Image

    t = labelled_template
    write_hf(select_frames(t.ds.layout, ExportOptions(flipped=True, split="test")), tmp_path / "hf")
    rows = pq.read_table(next((tmp_path / "hf" / "data").glob("test-*"))).to_pylist()
    by_id = {r["frame_id"]: np.asarray(Image.open(io.BytesIO(r["image"]["bytes"])).convert("RGB")) for r in rows}
    twins = [f for f in by_id if f.endswith(":flip")]
    assert twins and all(np.array_equal(by_id[f], by_id[f[:-5]][:, ::-1]) for f in twins)


def test_hf_card_shows_hostile_building_and_annotator_names_as_text(tmp_path: Path) -> None:
    from markdown_it import MarkdownIt

    from pipeline.curation.split import make_split
    from pipeline.dataset.manifest import read_frames
    from pipeline.labels.store import LabelStore
    from tests.factories import make_dataset

    link, html, esc = "[x](https://evil.example)", "<img src=x onerror=alert(1)>", "hall\x1b]0;t\x07"
    ds = make_dataset(tmp_path / "ds", buildings=(link, html, esc))  # a dataset from before names were checked
    make_split(ds.layout, [html], positives=3, negatives=3)
    fid = next(r["frame_id"] for r in read_frames(ds.layout, columns=["frame_id", "flipped"]).to_pylist()
               if not r["flipped"])
    LabelStore(ds.layout.labels_db).add(fid, "no_go", "<b>ann</b>|x")
    out = tmp_path / "hf"
    export_dataset(ds.layout, "hf", out, ExportOptions(annotator="<b>ann</b>|x"))
    card = (out / "README.md").read_text()
    assert "\x1b" not in card and "\x07" not in card and "hall\\\\x1b\\]0;t\\\\x07" in card
    rendered = MarkdownIt("commonmark").enable("table").render(card.split("---", 2)[2])
    assert "<img" not in rendered and "<a " not in rendered and "<b>" not in rendered
    assert "&lt;img src=x onerror=alert(1)&gt;" in rendered and "[x](https://evil.example)" in rendered
    assert "&lt;b&gt;ann&lt;/b&gt;|x" in rendered  # one table cell, the bar escaped


def test_hf_export_of_no_frame_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    from pipeline.curation.split import make_split
    from tests.factories import make_dataset

    ds = make_dataset(tmp_path / "ds", buildings=("alpha", "beta"), frames_per_recording=24)
    make_split(ds.layout, ["beta"], positives=3, negatives=3)  # no hand label anywhere
    labeled = ExportOptions(include="labeled")
    assert len(select_frames(ds.layout, labeled)) == 0
    out = tmp_path / "hf"
    with pytest.raises(ExportError, match=r"hf: no frame to export with --split all --include labeled .*; label "
                                          r"frames first"):
        export_dataset(ds.layout, "hf", out, labeled)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_hf_val_split_is_the_hubs_validation(tmp_path: Path, offline: None) -> None:
    """The dataset's split `val` loads as the Hub's `validation`; the column `split` keeps the dataset's `val`."""
    import datasets

    from pipeline.curation.split import make_split
    from tests.factories import make_dataset

    ds = make_dataset(tmp_path / "ds", buildings=("alpha", "beta", "gamma"), frames_per_recording=24)
    make_split(ds.layout, ["beta"], val_buildings=["gamma"], positives=3, negatives=3)
    out = tmp_path / "hf"
    export_dataset(ds.layout, "hf", out, ExportOptions(include="all"))
    loaded = datasets.load_dataset(str(out))
    assert sorted(loaded) == ["test", "train", "validation"]
    assert set(loaded["validation"]["split"]) == {"val"} and set(loaded["validation"]["building"]) == {"gamma"}
    assert sorted(p.name.split("-")[0] for p in (out / "data").iterdir()) == ["test", "train", "validation"]
    card = (out / "README.md").read_text()
    meta = yaml.safe_load(card.split("---")[1])
    assert [s["name"] for s in meta["dataset_info"]["splits"]] == ["train", "validation", "test"]
    assert {"split": "validation", "path": "data/validation-*.parquet"} in meta["configs"][0]["data_files"]
    assert "| validation |" in card and "| val |" not in card
