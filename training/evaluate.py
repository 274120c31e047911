"""Evaluation of a run's GONet variants on the test split (the paper's Table IV) and the val split: the orchestration.

For each trained variant (``fc-*`` near-unsupervised, ``unsup-*`` unsupervised) this scores
``sets/test/labeled.parquet`` and, when the split has validation buildings, ``sets/val/labeled.parquet`` (the
``val`` block of ``metrics.json``: settings are chosen on it, never on the test score); a variant trained with
a ``calibration`` is scored on each building's standardised features, every validation and test building
calibrated from its calibration part alone (:mod:`training.calibration`). It measures the variant's own pipeline
(:func:`training.throughput.measure_classifier`), writes ``RUN_DIR/<variant>/metrics.json``
(:func:`training.metrics.write_metrics`) and the model card (:mod:`training.card`), then the figures
(:func:`training.figures.draw_run_figures`) and ``table4.md`` / ``table4.parquet``
(:func:`training.table4.write_table4`).

Also reported, per run: the mean residuals R_s, D_s and A of test GO vs NO GO frames, which show whether the
GAN itself learned the GO manifold (NO GO residuals clearly higher) or the FC layer carries everything.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from pipeline.curation.split import load_split
from schemas.layout import RunLayout
from training.calibration import (
    KINDS,
    STATISTICS,
    RunCalibration,
    load_calibration,
    part_stats,
    save_calibration,
    standardise,
)
from training.card import backbone_stages, gonet_summary, gonet_variant_stage, write_model_card
from training.chance import ChanceFlag, card_alert, chance_block, chance_section, check_split
from training.checkpoint import Backbone, Checkpoint, build_module, load_backbone, load_checkpoint
from training.cut_run import backbone_cuts, cut_alert, fc_cut, smoke_alert
from training.data import LabeledSet, labeled_frame_ids, load_labeled
from training.errors import CheckpointError, TrainingDataError
from training.features import ExtractedFeatures, anomaly_score, extract_features
from training.figures import draw_run_figures
from training.inference import classifier_from_checkpoint, is_calibrated, unsup_threshold, variant_calibration
from training.loop import Log, default_log
from training.metrics import auroc, binary_metrics, features_label, metrics_row, write_metrics
from training.model import FCHead
from training.own_eval import own_part_scores, own_predictions, own_row, own_twin
from training.own_maps import base_variant, is_own, own_maps, own_variant
from training.per_building import (
    CalibrationFeatures,
    building_figures,
    calibration_features,
    calibration_logits,
    percentile_cuts,
    unsup_cuts,
    unsup_part_scores,
    views_block,
    views_line,
)
from training.predictions import ScoredSplit, auto_positive_ids, predictions_table, write_predictions
from training.reconstruction import MIN_POSITIVES, ReconstructionCheck, check_reconstruction
from training.run import RunContext
from training.runtime import Runtime, busy_warning, make_runtime
from training.table4 import write_table4
from training.threshold_rule import RuleChoice, choose_rule
from training.throughput import TIMING_METHOD, Throughput, measure_classifier
from training.train_fc import unseen_positives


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


@dataclass(frozen=True)
class EvalSet:
    """One evaluated split's labeled set and its features (raw, and standardised per building when calibrated)."""

    split: str
    data: LabeledSet
    feats: ExtractedFeatures
    calibrated: ExtractedFeatures | None = None

    @property
    def go(self) -> npt.NDArray[np.bool_]:
        return self.data.go.numpy()

    @property
    def buildings(self) -> list[str]:
        return sorted(set(self.data.buildings))


@dataclass(frozen=True)
class Scores:
    """A variant's predictions on one split: GO or not, a score where higher means GO, and the cut(s) used."""

    pred: npt.NDArray[np.bool_]
    score: npt.NDArray[np.float64]
    thresholds: dict[str, float]  # building (or "all") -> the cut
    logit: npt.NDArray[np.float64] | None = None  # an FC variant's logit (score is its sigmoid); None for unsup


