"""The evaluated splits and a variant's scores on them (training/eval_sets.py), read against what `evaluate` wrote."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import torch

from schemas.layout import RunLayout
from training.checkpoint import load_backbone, load_checkpoint
from training.eval_rows import unsup_row
from training.eval_sets import (
    apply_threshold_rule,
    load_eval_sets,
    residual_summary,
    score_set,
    split_block,
)
from training.features import ExtractedFeatures, anomaly_score
from training.metrics import auroc, binary_metrics
from training.predictions import read_predictions
from training.run import reopen_run
from training.runtime import make_runtime
from training.throughput import Throughput


def _test_rows(run: Path, variant: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    table = read_predictions(RunLayout(run), variant)
    assert table is not None
    test = table.filter(pc.equal(table.column("split"), "test"))
    return ([str(f) for f in test.column("frame_id").to_pylist()], np.asarray(test.column("score").to_pylist()),
            np.asarray(test.column("pred").to_pylist(), bool))


def test_scores_reproduce_what_evaluate_wrote(tiny_run: Path) -> None:
    ctx = reopen_run(tiny_run)
    rt = make_runtime("cpu", "fp32", 1)
    backbone = load_backbone(ctx.run, ctx.config.features)
    sets = load_eval_sets(ctx, backbone, rt)
    test = sets["test"]
    assert set(sets) == {"test"}  # the tiny split has no validation buildings
    order = {f: i for i, f in enumerate(test.data.frame_ids)}
    for variant in ("fc-RDF", "unsup-RD"):
        ckpt = load_checkpoint(ctx.run.checkpoint(variant))
        scores = {"test": score_set(ckpt, test, None)}
        if ckpt.kind == "unsup":
            scores, rule = apply_threshold_rule(ckpt, scores, sets, ctx.config.eval.unsup_threshold)
            a = anomaly_score(test.feats.r_s, test.feats.d_s, float(ckpt.extra["lam"]), str(ckpt.extra["subset"]))
            np.testing.assert_allclose(scores["test"].score, -a)
            assert np.array_equal(scores["test"].pred, a < rule.threshold)
        sc = scores["test"]
        ids, written_score, written_pred = _test_rows(tiny_run, variant)
        idx = [order[f] for f in ids]
        mine = sc.logit if sc.logit is not None else sc.score
        np.testing.assert_allclose(mine[idx], written_score, rtol=1e-4, atol=1e-4)
        assert np.array_equal(sc.pred[idx], written_pred)
        metrics = json.loads(ctx.run.metrics(variant).read_text())
        assert binary_metrics(test.go, sc.pred).accuracy == metrics["accuracy"]
        block = split_block(test, sc)
        assert block["accuracy"] == metrics["accuracy"] and block["buildings"] == test.buildings
        assert block["auroc"] == auroc(test.go, sc.score)


def test_unsup_row_reports_the_paper_cut_beside_ours(tiny_run: Path) -> None:
    ctx = reopen_run(tiny_run)
    rt = make_runtime("cpu", "fp32", 1)
    backbone = load_backbone(ctx.run, ctx.config.features)
    test = load_eval_sets(ctx, backbone, rt)["test"]
    ckpt = load_checkpoint(ctx.run.checkpoint("unsup-R"))
    sc = score_set(ckpt, test, None)
    speed = Throughput(hz_batch1=1.0, hz_batched=2.0, peak_mem_mb=3.0)
    row, extra = unsup_row("unsup-R", ckpt, test, sc, speed, {"profile": "cpu", "image_size": 32})
    a = anomaly_score(test.feats.r_s, test.feats.d_s, float(ckpt.extra["lam"]), "R")
    paper = binary_metrics(test.go, a < 0.17)
    assert row["paper_threshold_metrics"]["accuracy"] == paper.accuracy
    assert row["threshold"] == float(ckpt.extra["threshold"])
    assert "paper's fixed threshold a_th = 0.17" in extra


def test_residual_summary_means_each_class() -> None:
    r = np.array([0.1, 0.2, 0.5, 0.7])
    d = np.array([1.0, 2.0, 3.0, 5.0])
    go = np.array([True, True, False, False])
    feats = ExtractedFeatures(feats={"R": torch.zeros(4, 1, 1, 1)}, r_s=r, d_s=d)
    res = residual_summary(feats, go, 0.1).values
    assert res["mean_R_s_go"] == np.mean(r[:2]) and res["mean_R_s_no_go"] == np.mean(r[2:])
    assert res["mean_D_s_no_go"] == 4.0
    np.testing.assert_allclose(res["mean_A_go"], np.mean(0.9 * r[:2] + 0.1 * d[:2]))
    only_go = residual_summary(feats, np.ones(4, bool), 0.1).values
    assert np.isnan(only_go["mean_R_s_no_go"])
