# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""Which frames an export holds and with which label, and what it leaves out, counted."""

from __future__ import annotations

import pytest

from pipeline.errors import ExportError
from pipeline.export.select import ExportOptions, select_frames
from pipeline.labels.keys import export_name, parse_export_name
from pipeline.labels.store import LabelStore
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template  # noqa: F401


def test_export_name_is_file_system_safe_and_parses_back() -> None:
    for fid in ("0123456789abcdef:1700000000123456789:front", "rec00:5:back:flip"):
        name = export_name(fid)
        assert ":" not in name
        key = parse_export_name(f"images/{name}.png")
        assert key is not None and key.frame_id == fid
    assert parse_export_name("holiday.png") is None
    assert parse_export_name("a_b_c.png") is None  # the stamp must be an integer


def test_hand_label_overrides_algorithm1_and_unsure_gives_no_class(labelled_template: Labelled) -> None:
    t = labelled_template
    sel = select_frames(t.ds.layout, ExportOptions(include="all"))
    got = {f.frame_id: (f.label, f.label_source, f.annotator) for f in sel.frames()}
    assert got[t.positives[0]] == ("no_go", "hand", "ann")  # a rejected auto-positive
    assert got[t.positives[1]] == ("go", "hand", "ann")
    assert got[t.positives[2]] == (None, "hand", "ann")  # unsure: no class
    assert got[t.positives[3]] == ("go", "algorithm1", None)
    assert got[t.unlabelled[0]] == ("no_go", "hand", "ann")
    assert got[t.unlabelled[4]] == (None, None, None)  # only `other` labelled it; ann is the primary annotator
    assert len(sel) == len(t.positives) + len(t.unlabelled)  # every unflipped frame
    assert sel.left_out.flipped == len(sel)
    assert [c.split for c in sel.counts] == ["train", "test"]
    assert sum(c.frames for c in sel.counts) == len(sel)


def test_include_modes_count_what_they_leave_out(labelled_template: Labelled) -> None:
    t = labelled_template
    auto = select_frames(t.ds.layout, ExportOptions())
    n_all = len(t.positives) + len(t.unlabelled)
    hand_class = sum(v in ("go", "no_go") for v in t.hand.values())
    # auto: every auto-positive without a hand label, plus the hand go / no_go frames
    assert len(auto) == len(t.positives) - 3 + hand_class
    assert auto.left_out.unsure == 2
    assert auto.left_out.unlabeled == n_all - len(auto) - 2
    labeled = select_frames(t.ds.layout, ExportOptions(include="labeled"))
    assert {f.frame_id for f in labeled.frames()} == {f for f, v in t.hand.items() if v != "unsure"}
    assert labeled.left_out.algorithm1_only == len(t.positives) - 3
    flipped = select_frames(t.ds.layout, ExportOptions(flipped=True))
    assert len(flipped) == 2 * len(auto) and flipped.left_out.flipped == 0
    twins = [f for f in flipped.frames() if f.flipped]
    assert all(f.frame_id.endswith(":flip") for f in twins)
    assert {f.frame_id[:-5]: f.label for f in twins} == {f.frame_id: f.label for f in auto.frames()}


def test_split_and_annotator_options(labelled_template: Labelled) -> None:
    t = labelled_template
    test = select_frames(t.ds.layout, ExportOptions(split="test"))
    assert {f.building for f in test.frames()} == {"beta"}
    assert test.left_out.other_split > 0
    other = select_frames(t.ds.layout, ExportOptions(include="labeled", annotator="other"))
    assert [(f.frame_id, f.label, f.annotator) for f in other.frames()] == [(t.unlabelled[4], "no_go", "other")]
    with pytest.raises(ExportError, match="annotator has no labels in this dataset; pick one of: ann, other"):
        select_frames(t.ds.layout, ExportOptions(annotator="nobody"))
    with pytest.raises(ExportError, match="--split val: this dataset's split has no validation buildings"):
        select_frames(t.ds.layout, ExportOptions(split="val"))
    with pytest.raises(ExportError, match="unknown split 'dev'"):
        ExportOptions(split="dev")


def test_without_a_split_every_frame_is_unsplit(labelled: Labelled) -> None:
    labelled.ds.layout.split_json.unlink()
    sel = select_frames(labelled.ds.layout, ExportOptions())
    assert [c.split for c in sel.counts] == ["unsplit"]
    with pytest.raises(ExportError, match="no split yet; run `gonogo-data split` first, or pass --split all"):
        select_frames(labelled.ds.layout, ExportOptions(split="train"))


def test_a_missing_image_is_refused_before_anything_is_written(labelled: Labelled) -> None:
    sel = select_frames(labelled.ds.layout, ExportOptions())
    first = next(sel.frames())
    labelled.ds.layout.resolve(first.image_path).unlink()
    with pytest.raises(ExportError, match=r"1 image\(s\) of exported frames are missing"):
        select_frames(labelled.ds.layout, ExportOptions())
    assert LabelStore(labelled.ds.layout.labels_db).count() == 8