def load_eval_sets(ctx: RunContext, backbone: Backbone, rt: Runtime, log: Log = default_log) -> dict[str, EvalSet]:
    """The test split's labeled set and, when the split has validation buildings and their set is labelled, the val
    split's, with features.

    Raises:
        TrainingDataError: no test labeled set.
    """
    cfg = ctx.config
    out = {}
    splits = ["test"]
    if load_split(ctx.dataset).val_buildings:
        if labeled_frame_ids(ctx.dataset, "val"):
            splits.append("val")
        else:
            log("evaluate: warning: the split has validation buildings but no labelled val set, so no setting can be "
                "chosen on them; run `gonogo-data labels import --queue val` (or the app) and `gonogo-data sets`")
    for split in splits:
        data = load_labeled(ctx.dataset, split, cfg.model.image_size)
        log(f"evaluate: {len(data)} {split} frames ({data.n_go} GO, {data.n_no_go} NO GO) from "
            f"{', '.join(sorted(set(data.buildings)))}")
        out[split] = EvalSet(split, data, extract_features(backbone.module, data.images, rt))
    return out


def run_reconstruction_check(ctx: RunContext, backbone: Backbone, rt: Runtime,
                         log: Log = default_log) -> ReconstructionCheck | None:
    """The backbone's reconstruction check (:mod:`training.reconstruction`) on the train positives kept out of the
    GAN and Gen^-1 pool, logged (as a WARNING when X' is no better than the mean image); None, with a note, where
    the run records no such positives."""
    train = load_labeled(ctx.dataset, "train", ctx.config.model.image_size)
    try:
        pos = unseen_positives(ctx.run, backbone, train)
    except (CheckpointError, TrainingDataError) as exc:
        log(f"evaluate: no reconstruction check ({exc})")
        return None
    if int(pos.sum()) < MIN_POSITIVES:
        log(f"evaluate: no reconstruction check (only {int(pos.sum())} train positive kept out of the pool; it "
            f"needs {MIN_POSITIVES})")
        return None
    images = train.images[torch.as_tensor(np.flatnonzero(pos))]
    check = check_reconstruction(images, extract_features(backbone.module, images, rt, keep="").r_s,
                                 ctx.config.features)
    log(f"{'WARNING: ' if check.poor else 'evaluate: '}{check.line()}")
    return check


def calibrate_eval_sets(ctx: RunContext, backbone: Backbone, rt: Runtime, sets: dict[str, EvalSet],
                        log: Log = default_log) -> tuple[RunCalibration, dict[str, EvalSet]]:
    """Calibrate every validation and test building from its calibration part alone (recomputed each time, written
    to the run's calibration), and standardise each set's features with its buildings' statistics.

    Raises:
        CheckpointError: the run has no calibration (train `fc` with a ``calibration`` first).
        SplitError, CalibrationError: a building cannot be calibrated.
    """
    cal = load_calibration(ctx.run, backbone)
    fresh = [part_stats(ctx.dataset, backbone, rt, b, ctx.config.model.image_size, cal.mode)
             for b in sorted({b for es in sets.values() for b in es.buildings})]
    for st in fresh:
        log(f"evaluate: calibration of {st.describe()} from {st.source}; median R_s {np.median(st.r_s):.4f}")
    cal = cal.with_stats(fresh)
    save_calibration(ctx.run, cal, ctx.config)
    return cal, {k: replace(es, calibrated=standardise(es.feats, es.data.buildings, cal)) for k, es in sets.items()}


