"""Ranked NO GO candidates (`gonogo-train rank --model RUN --dataset DIR --order anomaly|model`), real tiny GONet.

The GAN and Gen^-1 are trained (a few steps, 32x32) before any label, on a real factory dataset, through the real
CLIs; then the train candidates are ranked, labelled from truth in that order, and the FC layers trained in the
same run.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner, Result

from pipeline.cli import app as data_app
from pipeline.curation.queues import read_candidate_scores, read_queue_ids
from pipeline.curation.ranking import import_queue_labels
from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import make_split
from pipeline.curation.split_frames import seeded_order
from pipeline.curation.split_info import load_split
from pipeline.labels.store import LabelStore
from schemas.layout import RunLayout
from tests.factories import FactoryDataset, make_dataset
from tests.training.gonet_fixtures import BUILDINGS, TEST_BUILDING, TINY
from training.checkpoint import load_backbone, load_checkpoint
from training.cli import app as train_app
from training.data import images_to_tensor
from training.features import anomaly_score, extract_features
from training.runtime import make_runtime

pytestmark = pytest.mark.slow


def _data(*args: object) -> Result:
    return CliRunner(env={"COLUMNS": "200"}).invoke(data_app, [str(a) for a in args])


def _rank(*args: object) -> Result:
    return CliRunner(env={"COLUMNS": "200"}).invoke(train_app, ["rank", *[str(a) for a in args]])


def _train(*args: object) -> Result:
    argv = [str(a) for a in args]
    for item in TINY:
        argv += ["--set", item]
    return CliRunner().invoke(train_app, argv)


@pytest.fixture(scope="module")
def _unsup(tmp_path_factory: pytest.TempPathFactory) -> tuple[FactoryDataset, Path]:
    """A dataset split and materialised before any label, and a run with only its GAN and Gen^-1."""
    root = tmp_path_factory.mktemp("rank")
    ds = make_dataset(root / "ds", buildings=BUILDINGS, frames_per_recording=72)
    make_split(ds.layout, [TEST_BUILDING], seed=0, positives=10, negatives=4)
    materialise_sets(ds.layout)
    run = root / "run"
    for stage in ("gan", "invgen"):
        res = _train(stage, "--dataset", ds.layout.root, "--out", run, "--profile", "cpu")
        assert res.exit_code == 0, res.output
    return ds, run


@pytest.fixture
def unsup(_unsup: tuple[FactoryDataset, Path], tmp_path: Path) -> tuple[FactoryDataset, Path]:
    """A private copy of the dataset and the run."""
    ds, run = _unsup
    shutil.copytree(ds.layout.root, tmp_path / "ds")
    shutil.copytree(run, tmp_path / "run")
    return FactoryDataset(type(ds.layout)(tmp_path / "ds"), ds.truth, ds.buildings), tmp_path / "run"


def _unlabelled_train(ds: FactoryDataset) -> set[str]:
    info = load_split(ds.layout)
    from pipeline.curation.split_frames import split_part, unflipped_frames

    part = split_part(unflipped_frames(ds.layout), info, "train")
    return {f for f, a in zip(part.column("frame_id").to_pylist(), part.column("auto_label").to_pylist(),
                              strict=True) if a == "unlabeled"}


def test_gan_before_labels_leaves_out_the_positives_the_set_takes(unsup: tuple[FactoryDataset, Path]) -> None:
    ds, run = unsup
    first = read_queue_ids(ds.layout, "train", "positives")[:10]
    gan = load_checkpoint(RunLayout(run).gan_checkpoint, "gan")
    assert sorted(gan.extra["threshold_ids"]) == sorted(first)  # kept out of the pool, for a_th later
    assert "20 images of the labeled set left out" in gan.extra["pool_note"]  # 10 frames and their flipped twins


def test_rank_order_anomaly_ranks_every_train_candidate_by_a(unsup: tuple[FactoryDataset, Path]) -> None:
    ds, run = unsup
    before = json.loads(ds.layout.split_json.read_text())
    test_queue = ds.layout.candidates("test").read_bytes()
    res = _rank("--dataset", ds.layout.root, "--order", "anomaly", "--model", run)
    assert res.exit_code == 0, res.output
    assert "train candidates ranked by anomaly" in res.stdout and "val and test keep their seeded random" in res.stdout
    queue = read_queue_ids(ds.layout, "train", "candidates")
    scores = read_candidate_scores(ds.layout, "train")
    assert set(queue) == _unlabelled_train(ds) and len(queue) == len(scores)
    values = [scores[f] for f in queue]
    assert values == sorted(values, reverse=True) and len(set(values)) > 1
    # the score is A = (1 - lam) R_s + lam D_s of the run's GAN and Gen^-1, computed here another way
    backbone = load_backbone(RunLayout(run))
    from pipeline.dataset.images import load_frame_image
    from pipeline.dataset.manifest import read_frames

    frames = read_frames(ds.layout, columns=["frame_id", "image_path"]).to_pydict()
    path = dict(zip(frames["frame_id"], frames["image_path"], strict=True))
    pick = [queue[0], queue[len(queue) // 2], queue[-1]]
    imgs = images_to_tensor([load_frame_image(ds.layout, path[f]) for f in pick], 32)
    feats = extract_features(backbone.module, imgs, make_runtime("cpu", "fp32"), keep="R")
    a = anomaly_score(feats.r_s, feats.d_s, backbone.module.feature_cfg.lam)
    assert np.allclose(a, [scores[f] for f in pick], rtol=2e-2, atol=1e-4)
    # the scorer's fingerprint in split.json; the split itself (fingerprint, val/test queues) untouched
    after = json.loads(ds.layout.split_json.read_text())
    rk = after["ranking"]
    digest = hashlib.sha256(RunLayout(run).gan_checkpoint.read_bytes() +
                            RunLayout(run).invgen_checkpoint.read_bytes()).hexdigest()
    assert (rk["split"], rk["order"], rk["variant"], rk["fingerprint"], rk["scored"]) == \
        ("train", "anomaly", "gan+invgen", digest, len(queue))
    assert after["fingerprint"] == before["fingerprint"]
    assert ds.layout.candidates("test").read_bytes() == test_queue
    assert read_candidate_scores(ds.layout, "test") == {}
    # a later `sets` keeps the ranking; `--order random` puts the seeded order back
    assert _data("sets", "--dataset", ds.layout.root).exit_code == 0
    assert read_queue_ids(ds.layout, "train", "candidates") == queue
    res = _data("sets", "--dataset", ds.layout.root, "--order", "random")
    assert res.exit_code == 0, res.output
    seeded = seeded_order(_unlabelled_train(ds), 0, "candidates")
    assert read_queue_ids(ds.layout, "train", "candidates") == seeded[:12]  # 3 x the NO GO target
    assert "ranking" not in json.loads(ds.layout.split_json.read_text())


def test_ranked_labelling_then_fc_in_the_same_run(unsup: tuple[FactoryDataset, Path], tmp_path: Path) -> None:
    ds, run = unsup
    assert _rank("--dataset", ds.layout.root, "--order", "anomaly", "--model", run).exit_code == 0
    truth = tmp_path / "truth.csv"
    truth.write_text("frame_id,label\n" + "".join(f"{f},{'go' if t else 'no_go'}\n" for f, t in ds.truth.items()))
    report = import_queue_labels(ds.layout, truth, annotator="sim", queue="train")
    queue = read_queue_ids(ds.layout, "train", "candidates")
    labelled = [e.frame_id for e in LabelStore(ds.layout.labels_db).events()]
    assert labelled == queue[: len(labelled)] and report.negatives == 4  # walked in ranked order to the target
    assert _data("sets", "--dataset", ds.layout.root).exit_code == 0
    res = _train("fc", "--dataset", ds.layout.root, "--out", run, "--profile", "cpu", "--set", "fc.subsets=RDF")
    assert res.exit_code == 0, res.output
    info = json.loads(RunLayout(run).config_json.read_text())
    assert "labels changed after the GAN and Gen^-1 were trained" in info["labels_changed"]
    # a second label change once a variant exists is refused, as before
    LabelStore(ds.layout.labels_db).add(queue[-1], "no_go", "sim")
    assert _data("sets", "--dataset", ds.layout.root).exit_code == 0
    res = _train("fc", "--dataset", ds.layout.root, "--out", run, "--profile", "cpu", "--set", "fc.subsets=RDF")
    assert res.exit_code == 1 and "holds a run trained on other sets" in res.output
    # once an FC layer exists, it ranks too: P(NO GO) = 1 - P(GO)
    res = _rank("--dataset", ds.layout.root, "--order", "model", "--model", run, "--variant", "fc-RDF")
    assert res.exit_code == 0, res.output
    scores = read_candidate_scores(ds.layout, "train")
    from training.inference import load_classifier

    clf = load_classifier(run, "fc-RDF", device="cpu")
    first = read_queue_ids(ds.layout, "train", "candidates")[0]
    from pipeline.dataset.images import load_frame_image
    from pipeline.dataset.manifest import read_frames

    frames = read_frames(ds.layout, columns=["frame_id", "image_path"]).to_pydict()
    img = load_frame_image(ds.layout, dict(zip(frames["frame_id"], frames["image_path"], strict=True))[first])
    with torch.inference_mode():
        p_go = float(clf.predict_go(img[None])[0])
    assert scores[first] == pytest.approx(1.0 - p_go, abs=1e-3)
    assert scores[first] == max(scores.values())
    assert json.loads(ds.layout.split_json.read_text())["ranking"]["variant"] == "fc-RDF"


def test_rank_order_refusals(unsup: tuple[FactoryDataset, Path], tmp_path: Path) -> None:
    ds, run = unsup
    res = _rank("--dataset", ds.layout.root, "--order", "anomaly")
    assert res.exit_code == 2 and "needs --model RUN_DIR" in res.output
    res = _rank("--dataset", ds.layout.root, "--order", "sideways")
    assert res.exit_code == 2 and "'sideways' is not one of 'random', 'anomaly', 'model'" in res.output
    empty = tmp_path / "empty-run"
    empty.mkdir()
    res = _rank("--dataset", ds.layout.root, "--order", "anomaly", "--model", empty)
    assert res.exit_code == 1 and "the anomaly ranking needs the run's GAN and Gen^-1" in res.output
    res = _rank("--dataset", ds.layout.root, "--order", "model", "--model", run)
    assert res.exit_code == 1 and "variant 'fc-RDF' not trained in this run" in res.output
    res = _data("sets", "--dataset", ds.layout.root, "--order", "anomaly", "--model", run)
    # the data layer runs no model: no --model option
    assert res.exit_code == 2
    res = _data("sets", "--dataset", ds.layout.root, "--order", "anomaly")
    assert res.exit_code == 2 and "gonogo-train rank --model RUN" in res.output
    assert "ranking" not in json.loads(ds.layout.split_json.read_text())
