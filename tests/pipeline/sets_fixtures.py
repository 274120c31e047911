"""Shared helpers for the split / labels / sets / status tests: a copied factory dataset and truth files."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from pipeline.dataset.manifest import read_recordings
from schemas.layout import DatasetLayout
from tests.factories import FactoryDataset, make_dataset

BUILDINGS = ("alpha", "beta", "gamma")


def private_copy(template: FactoryDataset, root: Path) -> FactoryDataset:
    """A copy of a session-wide factory dataset at ``root``, for one test to change."""
    shutil.copytree(template.layout.root, root)
    return FactoryDataset(DatasetLayout(root), template.truth, template.buildings)


@pytest.fixture(scope="session")
def template(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    """One factory dataset (3 buildings x 1 recording x 60 frames, 12 auto-positives each), made once."""
    return make_dataset(tmp_path_factory.mktemp("template") / "ds", buildings=BUILDINGS)


@pytest.fixture
def ds(template: FactoryDataset, tmp_path: Path) -> FactoryDataset:
    """A private copy of the template dataset."""
    return private_copy(template, tmp_path / "ds")


def truth_label(traversable: bool) -> str:
    return "go" if traversable else "no_go"


def write_truth_csv(ds: FactoryDataset, path: Path, *, camera_rate: int = 5, jitter_ns: int = 1_000_000) -> Path:
    """A simulator-like ``truth_labels.csv``: one row per *camera* frame (``camera_rate`` per sampled frame),
    keyed by the recording's file name + header stamp; the row at the sampled frame is the true label, the
    in-between rows carry the opposite label so a wrong nearest match would show."""
    recs = {r["recording_id"]: r for r in read_recordings(ds.layout).to_pylist()}
    period = 333_333_333
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["recording", "stamp_ns", "label"])
        for fid, trav in sorted(ds.truth.items()):
            rec_id, stamp, _ = fid.split(":")
            name = recs[rec_id]["name"]
            w.writerow([name, int(stamp) + jitter_ns, truth_label(trav)])
            for k in range(1, camera_rate):
                # farther from this sampled frame than the row above; nearest to this one or the next
                off = k * period // camera_rate
                w.writerow([name, int(stamp) + off, truth_label(not trav)])
    return path


HELD_BUILDINGS = ("alpha", "beta", "gamma", "delta")


@pytest.fixture(scope="session")
def held_template(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    """4 buildings x 2 recordings x 60 frames (12 auto-positives each): whole-recording calibration parts."""
    return make_dataset(tmp_path_factory.mktemp("held") / "ds", buildings=HELD_BUILDINGS, recordings_per_building=2)


@pytest.fixture
def held(held_template: FactoryDataset, tmp_path: Path) -> FactoryDataset:
    """A private copy of ``held_template``."""
    return private_copy(held_template, tmp_path / "held")


@pytest.fixture(scope="session")
def long_template(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    """3 buildings x 1 recording x 600 frames (200 s at 3 fps, 100 auto-positives each): head calibration parts."""
    return make_dataset(tmp_path_factory.mktemp("long") / "ds", buildings=BUILDINGS, frames_per_recording=600)


@pytest.fixture
def long(long_template: FactoryDataset, tmp_path: Path) -> FactoryDataset:
    """A private copy of ``long_template``."""
    return private_copy(long_template, tmp_path / "long")