def evaluate_run(ctx: RunContext, *, variants: list[str] | None = None, log: Log = default_log,
                 figures: bool = True) -> list[dict[str, Any]]:
    """Evaluate every trained GONet variant of a run on the test split, and on the val split when the split has
    one; writes metrics (test at the top level, validation in a ``val`` block), cards, figures, table.

    Args:
        ctx: the opened run.
        variants: only these variants (default: every configured ``fc-*`` / ``unsup-*`` variant with a
            checkpoint).
        log: where status lines go.
        figures: also draw the figures.

    Returns:
        The metrics rows written.

    Raises:
        TrainingDataError: no test split labeled set (or no val one where the split has validation buildings).
        CheckpointError: a stage is missing.
        CalibrationError: a calibrated variant's building cannot be calibrated.
    """
    cfg = ctx.config
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    backbone = load_backbone(ctx.run, cfg.features)
    rt.prepare(backbone.module)
    log(f"evaluate: {rt.description}")
    if (busy := busy_warning()) is not None:
        log(f"warning: {busy}")
    sets = load_eval_sets(ctx, backbone, rt, log)
    test = sets["test"]
    res = residual_summary(test.feats, test.go, cfg.features.lam)
    log(f"evaluate: {res.line()}")
    recon = run_reconstruction_check(ctx, backbone, rt, log)
    views = views_block(ctx.dataset, {k: es.data.frame_ids for k, es in sets.items()})
    log(f"evaluate: {views_line(views)}")
    cal_feats, cut_notes = calibration_features(ctx.dataset, backbone, rt,
                                                sorted({b for es in sets.values() for b in es.buildings}),
                                                cfg.model.image_size)
    for note in cut_notes:
        log(f"evaluate: {note}")
    own = {b: own_maps(b, f.part, f.positive) for b, f in cal_feats.items()}
    positive_ids = auto_positive_ids(ctx.dataset)
    if cfg.eval.reconstructors:
        from training.baselines.recon_buildings import Part
        from training.baselines.reconstructor_rows import baseline_residuals, run_reconstructors

        parts = {b: Part(f.images, f.positive) for b, f in cal_feats.items() if f.images is not None}
        recon_rows = run_reconstructors(ctx.run, ctx.dataset, cfg, backbone, test.data,
                                        sets["val"].data if "val" in sets else None, log, parts)
        if recon is not None and recon_rows:
            recon = recon.with_baselines(baseline_residuals(recon_rows))
            log(f"evaluate: {recon.line()}")
    stages = backbone_stages(backbone)
    cuts = backbone_cuts(backbone)
    configured = [f"fc-{s}" for s in cfg.fc.subsets] + [f"unsup-{s}" for s in cfg.eval.unsup_subsets]
    names = variants or [v for v in configured if ctx.run.checkpoint(v).exists()]
    if not names:
        raise CheckpointError(ctx.run.root, "no trained fc-* / unsup-* variant", "run `gonogo-train fc` first")
    ckpts = {v: load_checkpoint(ctx.run.checkpoint(base_variant(v))) for v in names}
    if variants is None:  # each uncalibrated unsupervised variant is scored against the buildings' own GO views too
        ckpts |= {own_variant(v): c for v, c in ckpts.items() if c.kind == "unsup" and not is_calibrated(c)}
    ckpts = {v: own_twin(c) if is_own(v) else c for v, c in ckpts.items()}
    evaluated = sorted({b for es in sets.values() for b in es.buildings})
    for v in [v for v in ckpts if is_own(v)]:
        if (missing := [b for b in evaluated if b not in own]) or is_calibrated(ckpts[v]):
            why = (f"{', '.join(missing)} without calibration auto-positives to read its own GO views from"
                   if missing else "its base variant is calibrated per building")
            log(f"evaluate: {v}: not scored ({why})")
            del ckpts[v]
    cal: RunCalibration | None = None
    if any(is_calibrated(c) for c in ckpts.values()):
        cal, sets = calibrate_eval_sets(ctx, backbone, rt, sets, log)
        test = sets["test"]
    rows: list[dict[str, Any]] = []
    fc_histories: dict[str, dict[str, list[float]]] = {}
    for variant, ckpt in ckpts.items():
        path = ctx.run.checkpoint(base_variant(variant))
        calibrated = is_calibrated(ckpt)
        if calibrated and ckpt.kind == "fc" and cal is not None and ckpt.extra.get("calibration_token") != cal.token:
            raise CheckpointError(path, "fitted on other calibration statistics than the run's current ones",
                                  "re-run `gonogo-train fc` (then `evaluate`) on this run")
        speed_stats = cal.stats(test.buildings[0]) if calibrated and cal is not None else None
        own_th: dict[str, float] = {}
        if is_own(variant):
            own_part, own_th, own_cuts = own_part_scores(ckpt, cal_feats, own, backbone.module)
        b0 = test.buildings[0]
        clf = classifier_from_checkpoint(variant, ckpt, backbone, rt, path, speed_stats,
                                         (own[b0], own_th[b0]) if is_own(variant) else None)
        if cfg.eval.compile:
            clf.compile()
        speed = measure_classifier(clf, test.data.images, cfg.eval.speed_batch, cfg.eval.speed_seconds)
        common = {"hardware": rt.description, "timing_method": TIMING_METHOD, "profile": cfg.profile,
                  "image_size": cfg.model.image_size, **res.values}
        rule: RuleChoice | None = None
        if is_own(variant):
            scores = {k: Scores(*own_predictions(ckpt, es.data.buildings, es.feats, own, own_th, backbone.module))
                      for k, es in sets.items()}
        else:
            scores = {k: score_set(ckpt, es, cal if calibrated else None) for k, es in sets.items()}
        if ckpt.kind == "unsup" and not calibrated and not is_own(variant):
            scores, rule = apply_threshold_rule(ckpt, scores, sets, cfg.eval.unsup_threshold)
        if ckpt.kind == "fc":
            row, extra_md = _fc_row(variant, ckpt, test.go, scores["test"], speed, backbone, common)
            fc_histories[variant] = ckpt.history
        elif is_own(variant):
            t = scores["test"]
            row, extra_md = own_row(variant, ckpt, test.go, test.buildings, t.pred, t.score, t.thresholds, speed,
                                    common, own)
        else:
            row, extra_md = _unsup_row(variant, ckpt, test, scores["test"], speed, common)
            if rule is not None:
                row.update(threshold=rule.threshold, percentile_threshold=float(ckpt.extra["threshold"]),
                           threshold_rule=rule.to_dict())
                row["notes"] = f"{row['notes']}; a_th used {rule.threshold:.4f} ({rule.rule}: {rule.why})"
                extra_md += (f"\n\nThe primary figure of an unsupervised variant is the AUROC of -A (test "
                             f"{_f(row['auroc'])}); the accuracy is at a_th = {rule.threshold:.4f}, {rule.why}.")
        row["calibration"] = calibration_block(ckpt, cal if calibrated else None, sets)
        if recon is not None:
            row["reconstruction"] = recon.to_dict()
            if set(str(ckpt.extra.get("subset"))) & {"R", "D"}:
                bold = "**" if recon.poor else ""
                extra_md += f"\n\n{bold}The backbone's {recon.line()}.{bold}"
        if "val" in sets:
            row["val"] = split_block(sets["val"], scores["val"])
        flags = chance_flags(variant, ckpt, sets, scores)
        row["chance"] = chance_block(flags, {k: es.buildings for k, es in sets.items()})
        row["cut_run"] = [*cuts, *([c] if (c := fc_cut(ckpt)) else [])]
        row["distinct_views"] = views
        part, pct_cuts = ((own_part, own_cuts) if is_own(variant)
                          else _part_scores(ckpt, calibrated, cal_feats, rule))
        row["per_building"] = {b: e for k, es in sets.items() for b, e in building_figures(
            k, es.data.buildings, es.go, scores[k].pred, scores[k].score, pct_cuts).items()}
        for flag in flags:
            log(flag.line())
        write_metrics(ctx.run, variant, row)
        write_predictions(ctx.run, variant, predictions_table(
            [_scored(es, scores[k]) for k, es in sets.items()], positive_ids, cal_feats, part))
        alerts = [a for a in (smoke_alert(cfg.profile), cut_alert(row["cut_run"]), card_alert(flags)) if a]
        write_model_card(ctx.run, variant, row, summary=gonet_summary(ckpt),
                         stages=stages + gonet_variant_stage(ckpt),
                         extra_metrics=extra_md + f"\n\nMean residuals on the test split: {res.line()}."
                         + chance_section(row["chance"]) + f"\n\n{views_line(views)}.", alerts=alerts)
        rows.append(row)
        val_line = ""
        if "val" in row:
            v = row["val"]
            val_line = (f"; val accuracy {v['accuracy']:.3f}, recall GO {v['recall_go']:.3f} / NO GO "
                        f"{v['recall_no_go']:.3f}, AUROC {_f(v['auroc'])}")
        log(f"evaluate: {variant}{' (calibrated)' if calibrated else ''}: accuracy {row['accuracy']:.3f}, F1 "
            f"{row['f1']:.3f}, recall GO {row['recall_go']:.3f} / NO GO {row['recall_no_go']:.3f}, AUROC "
            f"{_f(row['auroc'])}{val_line}, {speed.hz_batch1:.0f} Hz (batch 1), {speed.hz_batched:.0f} Hz (batched), "
            f"{speed.peak_mem_mb:.0f} MB")
    if figures:
        rdf = ckpts.get("fc-RDF")
        figure_cal = None
        if rdf is not None and cal is not None and is_calibrated(rdf):
            figure_cal = (test.buildings[0], cal.stats(test.buildings[0]).standardiser())
        draw_run_figures(ctx.run, cfg, backbone, test.data, test.feats, rt, fc_histories, rows, figure_cal)
    write_table(ctx.run, log)
    return rows


