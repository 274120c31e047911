"""Label-free adaptation: Gen^-1 fine-tuned on a building's calibration part, scored with and without."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import make_split
from pipeline.labels.store import LabelStore
from schemas.layout import RunLayout
from tests.factories import FactoryDataset, make_dataset
from training.adapt import AdaptConfig, adapt_invgen, compare_adaptation, split_halves
from training.checkpoint import load_backbone, load_checkpoint
from training.data import load_labeled
from training.features import extract_features
from training.runtime import make_runtime


def test_split_halves_keeps_twins_together_and_needs_no_seed() -> None:
    ids = [f"f{i}" for i in range(10)] + [f"f{i}~flip" for i in range(10)]
    fit, held = split_halves(ids)
    assert (fit ^ held).all() and 8 <= int(held.sum()) <= 12
    assert split_halves(ids)[0].tolist() == fit.tolist()


def test_adaptation_changes_only_gen_inverse_and_lowers_r_s_on_its_images(tiny_run: Path,
                                                                          gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    cfg = load_checkpoint(run.gan_checkpoint, "gan").train_config
    backbone = load_backbone(run, cfg.features)
    rt = make_runtime("cpu", "fp32", 1)
    rt.prepare(backbone.module)
    images = load_labeled(gonet_dataset.layout, "test", cfg.model.image_size).images[:16]
    gen_before = {k: v.clone() for k, v in backbone.module.generator.state_dict().items()}
    inv_before = {k: v.clone() for k, v in backbone.module.invgen.state_dict().items()}
    adapted = adapt_invgen(backbone.module, images, rt, AdaptConfig(steps=30, lr=1e-3, batch_size=8))
    for k, v in backbone.module.generator.state_dict().items():
        assert torch.equal(v, gen_before[k])  # Gen untouched
    for k, v in backbone.module.invgen.state_dict().items():
        assert torch.equal(v, inv_before[k])  # the run's Gen^-1 untouched: the adapted one is a copy
    r0 = extract_features(backbone.module, images, rt, keep="").r_s.mean()
    r1 = extract_features(adapted, images, rt, keep="").r_s.mean()
    assert r1 < r0


@pytest.fixture(scope="module")
def split_dataset(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    """3 buildings x 2 recordings: one train, one val, one test, each held-out one with a calibration part."""
    ds = make_dataset(tmp_path_factory.mktemp("adapt") / "ds", buildings=("alpha", "gamma", "delta"),
                      recordings_per_building=2, frames_per_recording=48)
    make_split(ds.layout, ["delta"], val_buildings=["gamma"], seed=0, positives=8, negatives=8)
    LabelStore(ds.layout.labels_db).add_many(
        [(fid, "go" if trav else "no_go") for fid, trav in sorted(ds.truth.items())], "truth")
    materialise_sets(ds.layout)
    return ds


def test_compare_adaptation_on_a_validation_building(tiny_run: Path, split_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)  # its backbone, on another dataset's building: what matters is the protocol
    cfg = load_checkpoint(run.gan_checkpoint, "gan").train_config
    backbone = load_backbone(run, cfg.features)
    rt = make_runtime("cpu", "fp32", 1)
    rt.prepare(backbone.module)
    test = load_labeled(split_dataset.layout, "val", cfg.model.image_size)
    building = sorted(set(test.buildings))[0]
    mask = np.array([b == building for b in test.buildings])
    out = compare_adaptation(backbone, rt, split_dataset.layout, building,
                             test.images[torch.as_tensor(np.flatnonzero(mask))], test.go.numpy()[mask],
                             cfg.model.image_size, AdaptConfig(steps=5, batch_size=8))
    assert out.n_fit > 0 and out.n_held > 0 and out.building == "gamma"
    for block in (out.with_adaptation, out.without):
        assert set(block) >= {"auroc", "accuracy", "recall_go", "recall_no_go", "a_th"}
