"""Evaluation on the test split (the paper's Table IV), figures and model cards.

For each trained GONet variant of a run (``fc-*`` near-unsupervised, ``unsup-*`` unsupervised) this scores
``sets/test/labeled.parquet``, writes ``RUN_DIR/<variant>/metrics.json`` (the TABLE4 columns except
``paper_accuracy``, plus extras: threshold, residual means, hardware, timing method) and a model card, then the
figures, then ``table4.md`` / ``table4.parquet`` through ``training.table4.write_table4`` when present.

Also reported, per run: the mean residuals R_s, D_s and A of test GO vs NO GO frames, which show whether the
GAN itself learned the GO manifold (NO GO residuals clearly higher) or the FC layer carries everything.

Speed (:func:`measure_throughput`, re-exported from :mod:`training.speed`) is measured on the whole
feed-forward pipeline through :meth:`GoNoGoClassifier.predict_go`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from schemas.io import atomic_write_json
from schemas.layout import RunLayout
from training.card import write_model_card
from training.checkpoint import Backbone, Checkpoint, build_module, load_backbone, load_checkpoint
from training.config import TrainConfig
from training.data import LabeledSet, load_labeled
from training.errors import CheckpointError
from training.features import ExtractedFeatures, GONetClassifier, anomaly_score, extract_features, reconstruct
from training.figures import (
    anomaly_histogram,
    gradient_saliency,
    reconstruction_grid,
    saliency_figure,
    sample_grid,
    training_curves,
    weight_image_figure,
)
from training.inference import GoNoGoClassifier, classifier_from_checkpoint
from training.loop import Log, default_log
from training.metrics import auroc, binary_metrics
from training.model import FCHead, feature_shapes
from training.run import RunContext
from training.runtime import Runtime, busy_warning, make_runtime
from training.speed import TIMING_METHOD, Throughput, measure_throughput

__all__ = ["TIMING_METHOD", "Throughput", "evaluate_run", "measure_classifier", "measure_throughput",
           "metrics_row", "write_metrics"]

TABLE4_KEYS = ("variant", "method", "features", "accuracy", "precision", "recall", "f1", "recall_go",
               "recall_no_go", "auroc", "hz_batch1", "hz_batched", "peak_mem_mb", "n_test", "notes")


def features_label(subset: str) -> str:
    """``RDF`` -> ``R+D+F``."""
    return "+".join(subset)


def metrics_row(variant: str, method: str, features: str, y_true_go: npt.ArrayLike, y_pred_go: npt.ArrayLike,
                score_go: npt.ArrayLike | None, speed: Throughput | None, notes: str = "",
                **extra: Any) -> dict[str, Any]:
    """A metrics.json dict: the TABLE4 columns (except paper_accuracy) followed by ``extra``.

    ``score_go`` is any score where higher means GO (for the AUROC); None leaves ``auroc`` null.
    """
    m = binary_metrics(y_true_go, y_pred_go)
    row: dict[str, Any] = {
        "variant": variant, "method": method, "features": features, "accuracy": m.accuracy,
        "precision": m.precision, "recall": m.recall, "f1": m.f1, "recall_go": m.recall_go,
        "recall_no_go": m.recall_no_go, "auroc": auroc(y_true_go, score_go) if score_go is not None else None,
        "hz_batch1": speed.hz_batch1 if speed else None, "hz_batched": speed.hz_batched if speed else None,
        "peak_mem_mb": speed.peak_mem_mb if speed else None, "n_test": m.n, "notes": notes or None,
    }
    row.update({"n_go": m.n_go, "n_no_go": m.n_no_go})
    row.update(extra)
    return row


def write_metrics(run: RunLayout, variant: str, row: dict[str, Any]) -> Path:
    """Write ``RUN_DIR/<variant>/metrics.json`` atomically."""
    path = run.metrics(variant)
    atomic_write_json(path, row)
    return path


def measure_classifier(clf: GoNoGoClassifier, test: LabeledSet, cfg: TrainConfig) -> Throughput:
    """Hz at batch 1 / batched and peak memory of a classifier's whole pipeline on test images."""
    images = test.images[: max(cfg.eval.speed_batch, 1)].permute(0, 2, 3, 1).contiguous().numpy()
    bs = cfg.eval.speed_batch

    def fn(batch: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
        return clf.predict_go(batch, batch_size=bs)

    return measure_throughput(fn, images, batch_size=bs, seconds=cfg.eval.speed_seconds,
                              device=clf.runtime.device, param_bytes=clf.param_bytes)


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
    a = anomaly_score(feats.r_s, feats.d_s, lam)
    out: dict[str, float] = {}
    for name, arr in (("R_s", feats.r_s), ("D_s", feats.d_s), ("A", a)):
        out[f"mean_{name}_go"] = float(arr[go].mean()) if go.any() else float("nan")
        out[f"mean_{name}_no_go"] = float(arr[~go].mean()) if (~go).any() else float("nan")
    return Residuals(out)


def _stage_lines(backbone: Backbone) -> str:
    g, i = backbone.gan, backbone.invgen
    note = f"; {g.extra['pool_note']}" if g.extra.get("pool_note") else ""
    return (f"- DCGAN: {g.step} steps of batch {g.extra.get('batch_size')} on {g.extra.get('pool_size')} pool "
            f"images{note}, {g.elapsed_s:.0f} s ({g.extra.get('runtime', '')})\n"
            f"- Gen^-1: {i.step} steps, {i.elapsed_s:.0f} s, lambda {i.train_config.invgen.lam}")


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
    stages = _stage_lines(backbone)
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
        speed = measure_classifier(clf, test, cfg)
        common = {"hardware": rt.description, "timing_method": TIMING_METHOD, "profile": cfg.profile,
                  "image_size": cfg.model.image_size, **res.values}
        if ckpt.kind == "fc":
            row, extra_md = _fc_row(variant, ckpt, feats, go, speed, backbone, common)
            fc_histories[variant] = ckpt.history
        else:
            row, extra_md = _unsup_row(variant, ckpt, feats, go, speed, common)
        write_metrics(ctx.run, variant, row)
        summary = _summary(ckpt)
        write_model_card(ctx.run, variant, row, summary=summary, stages=stages + _variant_stage(ckpt),
                         extra_metrics=extra_md + f"\n\nMean residuals on the test split: {res.line()}.")
        rows.append(row)
        log(f"evaluate: {variant}: accuracy {row['accuracy']:.3f}, F1 {row['f1']:.3f}, recall GO "
            f"{row['recall_go']:.3f} / NO GO {row['recall_no_go']:.3f}, AUROC {_f(row['auroc'])}, "
            f"{speed.hz_batch1:.0f} Hz (batch 1), {speed.hz_batched:.0f} Hz (batched), {speed.peak_mem_mb:.0f} MB")
    if figures:
        draw_figures(ctx, backbone, test, feats, rt, fc_histories, rows)
    write_table(ctx.run, log)
    return rows


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _summary(ckpt: Checkpoint) -> str:
    subset = str(ckpt.extra.get("subset"))
    if ckpt.kind == "fc":
        return (f"Near-unsupervised GONet (Fig. 5): linear maps of {', '.join(subset)} to scalars, a linear map of "
                "those to a logit, sigmoid. The GAN and Gen^-1 saw positives only; the FC layer was trained on the "
                "train split's labeled set (positives and hand NO GO frames).")
    return (f"Unsupervised GONet: anomaly score A from {'+'.join(subset)} (eq. 5), GO when A < a_th (eq. 6); "
            f"a_th chosen without negatives as the {float(ckpt.extra.get('percentile', 0)):g}th percentile of A on "
            "training positives. `predict_go` returns sigmoid((a_th - A) / scale).")


def _variant_stage(ckpt: Checkpoint) -> str:
    e = ckpt.extra
    if ckpt.kind == "fc":
        return (f"\n- FC layer: best epoch {e.get('best_epoch')} of {ckpt.step}, hold-out loss "
                f"{float(e.get('val_loss', float('nan'))):.4f}, hold-out accuracy "
                f"{float(e.get('val_accuracy', float('nan'))):.3f} ({e.get('n_fit')} fit / {e.get('n_val')} "
                "hold-out frames)")
    return (f"\n- a_th = {float(e['threshold']):.4f} ({float(e.get('percentile', 0)):g}th percentile of A on "
            f"{e.get('n_positives')} training positives), lambda {e.get('lam')}")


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
             f"on {e.get('n_positives')} train positives (no negatives); at the paper's {paper_th}: "
             f"accuracy {pm.accuracy:.3f}")
    row = metrics_row(variant, "unsupervised", features_label(subset), go, a < th, -a, speed, notes,
                      threshold=th, percentile=e.get("percentile"), paper_threshold=paper_th,
                      paper_threshold_metrics=pm.to_dict(), **common)
    extra = (f"At the paper's fixed threshold a_th = {paper_th}: accuracy {pm.accuracy:.4f}, recall GO "
             f"{pm.recall_go:.4f}, recall NO GO {pm.recall_no_go:.4f}, F1 {pm.f1:.4f}. The AUROC is that of -A.")
    return row, extra