def _part_scores(ckpt: Checkpoint, calibrated: bool, cal_feats: dict[str, CalibrationFeatures],
                 rule: RuleChoice | None) -> tuple[dict[str, npt.NDArray[np.float64]] | None,
                                                  dict[str, dict[str, float]] | None]:
    """An uncalibrated variant's scores over each building's calibration part (an FC variant's logits, an
    unsupervised variant's -A) and its label-free cuts from them; (None, None) for a calibrated variant."""
    if calibrated:
        return None, None
    if ckpt.kind == "fc":
        logits = calibration_logits(ckpt, cal_feats)
        return logits, percentile_cuts(ckpt, cal_feats, logits)
    assert rule is not None  # an uncalibrated unsupervised variant always has its a_th rule applied
    scores = unsup_part_scores(ckpt, cal_feats)
    return scores, unsup_cuts(rule.threshold, cal_feats, scores)


def chance_flags(variant: str, ckpt: Checkpoint, sets: dict[str, EvalSet],
                 scores: dict[str, Scores]) -> list[ChanceFlag]:
    """The chance check (:mod:`training.chance`) of a variant on every validation and test building, with the FC
    layer's hold-out AUROC for the inversion rule."""
    hold = ckpt.extra.get("holdout_auroc")
    hold_f = float(hold) if isinstance(hold, int | float) else None
    out: list[ChanceFlag] = []
    for split in ("val", "test"):
        if split in sets:
            es, sc = sets[split], scores[split]
            out += check_split(variant, split, es.data.buildings, es.go, sc.pred, sc.score, hold_f)
    return out


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _scored(es: EvalSet, scores: Scores) -> ScoredSplit:
    """A split's rows of the variant's predictions: the FC layer's logits, or the unsupervised score (-A)."""
    score = scores.logit if scores.logit is not None else scores.score
    return ScoredSplit(es.split, es.data.frame_ids, es.data.buildings, es.go, score, scores.pred)


