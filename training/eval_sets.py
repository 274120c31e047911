"""The evaluated splits of a run and a GONet variant's scores on them (used by :mod:`training.evaluate`).

* :class:`EvalSet`: one split's labeled set (test, and val where the split has validation buildings) with its
  features, raw and standardised per building for a calibrated variant (:func:`calibrate_eval_sets`);
* :class:`Scores`: a variant's calls, its score (higher means GO) and its cut(s) on one split
  (:func:`score_set`; an uncalibrated unsupervised variant's cut by the a_th rule, :func:`apply_threshold_rule`);
* the blocks of ``metrics.json`` a split or a calibration gives (:func:`split_block`, :func:`calibration_block`),
  the chance check over the evaluated buildings (:func:`chance_flags`), and each building's calibration-part
  scores with the label-free cuts from them (:func:`part_scores`);
* the mean residuals of test GO vs NO GO frames (:func:`residual_summary`), which show whether the GAN itself
  learned the GO manifold (NO GO residuals clearly higher) or the FC layer carries everything.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from pipeline.curation.split import load_split
from training.calibration import (
    KINDS,
    STATISTICS,
    RunCalibration,
    load_calibration,
    part_stats,
    save_calibration,
    standardise,
)
from training.chance import ChanceFlag, check_split
from training.checkpoint import Backbone, Checkpoint, build_module
from training.data import LabeledSet, labeled_frame_ids, load_labeled
from training.errors import CheckpointError, TrainingDataError
from training.features import ExtractedFeatures, anomaly_score, extract_features
from training.inference import unsup_threshold, variant_calibration
from training.loop import Log, default_log
from training.metrics import auroc, binary_metrics
from training.model import FCHead
from training.per_building import (
    CalibrationFeatures,
    calibration_logits,
    percentile_cuts,
    unsup_cuts,
    unsup_part_scores,
)
from training.predictions import ScoredSplit
from training.reconstruction import MIN_POSITIVES, ReconstructionCheck, check_reconstruction
from training.run import RunContext
from training.runtime import Runtime
from training.threshold_rule import RuleChoice, choose_rule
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


def part_scores(ckpt: Checkpoint, calibrated: bool, cal_feats: dict[str, CalibrationFeatures],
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


def scored_split(es: EvalSet, scores: Scores) -> ScoredSplit:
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