def draw_figures(ctx: RunContext, backbone: Backbone, test: LabeledSet, feats: ExtractedFeatures, rt: Runtime,
                 fc_histories: dict[str, dict[str, list[float]]], rows: list[dict[str, Any]]) -> list[Path]:
    """Write the run's figures (see :mod:`training.figures`)."""
    run, cfg = ctx.run, ctx.config
    out: list[Path] = []
    out.append(training_curves(run.figure("training_curves"), backbone.gan.history, backbone.invgen.history,
                               fc_histories))
    go = test.go.numpy()
    n = cfg.eval.n_grid
    for label, mask in (("go", go), ("no_go", ~go)):
        idx = np.flatnonzero(mask)[:n]
        if idx.size:
            sel = test.images[torch.as_tensor(idx)]
            rec = reconstruct(backbone.module, sel, rt)
            out.append(reconstruction_grid(run.figure(f"reconstruction_{label}"), sel, rec, feats.r_s[idx].tolist(),
                                           f"test {'GO' if label == 'go' else 'NO GO'}: X (top) and X' (bottom)"))
    a = anomaly_score(feats.r_s, feats.d_s, cfg.features.lam)
    ths = {r["variant"]: float(r["threshold"]) for r in rows if r["variant"] == "unsup-RD"}
    ths["paper 0.17"] = cfg.eval.paper_threshold
    out.append(anomaly_histogram(run.figure("anomaly_score"), a[go], a[~go], ths))
    with torch.no_grad():
        z = torch.randn(16, cfg.model.nz, generator=torch.Generator().manual_seed(cfg.seed)).to(rt.device)
        with rt.autocast():
            samples = backbone.module.generator(z).float().cpu()
    out.append(sample_grid(run.figure("gan_samples"), samples))
    rdf = run.checkpoint("fc-RDF")
    if rdf.exists():
        head = build_module(load_checkpoint(rdf, "fc"), "head")
        assert isinstance(head, FCHead)
        model = GONetClassifier(backbone.module, head).to(rt.device).float()
        go_imgs = test.images[torch.as_tensor(np.flatnonzero(go)[:64])]
        if go_imgs.shape[0]:
            sal = gradient_saliency(model, go_imgs, rt.device)
            mean_img = go_imgs.float().mean(0).permute(1, 2, 0).round().to(torch.uint8).numpy()
            out.append(saliency_figure(run.figure("saliency_go"), sal, mean_img))
        shapes = feature_shapes(cfg.model)
        out.append(weight_image_figure(run.figure("fc_weights_R"), head.weight_image("R", shapes["R"]),
                                       "fc-RDF: weights of the linear map of R (Fig. 9b)"))
    return out


def write_table(run: RunLayout, log: Log = default_log) -> Path | None:
    """Collect every variant's metrics.json into table4.md/.parquet via ``training.table4`` (when present)."""
    try:
        table4 = importlib.import_module("training.table4")
    except ImportError:
        log("evaluate: training.table4 is not available; table4.md not written")
        return None
    writer: Callable[[RunLayout], Any] | None = getattr(table4, "write_table4", None)
    if writer is None:
        log("evaluate: training.table4 has no write_table4; table4.md not written")
        return None
    result = writer(run)
    log(f"evaluate: wrote {run.table4_md}")
    return result if isinstance(result, Path) else run.table4_md


def check_consistency(clf: GoNoGoClassifier, test: LabeledSet, expected: npt.NDArray[np.float64],
                      atol: float = 0.05) -> float:
    """Largest difference between the classifier's pipeline and precomputed probabilities (for tests)."""
    got = clf.predict_go(test.images.permute(0, 2, 3, 1).numpy())
    diff = float(np.abs(got - expected).max()) if got.size else 0.0
    if diff > atol:
        raise CheckpointError(clf.variant, f"pipeline and feature path disagree by {diff:.3f}", "report this bug")
    return diff

