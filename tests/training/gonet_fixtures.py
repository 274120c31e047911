"""Shared helpers of the GONet trainer tests: a factory dataset with materialised sets and tiny configs."""

from __future__ import annotations

from pathlib import Path

from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import make_split
from pipeline.labels.store import LabelStore
from tests.factories import FactoryDataset, make_dataset

BUILDINGS = ("alpha", "beta", "gamma")
TEST_BUILDING = "gamma"

# tiny sizes: 32x32 images, width 8 (f(X) is 64 x 2 x 2); a few steps per stage
TINY = [
    "threads=1",  # the shared test machine is busy; one thread per process avoids oversubscription
    "model.image_size=32", "model.width=8", "model.nz=16",
    "gan.steps=6", "gan.batch_size=16", "gan.budget_s=0", "gan.checkpoint_every_s=0",
    "invgen.steps=4", "invgen.batch_size=16", "invgen.budget_s=0", "invgen.checkpoint_every_s=0",
    "fc.epochs=5", "fc.patience=3", "fc.budget_s=0", "fc.batch_size=16",
    "eval.speed_seconds=0.05", "eval.speed_batch=8", "eval.n_grid=3",
]


def make_sets_dataset(root: Path, *, frames_per_recording: int = 72, positives: int = 400,
                      negatives: int = 400, seed: int = 0) -> FactoryDataset:
    """A factory dataset split with ``gamma`` held out, every frame labelled from the factory's truth by one
    annotator (standing in for a person), and the sets materialised by `gonogo-data sets`'s library call."""
    ds = make_dataset(root, buildings=BUILDINGS, frames_per_recording=frames_per_recording, seed=seed)
    make_split(ds.layout, [TEST_BUILDING], seed=seed, positives=positives, negatives=negatives)
    LabelStore(ds.layout.labels_db).add_many(
        [(fid, "go" if trav else "no_go") for fid, trav in sorted(ds.truth.items())], "truth")
    materialise_sets(ds.layout)
    return ds


def second_seed_run(run: Path, dst: Path) -> Path:
    """A copy of ``run`` whose fc-RDF head has its weights doubled: a second model, so that the ensemble's mean logit
    differs from either run's."""
    import shutil

    import torch

    from schemas.layout import RunLayout
    from training.checkpoint import load_checkpoint, save_checkpoint

    shutil.copytree(run, dst)
    path = RunLayout(dst).checkpoint("fc-RDF")
    ckpt = load_checkpoint(path)
    ckpt.modules["head"] = {k: 2 * v if torch.is_floating_point(v) else v for k, v in ckpt.modules["head"].items()}
    save_checkpoint(path, ckpt)
    return dst
