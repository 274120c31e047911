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

The evaluated splits and a variant's scores on them live in :mod:`training.eval_sets`, Table IV's rows in
:mod:`training.eval_rows`, the own-view twins' scoring in :mod:`training.own_eval`; this module runs them in order.
Also reported, per run: the mean residuals R_s, D_s and A of test GO vs NO GO frames (:func:`residual_summary`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from schemas.layout import RunLayout
from training.calibration import RunCalibration
from training.card import backbone_stages, gonet_summary, gonet_variant_stage, write_model_card
from training.chance import card_alert, chance_block, chance_section
from training.checkpoint import load_backbone, load_checkpoint
from training.cut_run import backbone_cuts, cut_alert, fc_cut, smoke_alert
from training.errors import CheckpointError
from training.eval_rows import fc_row, fmt, unsup_row
from training.eval_sets import (
    Scores,
    apply_threshold_rule,
    calibrate_eval_sets,
    calibration_block,
    chance_flags,
    load_eval_sets,
    part_scores,
    residual_summary,
    run_reconstruction_check,
    score_set,
    scored_split,
    split_block,
)
from training.figures import draw_run_figures
from training.inference import classifier_from_checkpoint, is_calibrated
from training.loop import Log, default_log
from training.metrics import write_metrics
from training.own_eval import own_part_scores, own_predictions, own_row, own_twin
from training.own_maps import base_variant, is_own, own_maps, own_variant
from training.per_building import (
    building_encounters,
    building_figures,
    calibration_features,
    encounters_line,
    evaluated_frames,
    views_block,
    views_line,
)
from training.predictions import auto_positive_ids, predictions_table, write_predictions
from training.run import RunContext
from training.runtime import busy_warning, make_runtime
from training.table4 import write_table4
from training.threshold_rule import RuleChoice
from training.throughput import TIMING_METHOD, measure_classifier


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
    frames = evaluated_frames(ctx.dataset)
    views = views_block(frames, {k: es.data.frame_ids for k, es in sets.items()})
    encounters = {k: building_encounters(frames, es.data.frame_ids, es.data.buildings, es.go)
                  for k, es in sets.items()}
    log(f"evaluate: {encounters_line(encounters)}")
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
            row, extra_md = fc_row(variant, ckpt, test.go, scores["test"], speed, backbone, common)
            fc_histories[variant] = ckpt.history
        elif is_own(variant):
            t = scores["test"]
            row, extra_md = own_row(variant, ckpt, test.go, test.buildings, t.pred, t.score, t.thresholds, speed,
                                    common, own)
        else:
            row, extra_md = unsup_row(variant, ckpt, test, scores["test"], speed, common)
            if rule is not None:
                row.update(threshold=rule.threshold, percentile_threshold=float(ckpt.extra["threshold"]),
                           threshold_rule=rule.to_dict())
                row["notes"] = f"{row['notes']}; a_th used {rule.threshold:.4f} ({rule.rule}: {rule.why})"
                extra_md += (f"\n\nThe primary figure of an unsupervised variant is the AUROC of -A (test "
                             f"{fmt(row['auroc'])}); the accuracy is at a_th = {rule.threshold:.4f}, {rule.why}.")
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
                          else part_scores(ckpt, calibrated, cal_feats, rule))
        row["per_building"] = {b: e for k, es in sets.items() for b, e in building_figures(
            k, es.data.buildings, es.go, scores[k].pred, scores[k].score, pct_cuts, encounters[k]).items()}
        for flag in flags:
            log(flag.line())
        write_metrics(ctx.run, variant, row)
        write_predictions(ctx.run, variant, predictions_table(
            [scored_split(es, scores[k]) for k, es in sets.items()], positive_ids, cal_feats, part))
        alerts = [a for a in (smoke_alert(cfg.profile), cut_alert(row["cut_run"]), card_alert(flags)) if a]
        write_model_card(ctx.run, variant, row, summary=gonet_summary(ckpt),
                         stages=stages + gonet_variant_stage(ckpt),
                         extra_metrics=extra_md + f"\n\nMean residuals on the test split: {res.line()}."
                         + chance_section(row["chance"]) + f"\n\n{views_line(views)}."
                         + f"\n\n{encounters_line(encounters)}.",
                         alerts=alerts)
        rows.append(row)
        val_line = ""
        if "val" in row:
            v = row["val"]
            val_line = (f"; val accuracy {v['accuracy']:.3f}, recall GO {v['recall_go']:.3f} / NO GO "
                        f"{v['recall_no_go']:.3f}, AUROC {fmt(v['auroc'])}")
        log(f"evaluate: {variant}{' (calibrated)' if calibrated else ''}: accuracy {row['accuracy']:.3f}, F1 "
            f"{row['f1']:.3f}, recall GO {row['recall_go']:.3f} / NO GO {row['recall_no_go']:.3f}, AUROC "
            f"{fmt(row['auroc'])}{val_line}, {speed.hz_batch1:.0f} Hz (batch 1), {speed.hz_batched:.0f} Hz (batched), "
            f"{speed.peak_mem_mb:.0f} MB")
    if figures:
        rdf = ckpts.get("fc-RDF")
        figure_cal = None
        if rdf is not None and cal is not None and is_calibrated(rdf):
            figure_cal = (test.buildings[0], cal.stats(test.buildings[0]).standardiser())
        draw_run_figures(ctx.run, cfg, backbone, test.data, test.feats, rt, fc_histories, rows, figure_cal)
    write_table(ctx.run, log)
    return rows


def write_table(run: RunLayout, log: Log = default_log) -> Path:
    """Collect every variant's metrics.json into ``table4.md`` / ``table4.parquet``."""
    report = write_table4(run)
    log(f"evaluate: wrote {report.markdown}")
    return report.markdown
