"""A small labelled dataset for the export tests: 3 buildings x 60 frames, a split and a few hand labels."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from pipeline.curation.split import make_split
from pipeline.dataset.manifest import read_frames
from pipeline.labels.store import LabelStore
from tests.factories import FactoryDataset, make_dataset
from tests.pipeline.sets_fixtures import BUILDINGS, private_copy


@dataclass(frozen=True)
class Labelled:
    ds: FactoryDataset
    positives: list[str]  # unflipped auto-positive frame ids, sorted
    unlabelled: list[str]  # unflipped frames Algorithm 1 did not mark, sorted
    hand: dict[str, str]  # frame_id -> ann's current label


def _auto(ds: FactoryDataset) -> tuple[list[str], list[str]]:
    t = read_frames(ds.layout, columns=["frame_id", "flipped", "auto_label"]).to_pylist()
    pos = sorted(r["frame_id"] for r in t if not r["flipped"] and r["auto_label"] == "positive")
    unl = sorted(r["frame_id"] for r in t if not r["flipped"] and r["auto_label"] == "unlabeled")
    return pos, unl


def label(ds: FactoryDataset) -> Labelled:
    """Split (test building beta) and give annotator ``ann`` labels of every kind."""
    make_split(ds.layout, ["beta"], positives=5, negatives=5)
    pos, unl = _auto(ds)
    hand = {unl[0]: "no_go", unl[1]: "no_go", unl[2]: "go", unl[3]: "unsure", pos[0]: "no_go", pos[1]: "go",
            pos[2]: "unsure"}
    store = LabelStore(ds.layout.labels_db)
    for fid, lab in hand.items():
        store.add(fid, lab, "ann")
    store.add(unl[4], "no_go", "other")  # a second annotator's label: not ann's, never exported for ann
    return Labelled(ds, pos, unl, hand)


@pytest.fixture(scope="session")
def labelled_template(tmp_path_factory: pytest.TempPathFactory) -> Labelled:
    ds = make_dataset(tmp_path_factory.mktemp("export") / "ds", buildings=BUILDINGS)
    return label(ds)


@pytest.fixture
def labelled(labelled_template: Labelled, tmp_path: Path) -> Labelled:
    """A private copy (for tests that import labels)."""
    t = labelled_template
    return Labelled(private_copy(t.ds, tmp_path / "ds"), t.positives, t.unlabelled, t.hand)


def tree_bytes(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (or the file itself) by relative path, with its bytes."""
    if root.is_file():
        return {root.name: root.read_bytes()}
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