def score_set(ckpt: Checkpoint, es: EvalSet, cal: RunCalibration | None) -> Scores:
    """A GONet variant's predictions on one split: the FC layer's probability (on the standardised features when
    ``cal`` is given), or -A against a_th (per building, with that building's own a_th, when ``cal`` is given)."""
    if ckpt.kind == "fc":
        head = build_module(ckpt, "head")
        assert isinstance(head, FCHead)
        feats = es.calibrated if cal is not None else es.feats
        if feats is None:
            raise ValueError(f"{es.split}: calibrated features missing")
        with torch.no_grad():
            logit = head({k: feats.feats[k] for k in head.subset})
        prob = torch.sigmoid(logit).double().numpy()
        th = float(ckpt.extra.get("threshold", 0.5))
        return Scores(prob >= th, prob, {"all": th}, logit.double().numpy())
    e = ckpt.extra
    a = anomaly_score(es.feats.r_s, es.feats.d_s, float(e["lam"]), str(e["subset"]))
    if cal is None:
        th = float(e["threshold"])
        return Scores(a < th, -a, {"all": th})
    names = np.asarray(es.data.buildings, dtype=object)
    th_row, scale_row = np.empty_like(a), np.empty_like(a)
    thresholds = {}
    for b in es.buildings:
        th_b, scale_b = unsup_threshold(ckpt, cal.stats(b))
        mask = names == b
        th_row[mask], scale_row[mask] = th_b, scale_b
        thresholds[b] = th_b
    return Scores(a < th_row, (th_row - a) / scale_row, thresholds)


def apply_threshold_rule(ckpt: Checkpoint, scores: dict[str, Scores], sets: dict[str, EvalSet],
                         configured: str) -> tuple[dict[str, Scores], RuleChoice]:
    """An uncalibrated unsupervised variant's cut by the configured a_th rule (:mod:`training.threshold_rule`):
    ours (the checkpoint's percentile a_th), the paper's fixed a_th, or the better of the two on the val split."""
    e = ckpt.extra
    val = scores.get("val")
    rule = choose_rule(configured, float(e["threshold"]), float(e.get("paper_threshold", 0.17)),
                       float(e.get("percentile", 95.0)), -val.score if val is not None else None,
                       sets["val"].go if val is not None else None)
    out = {k: Scores(-s.score < rule.threshold, s.score, {"all": rule.threshold}) for k, s in scores.items()}
    return out, rule


