"""`load_classifier(...).predict_go`: the API the costmap uses."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import build_module, load_backbone, load_checkpoint, save_checkpoint
from training.data import load_labeled
from training.errors import CheckpointError
from training.features import ExtractedFeatures
from training.inference import classifier_from_checkpoint, load_classifier, load_ensemble
from training.metrics import binary_metrics
from training.model import Discriminator
from training.own_maps import own_maps, own_scores
from training.runtime import make_runtime


def test_predict_go_matches_the_evaluation(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    clf = load_classifier(tiny_run, "fc-RDF", device="cpu")
    test = load_labeled(gonet_dataset.layout, "test", clf.image_size)
    images = test.images.permute(0, 2, 3, 1).numpy()
    p = clf.predict_go(images, batch_size=5)
    assert p.shape == (len(test),) and p.dtype == np.float64
    assert ((p >= 0) & (p <= 1)).all()
    metrics = json.loads(RunLayout(tiny_run).metrics("fc-RDF").read_text())
    m = binary_metrics(test.go.numpy(), p >= 0.5)
    # the pipeline (bf16 where supported) and the feature path of the evaluation agree
    assert abs(m.accuracy - metrics["accuracy"]) <= 2 / len(test)


def _bottom_weights(rows: int, fraction: float, weight: float) -> torch.Tensor:
    """Eq. 7-8 written out: ``weight`` on the bottom ``fraction`` of the rows (at least one), 1 elsewhere."""
    w = torch.ones(rows)
    w[rows - max(1, round(fraction * rows)):] = weight
    return w.view(1, 1, rows, 1)


def test_pipeline_matches_an_independent_computation_from_the_model_parts(
        tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    gan, inv = load_checkpoint(run.gan_checkpoint, "gan"), load_checkpoint(run.invgen_checkpoint, "invgen")
    gen, dis, invgen = (build_module(gan, "generator"), build_module(gan, "discriminator"),
                        build_module(inv, "invgen"))
    assert isinstance(dis, Discriminator)
    feat = gan.train_config.features
    test = load_labeled(gonet_dataset.layout, "test", 32)
    x = (test.images.float() - 128.0) / 128.0  # the reference code's input scaling
    with torch.no_grad():
        x_rec = gen(invgen(x))
        f_x, f_rec = dis.features(x), dis.features(x_rec)
    w_img = _bottom_weights(32, feat.saliency_fraction, feat.saliency_weight)
    w_feat = _bottom_weights(f_x.shape[2], feat.saliency_fraction, feat.saliency_weight)
    maps = {"R": (x - x_rec).abs() * w_img, "D": (f_x - f_rec).abs() * w_feat, "F": f_x}
    # fc-RDF: one linear map per feature to a scalar, a linear map of the three to the logit (Fig. 5)
    state = load_checkpoint(run.checkpoint("fc-RDF"), "fc").modules["head"]
    scalars = torch.cat([maps[k].flatten(1) @ state[f"maps.{k}.weight"].T + state[f"maps.{k}.bias"] for k in "RDF"],
                        dim=1)
    expected = torch.sigmoid(scalars @ state["combine.weight"].T + state["combine.bias"]).squeeze(1)
    images = test.images.permute(0, 2, 3, 1).numpy()
    got = load_classifier(tiny_run, "fc-RDF", device="cpu", precision="fp32").predict_go(images, batch_size=7)
    np.testing.assert_allclose(got, expected.double().numpy(), atol=1e-5)
    # unsup-RD: A = (1 - lambda) R_s + lambda D_s with R_s, D_s the weighted means (eq. 5, 7-8)
    r_s = maps["R"].flatten(1).sum(1) / (w_img.sum() * 3 * 32)
    d_s = maps["D"].flatten(1).sum(1) / (w_feat.sum() * f_x.shape[1] * f_x.shape[3])
    e = load_checkpoint(run.checkpoint("unsup-RD"), "unsup").extra
    a = (1 - e["lam"]) * r_s + e["lam"] * d_s
    expected_unsup = torch.sigmoid((e["threshold"] - a) / e["scale"])
    got_unsup = load_classifier(tiny_run, "unsup-RD", device="cpu", precision="fp32").predict_go(images)
    np.testing.assert_allclose(got_unsup, expected_unsup.double().numpy(), atol=1e-5)


def test_an_own_view_twin_scores_each_pixel_against_the_building_s_mean_residual(
        tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    with pytest.raises(CheckpointError, match="load its model `unsup-R`"):  # no model of its own to load
        load_classifier(tiny_run, "unsup-R-own")
    gan, inv = load_checkpoint(run.gan_checkpoint, "gan"), load_checkpoint(run.invgen_checkpoint, "invgen")
    gen, invgen = build_module(gan, "generator"), build_module(inv, "invgen")
    feat = gan.train_config.features
    test = load_labeled(gonet_dataset.layout, "test", 32)
    x = (test.images.float() - 128.0) / 128.0
    with torch.no_grad():
        r = (x - gen(invgen(x))).abs()  # the residual map, unweighted
    views, rest = r[:10], r[10:]  # the first frames stand in for the building's own GO views
    mean = views.mean(0, keepdim=True)
    w = _bottom_weights(32, feat.saliency_fraction, feat.saliency_weight)
    floor = 1e-3 * float((mean * w).mean())
    ratio = (rest * w) / (mean * w + floor)  # the weights cancel in the ratio except where the floor acts
    expected = (ratio * w).flatten(1).sum(1) / (w.sum() * 3 * 32)
    maps = own_maps("b", ExtractedFeatures(feats={"R": views * w}, r_s=np.zeros(10), d_s=np.zeros(10)),
                    np.ones(10, bool))
    got = own_scores(ExtractedFeatures(feats={"R": rest * w}, r_s=np.zeros(len(rest)), d_s=np.zeros(len(rest))),
                     maps, "R", 0.0, w.flatten(), w.flatten())
    np.testing.assert_allclose(got, expected.double().numpy(), rtol=1e-4)
    # the classifier of the twin (what evaluation times) gives GO iff A_own < the building's own a_th
    ckpt = load_checkpoint(run.checkpoint("unsup-R"))
    ckpt.extra = {**ckpt.extra, "maps": "own"}
    a_th = float(np.median(got))
    clf = classifier_from_checkpoint("unsup-R-own", ckpt, load_backbone(run, feat), make_runtime("cpu", "fp32"),
                                     run.checkpoint("unsup-R"), None, (maps, a_th))
    p = clf.predict_go(test.images[10:].permute(0, 2, 3, 1).numpy())
    assert ((p > 0.5) == (got < a_th)).mean() >= 0.95


def test_unsup_score_is_half_at_the_threshold(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    clf = load_classifier(tiny_run, "unsup-RD", device="cpu")
    ckpt = load_checkpoint(RunLayout(tiny_run).checkpoint("unsup-RD"))
    test = load_labeled(gonet_dataset.layout, "test", clf.image_size)
    p = clf.predict_go(test.images.permute(0, 2, 3, 1).numpy())
    metrics = json.loads(RunLayout(tiny_run).metrics("unsup-RD").read_text())
    assert metrics["threshold"] == pytest.approx(ckpt.extra["threshold"])
    # GO iff A < a_th iff score > 0.5
    m = binary_metrics(test.go.numpy(), p > 0.5)
    assert abs(m.accuracy - metrics["accuracy"]) <= 2 / len(test)


def test_load_classifier_errors(run_copy: Path) -> None:
    with pytest.raises(CheckpointError, match="not trained in this run"):
        load_classifier(run_copy, "fc-XYZ")
    # a variant trained against another GAN is refused, not silently paired with new weights
    run = RunLayout(run_copy)
    ckpt = load_checkpoint(run.checkpoint("fc-RDF"))
    ckpt.extra["gan_token"] = "0" * 16
    save_checkpoint(run.checkpoint("fc-RDF"), ckpt)
    with pytest.raises(CheckpointError, match="another GAN"):
        load_classifier(run_copy, "fc-RDF")


@pytest.mark.parametrize("variant, gen_calls, dis_calls", [
    ("fc-F", 0, 1), ("fc-R", 1, 0), ("fc-D", 1, 2), ("fc-RF", 1, 1), ("fc-RDF", 1, 2),
    ("unsup-R", 1, 0), ("unsup-D", 1, 2), ("unsup-RD", 1, 2),
])
def test_each_variant_runs_only_the_networks_its_features_need(
        tiny_run: Path, variant: str, gen_calls: int, dis_calls: int) -> None:
    run = RunLayout(tiny_run)
    backbone = load_backbone(run)
    calls = {"invgen": 0, "generator": 0, "discriminator": 0}

    def counter(name: str) -> Callable[..., None]:
        def hook(*_: object) -> None:
            calls[name] += 1
        return hook

    bb = backbone.module
    bb.invgen.register_forward_hook(counter("invgen"))
    bb.generator.register_forward_hook(counter("generator"))
    bb.discriminator.conv.register_forward_hook(counter("discriminator"))  # f(.) of every Dis pass
    path = run.checkpoint(variant)
    clf = classifier_from_checkpoint(variant, load_checkpoint(path), backbone, make_runtime("cpu", "fp32"), path)
    clf.predict_go(np.zeros((3, 32, 32, 3), np.uint8))  # one batch
    assert calls == {"invgen": gen_calls, "generator": gen_calls, "discriminator": dis_calls}
    # the networks it reports (for its memory figure) are the ones it ran
    ran = {bb.invgen: calls["invgen"], bb.generator: calls["generator"], bb.discriminator: calls["discriminator"]}
    assert {m for m, n in ran.items() if n} == {m for m in clf.modules if m in ran}


def test_a_seed_ensemble_scores_the_mean_logit_of_its_runs(tiny_run: Path, run_copy: Path) -> None:
    path = RunLayout(run_copy).checkpoint("fc-RDF")  # a second model: the same head with its logits doubled
    ckpt = load_checkpoint(path)
    ckpt.modules["head"] = {k: 2 * v if torch.is_floating_point(v) else v for k, v in ckpt.modules["head"].items()}
    save_checkpoint(path, ckpt)
    images = np.random.default_rng(5).integers(0, 256, (9, 40, 40, 3), dtype=np.uint8)
    p1 = load_classifier(tiny_run, "fc-RDF", device="cpu", precision="fp32").predict_go(images)
    p2 = load_classifier(run_copy, "fc-RDF", device="cpu", precision="fp32").predict_go(images)
    ens = load_ensemble([tiny_run, run_copy], "fc-RDF", device="cpu", precision="fp32")
    assert ens.variant == "ens-fc-RDF"
    l1, l2 = np.log(p1 / (1 - p1)), np.log(p2 / (1 - p2))
    want = 1 / (1 + np.exp(-(l1 + l2) / 2))
    np.testing.assert_allclose(ens.predict_go(images), want, rtol=1e-4, atol=1e-6)
    with pytest.raises(CheckpointError, match="two or more runs"):
        load_ensemble([tiny_run])
    with pytest.raises(CheckpointError, match="given twice"):
        load_ensemble([tiny_run, run_copy, tiny_run])
    with pytest.raises(CheckpointError, match="only uncalibrated fc"):
        load_ensemble([tiny_run, run_copy], "unsup-RD")
