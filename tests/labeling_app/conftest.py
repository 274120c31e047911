"""Fixtures of the labelling app tests: a small real dataset with a split, and an AppTest runner."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import pytest
from streamlit import config as st_config
from streamlit.testing.v1 import AppTest

from pipeline.curation.split import make_split
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout
from tests.factories import FactoryDataset, make_dataset

APP = Path(__file__).resolve().parents[2] / "labeling_app" / "streamlit_app.py"
TIMEOUT_S = 30


@pytest.fixture(scope="session")
def _dataset_template(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    ds = make_dataset(tmp_path_factory.mktemp("template") / "ds", frames_per_recording=60)
    make_split(ds.layout, ["gamma"], seed=0, positives=5, negatives=3)
    return ds


@pytest.fixture
def dataset(tmp_path: Path, _dataset_template: FactoryDataset) -> FactoryDataset:
    """Three buildings x 1 recording x 60 frames; test building gamma; 5 positives and 3 NO GO per split.

    A fresh copy per test (written once per session), without labels.
    """
    root = tmp_path / "ds"
    shutil.copytree(_dataset_template.layout.root, root)
    return replace(_dataset_template, layout=DatasetLayout(root))


@pytest.fixture(scope="session")
def _val_template(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    ds = make_dataset(tmp_path_factory.mktemp("val") / "ds", buildings=("alpha", "beta", "gamma", "delta"),
                      recordings_per_building=2)
    make_split(ds.layout, ["delta"], val_buildings=["gamma"], seed=0, positives=5, negatives=3)
    return ds


@pytest.fixture
def val_dataset(tmp_path: Path, _val_template: FactoryDataset) -> FactoryDataset:
    """Four buildings x 2 recordings x 60 frames; validation building gamma, test building delta, each with one
    whole recording as its calibration part; 5 positives and 3 NO GO per split. A fresh copy per test."""
    root = tmp_path / "val"
    shutil.copytree(_val_template.layout.root, root)
    return replace(_val_template, layout=DatasetLayout(root))


@pytest.fixture
def loopback() -> Iterator[None]:
    """What ``labeling_app/.streamlit/config.toml`` does for a real server (AppTest does not read that file)."""
    old = st_config.get_option("server.address"), st_config.get_option("browser.gatherUsageStats")
    st_config.set_option("server.address", "127.0.0.1")
    st_config.set_option("browser.gatherUsageStats", False)
    yield
    st_config.set_option("server.address", old[0])
    st_config.set_option("browser.gatherUsageStats", old[1])


AppFactory = Callable[..., AppTest]


@pytest.fixture
def app(monkeypatch: pytest.MonkeyPatch, loopback: None) -> AppFactory:
    """``app(*args)`` runs the page with ``args`` after ``--`` (as ``streamlit run labeling_app -- args``)."""

    def run(*args: str) -> AppTest:
        monkeypatch.setattr(sys, "argv", [str(APP), *args])
        at = AppTest.from_file(str(APP), default_timeout=TIMEOUT_S)
        at.run()
        return at

    return run


def store_of(ds: FactoryDataset) -> LabelStore:
    return LabelStore(ds.layout.labels_db)