def split_block(es: EvalSet, scores: Scores) -> dict[str, Any]:
    """A split's metrics for ``metrics.json`` (the ``val`` block): the rates, AUROC, counts, buildings, cuts."""
    m = binary_metrics(es.go, scores.pred)
    return {"split": es.split, "buildings": es.buildings, **m.to_dict(), "auroc": auroc(es.go, scores.score),
            "thresholds": scores.thresholds, "split_fingerprint": es.data.split_fingerprint,
            "labels_fingerprint": es.data.labels_fingerprint}


def calibration_block(ckpt: Checkpoint, cal: RunCalibration | None, sets: dict[str, EvalSet]) -> dict[str, Any]:
    """What ``metrics.json`` says of a variant's calibration: the mode, the kind, and each building's statistics."""
    mode = variant_calibration(ckpt)
    out: dict[str, Any] = {"mode": mode}
    if ckpt.extra.get("calibration_note"):
        out["note"] = ckpt.extra["calibration_note"]
    if cal is None:
        return out
    kind = KINDS[mode] if ckpt.kind == "fc" else "cut"
    evaluated = sorted({b for es in sets.values() for b in es.buildings})
    out.update({"kind": kind, "statistic": STATISTICS[mode], "token": cal.token,
                "buildings": {b: cal.stats(b).summary() for b in [*cal.train_buildings(), *evaluated]}})
    return out


def _fc_row(variant: str, ckpt: Checkpoint, go: npt.NDArray[np.bool_], scores: Scores, speed: Throughput,
            backbone: Backbone, common: dict[str, Any]) -> tuple[dict[str, Any], str]:
    calibrated = is_calibrated(ckpt)
    notes = (f"{common['profile']} profile, {common['image_size']}px; GAN {backbone.gan.step} steps; "
             f"FC best epoch {ckpt.extra.get('best_epoch')}"
             f"{'; features calibrated per building' if calibrated else ''}")
    row = metrics_row(variant, "near-unsupervised", features_label(str(ckpt.extra["subset"])), go, scores.pred,
                      scores.score, speed, notes, threshold=float(ckpt.extra.get("threshold", 0.5)),
                      val_accuracy=float(ckpt.extra.get("val_accuracy", float("nan"))), **common)
    return row, ""


def _unsup_row(variant: str, ckpt: Checkpoint, test: EvalSet, scores: Scores, speed: Throughput,
               common: dict[str, Any]) -> tuple[dict[str, Any], str]:
    e = ckpt.extra
    subset, lam, th = str(e["subset"]), float(e["lam"]), float(e["threshold"])
    go = test.go
    a = anomaly_score(test.feats.r_s, test.feats.d_s, lam, subset)
    paper_th = float(e.get("paper_threshold", 0.17))
    pm = binary_metrics(go, a < paper_th)
    pct = float(e.get("percentile", 0))
    calibrated = is_calibrated(ckpt)
    per_building = ", ".join(f"{b} {t:.4f}" for b, t in scores.thresholds.items())
    cut = (f"a_th per building = {pct:g}th pct of A on its calibration auto-positives ({per_building}); train a_th "
           f"{th:.4f}" if calibrated else f"a_th {th:.4f} = {pct:g}th pct of A")
    notes = (f"{common['profile']} profile, {common['image_size']}px; {cut} "
             f"on {e.get('n_positives')} train positives kept out of the GAN pool (no negatives); at the paper's "
             f"{paper_th}: "
             f"accuracy {pm.accuracy:.3f}")
    row = metrics_row(variant, "unsupervised", features_label(subset), go, scores.pred, scores.score, speed, notes,
                      threshold=th, percentile=e.get("percentile"), paper_threshold=paper_th,
                      paper_threshold_metrics=pm.to_dict(), building_thresholds=scores.thresholds, **common)
    extra = (f"At the paper's fixed threshold a_th = {paper_th}: accuracy {pm.accuracy:.4f}, recall GO "
             f"{pm.recall_go:.4f}, recall NO GO {pm.recall_no_go:.4f}, F1 {pm.f1:.4f}. The AUROC is that of -A"
             f"{' less the building a_th, in units of its spread' if calibrated else ''}.")
    if calibrated:
        extra += (f" Calibrated per building (a cut): A is compared with each test building's own a_th "
                  f"({per_building}), the percentile of A on the auto-positives of its calibration part.")
    return row, extra


def write_table(run: RunLayout, log: Log = default_log) -> Path:
    """Collect every variant's metrics.json into ``table4.md`` / ``table4.parquet``."""
    report = write_table4(run)
    log(f"evaluate: wrote {report.markdown}")
    return report.markdown
