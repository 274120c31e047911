"""Evaluation of a run's GONet variants on the test split (the paper's Table IV): the orchestration.

For each trained variant (``fc-*`` near-unsupervised, ``unsup-*`` unsupervised) this scores
``sets/test/labeled.parquet``, measures the variant's own pipeline (:func:`training.speed.measure_classifier`),
writes ``RUN_DIR/<variant>/metrics.json`` (:func:`training.metrics.write_metrics`) and the model card
(:mod:`training.card`), then the figures (:func:`training.figures.draw_run_figures`) and ``table4.md`` /
``table4.parquet`` (:func:`training.table4.write_table4`).

Also reported, per run: the mean residuals R_s, D_s and A of test GO vs NO GO frames, which show whether the
GAN itself learned the GO manifold (NO GO residuals clearly higher) or the FC layer carries everything.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from schemas.layout import RunLayout
from training.card import backbone_stages, gonet_summary, gonet_variant_stage, write_model_card
from training.checkpoint import Backbone, Checkpoint, build_module, load_backbone, load_checkpoint
from training.data import load_labeled
from training.errors import CheckpointError
from training.features import ExtractedFeatures, anomaly_score, extract_features
from training.figures import draw_run_figures
from training.inference import classifier_from_checkpoint
from training.loop import Log, default_log
from training.metrics import binary_metrics, features_label, metrics_row, write_metrics
from training.model import FCHead
from training.run import RunContext
from training.runtime import busy_warning, make_runtime
from training.speed import TIMING_METHOD, Throughput, measure_classifier
from training.table4 import write_table4


@dataclass(frozen=True)
class Residuals:
    """Mean residuals of test GO vs NO GO frames."""

    values: dict[str, float]

    def line(self) -> str:
        v = self.values
        return (f"mean R_s GO {v['mean_R_s_go']:.4f} vs NO GO {v['mean_R_s_no_go']:.4f}; "
                f"D_s {v['mean_D_s_go']:.4f} vs {v['mean_D_s_no_go']:.4f}; "
                f"A {v['mean_A_go']:.4f} vs {v['mean_A_no_go']:.4f}")


def residual_summary(feats: ExtractedFeatures, go: npt.NDArray[np.bool_], lam: float) -> Residuals:
    """Mean R_s, D_s and A (eq. 5) of the GO and of the NO GO frames."""
    a = anomaly_score(feats.r_s, feats.d_s, lam)
    out: dict[str, float] = {}
    for name, arr in (("R_s", feats.r_s), ("D_s", feats.d_s), ("A", a)):
        out[f"mean_{name}_go"] = float(arr[go].mean()) if go.any() else float("nan")
        out[f"mean_{name}_no_go"] = float(arr[~go].mean()) if (~go).any() else float("nan")
    return Residuals(out)


def evaluate_run(ctx: RunContext, *, variants: list[str] | None = None, log: Log = default_log,
                 figures: bool = True) -> list[dict[str, Any]]:
    """Evaluate every trained GONet variant of a run on the test split; writes metrics, cards, figures, table.

    Args:
        ctx: the opened run.
        variants: only these variants (default: every configured ``fc-*`` / ``unsup-*`` variant with a
            checkpoint).
        log: where status lines go.
        figures: also draw the figures.

    Returns:
        The metrics rows written.

    Raises:
        TrainingDataError: no test split labeled set.
        CheckpointError: a stage is missing.
    """
    cfg = ctx.config
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    backbone = load_backbone(ctx.run, cfg.features)
    rt.prepare(backbone.module)
    test = load_labeled(ctx.dataset, "test", cfg.model.image_size)
    go = test.go.numpy()
    log(f"evaluate: {len(test)} test frames ({test.n_go} GO, {test.n_no_go} NO GO) from "
        f"{', '.join(sorted(set(test.buildings)))}; {rt.description}")
    if (busy := busy_warning()) is not None:
        log(f"warning: {busy}")
    feats = extract_features(backbone.module, test.images, rt)
    res = residual_summary(feats, go, cfg.features.lam)
    log(f"evaluate: {res.line()}")
    stages = backbone_stages(backbone)
    configured = [f"fc-{s}" for s in cfg.fc.subsets] + [f"unsup-{s}" for s in cfg.eval.unsup_subsets]
    names = variants or [v for v in configured if ctx.run.checkpoint(v).exists()]
    if not names:
        raise CheckpointError(ctx.run.root, "no trained fc-* / unsup-* variant", "run `gonogo-train fc` first")
    rows: list[dict[str, Any]] = []
    fc_histories: dict[str, dict[str, list[float]]] = {}
    for variant in names:
        path = ctx.run.checkpoint(variant)
        ckpt = load_checkpoint(path)
        clf = classifier_from_checkpoint(variant, ckpt, backbone, rt, path)
        if cfg.eval.compile:
            clf.compile()
        speed = measure_classifier(clf, test.images, cfg.eval.speed_batch, cfg.eval.speed_seconds)
        common = {"hardware": rt.description, "timing_method": TIMING_METHOD, "profile": cfg.profile,
                  "image_size": cfg.model.image_size, **res.values}
        if ckpt.kind == "fc":
            row, extra_md = _fc_row(variant, ckpt, feats, go, speed, backbone, common)
            fc_histories[variant] = ckpt.history
        else:
            row, extra_md = _unsup_row(variant, ckpt, feats, go, speed, common)
        write_metrics(ctx.run, variant, row)
        write_model_card(ctx.run, variant, row, summary=gonet_summary(ckpt),
                         stages=stages + gonet_variant_stage(ckpt),
                         extra_metrics=extra_md + f"\n\nMean residuals on the test split: {res.line()}.")
        rows.append(row)
        log(f"evaluate: {variant}: accuracy {row['accuracy']:.3f}, F1 {row['f1']:.3f}, recall GO "
            f"{row['recall_go']:.3f} / NO GO {row['recall_no_go']:.3f}, AUROC {_f(row['auroc'])}, "
            f"{speed.hz_batch1:.0f} Hz (batch 1), {speed.hz_batched:.0f} Hz (batched), {speed.peak_mem_mb:.0f} MB")
    if figures:
        draw_run_figures(ctx.run, cfg, backbone, test, feats, rt, fc_histories, rows)
    write_table(ctx.run, log)
    return rows


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _fc_row(variant: str, ckpt: Checkpoint, feats: ExtractedFeatures, go: npt.NDArray[np.bool_],
            speed: Throughput, backbone: Backbone, common: dict[str, Any]) -> tuple[dict[str, Any], str]:
    head = build_module(ckpt, "head")
    assert isinstance(head, FCHead)
    with torch.no_grad():
        prob = torch.sigmoid(head({k: feats.feats[k] for k in head.subset})).double().numpy()
    pred = prob >= float(ckpt.extra.get("threshold", 0.5))
    notes = (f"{common['profile']} profile, {common['image_size']}px; GAN {backbone.gan.step} steps; "
             f"FC best epoch {ckpt.extra.get('best_epoch')}")
    row = metrics_row(variant, "near-unsupervised", features_label(head.subset), go, pred, prob, speed, notes,
                      threshold=float(ckpt.extra.get("threshold", 0.5)),
                      val_accuracy=float(ckpt.extra.get("val_accuracy", float("nan"))), **common)
    return row, ""


def _unsup_row(variant: str, ckpt: Checkpoint, feats: ExtractedFeatures, go: npt.NDArray[np.bool_],
               speed: Throughput, common: dict[str, Any]) -> tuple[dict[str, Any], str]:
    e = ckpt.extra
    subset, lam, th = str(e["subset"]), float(e["lam"]), float(e["threshold"])
    a = anomaly_score(feats.r_s, feats.d_s, lam, subset)
    paper_th = float(e.get("paper_threshold", 0.17))
    pm = binary_metrics(go, a < paper_th)
    pct = float(e.get("percentile", 0))
    notes = (f"{common['profile']} profile, {common['image_size']}px; a_th {th:.4f} = {pct:g}th pct of A "
             f"on {e.get('n_positives')} train positives kept out of the GAN pool (no negatives); at the paper's "
             f"{paper_th}: "
             f"accuracy {pm.accuracy:.3f}")
    row = metrics_row(variant, "unsupervised", features_label(subset), go, a < th, -a, speed, notes,
                      threshold=th, percentile=e.get("percentile"), paper_threshold=paper_th,
                      paper_threshold_metrics=pm.to_dict(), **common)
    extra = (f"At the paper's fixed threshold a_th = {paper_th}: accuracy {pm.accuracy:.4f}, recall GO "
             f"{pm.recall_go:.4f}, recall NO GO {pm.recall_no_go:.4f}, F1 {pm.f1:.4f}. The AUROC is that of -A.")
    return row, extra


def write_table(run: RunLayout, log: Log = default_log) -> Path:
    """Collect every variant's metrics.json into ``table4.md`` / ``table4.parquet``."""
    report = write_table4(run)
    log(f"evaluate: wrote {report.markdown}")
    return report.markdown
