"""Table IV rows of the trivial reconstructors (:mod:`training.baselines.reconstructors`), written by evaluation.

Each reconstructor is fitted on the GAN's own training images (the GAN pool as the run selected it), its a_th
comes from the same train positives kept out of that pool as GONet's, by the same rule
(:mod:`training.threshold_rule`), and it is scored on the test split (and the val split where there is one) with
the same saliency-weighted R_s. PCA's k is chosen on the val split's AUROC (k = 10 and a note without one).
Writes ``RUN_DIR/recon-<name>/metrics.json``; Table IV reads them as any other variant. Given each evaluated
building's calibration part, each row also gets its figures per building and a twin ``recon-<name>-own`` read
against the building's own GO views (:mod:`training.baselines.recon_buildings`), as GONet's unsupervised rows do.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from schemas.layout import RunLayout
from training.baselines.recon_buildings import Part, building_rows, scored
from training.baselines.reconstructors import PCA, PCA_KS, MeanImage, NearestFrame, Reconstructor, choose_k
from training.checkpoint import Backbone
from training.config import TrainConfig
from training.data import LabeledSet, gan_training_pool, load_labeled
from training.errors import CheckpointError, TrainingDataError
from training.metrics import auroc, binary_metrics, metrics_row, percentile_threshold, write_metrics
from training.threshold_rule import choose_rule

METHOD = "trivial reconstructor"
DEFAULT_K = 10  # PCA's k where no validation set can choose it
FEATURES = {"recon-mean": "R_s, X' = mean GO image", "recon-pca": "R_s, X' = PCA-k of the GO images",
            "recon-nn": "R_s, X' = nearest train GO frame"}


@dataclass(frozen=True)
class ReconstructorResult:
    """One reconstructor's row and its mean R_s on the unseen train positives (for the reconstruction check)."""

    variant: str
    r_s_positives: float
    row: dict[str, Any]


def _block(split: str, data: LabeledSet, r_s: npt.NDArray[np.float64], th: float) -> dict[str, Any]:
    go = data.go.numpy()
    return {"split": split, "buildings": sorted(set(data.buildings)),
            **binary_metrics(go, r_s < th).to_dict(), "auroc": auroc(go, -r_s), "thresholds": {"all": th}}


def evaluate_reconstructors(run: RunLayout, cfg: TrainConfig, pool_u8: Tensor, positives_u8: Tensor,
                            test: LabeledSet, val: LabeledSet | None,
                            log: Callable[[str], None] = print,
                            parts: Mapping[str, Part] | None = None) -> list[ReconstructorResult]:
    """Fit, threshold and score the three reconstructors; writes their metrics.json.

    Args:
        pool_u8: the GAN's training images (uint8 N x 3 x S x S), what the reconstructors model.
        positives_u8: the train positives kept out of the pool (a_th's images).
        test, val: the labeled sets scored (val also chooses PCA's k and, with rule ``val``, the a_th rule).
        parts: each evaluated building's calibration part (per-building figures and the own-view twins).

    Raises:
        ValueError: fewer than 2 pool images or no positive.
    """
    if pool_u8.shape[0] < 2 or positives_u8.shape[0] < 1:
        raise ValueError(f"need 2 pool images and a positive, got {pool_u8.shape[0]} and {positives_u8.shape[0]}")
    fc = cfg.features
    with torch.no_grad():
        pca_full = PCA(max(PCA_KS))
        pca_full.fit_basis(pool_u8, max(PCA_KS))
        if val is not None and len(val):
            k_choice = choose_k(pca_full, val.images, val.go.numpy(), fc)
            k, k_note = k_choice.k, k_choice.line()
        else:
            k = min(DEFAULT_K, pca_full.n_components)
            k_note = f"k = {k}: no validation set to choose it on (not chosen)"
        pca10 = pca_full.with_k(min(DEFAULT_K, pca_full.n_components))
        r_pca10 = float(pca10.residuals(positives_u8, fc).mean())
        models: list[tuple[str, Reconstructor, str]] = [
            ("recon-mean", MeanImage().fit(pool_u8), "the per-pixel mean of the GAN pool"),
            ("recon-pca", pca_full.with_k(k), f"PCA of the GAN pool, {k_note}"),
            ("recon-nn", NearestFrame().fit(pool_u8), "the nearest GAN pool image (Euclidean pixel distance)"),
        ]
    out = []
    pct, paper = cfg.eval.unsup_percentile, cfg.eval.paper_threshold
    for variant, model, what in models:
        r_pos = model.residuals(positives_u8, fc)
        r_test = model.residuals(test.images, fc)
        r_val = model.residuals(val.images, fc) if val is not None and len(val) else None
        rule = choose_rule(cfg.eval.unsup_threshold, percentile_threshold(r_pos, pct), paper, pct,
                           r_val, val.go.numpy() if val is not None and r_val is not None else None)
        go = test.go.numpy()
        notes = (f"{what}; fitted on {pool_u8.shape[0]} pool images; a_th {rule.threshold:.4f} ({rule.why}); "
                 f"R_s {float(r_pos.mean()):.4f} on {positives_u8.shape[0]} unseen train positives")
        row = metrics_row(variant, METHOD, FEATURES[variant], go, r_test < rule.threshold, -r_test, None, notes,
                          threshold=rule.threshold, threshold_rule=rule.to_dict(), percentile=pct,
                          paper_threshold=paper, profile=cfg.profile, image_size=cfg.model.image_size,
                          r_s_positives=float(r_pos.mean()), n_positives=int(positives_u8.shape[0]),
                          **({"pca_k": k, "pca_k_note": k_note, "r_s_positives_pca10": r_pca10}
                             if variant == "recon-pca" else {}))
        if r_val is not None and val is not None:
            row["val"] = _block("val", val, r_val, rule.threshold)
        if parts:
            _per_building(run, cfg, variant, model, row, test, val, parts, rule.threshold, log)
        write_metrics(run, variant, row)
        out.append(ReconstructorResult(variant, float(r_pos.mean()), row))
        val_line = (f"; val AUROC {row['val']['auroc']:.3f}, accuracy {row['val']['accuracy']:.3f}"
                    if "val" in row and row["val"]["auroc"] is not None else "")
        auc = "n/a" if row["auroc"] is None else f"{row['auroc']:.3f}"
        log(f"evaluate: {variant}: AUROC {auc}, accuracy {row['accuracy']:.3f} at a_th {rule.threshold:.4f} "
            f"({rule.rule}){val_line}")
    return out


def _per_building(run: RunLayout, cfg: TrainConfig, variant: str, model: Reconstructor, row: dict[str, Any],
                  test: LabeledSet, val: LabeledSet | None, parts: Mapping[str, Part], a_th: float,
                  log: Callable[[str], None]) -> None:
    """Add a row's per-building block and write its own-view twin (nothing, with a line, where an evaluated
    building has no calibration part)."""
    fc, pct = cfg.features, cfg.eval.unsup_percentile
    splits = [scored("test", test.buildings, test.go.numpy(), test.images, model, fc)]
    if val is not None and len(val):
        splits.append(scored("val", val.buildings, val.go.numpy(), val.images, model, fc))
    br = building_rows(model, fc, splits, parts, a_th, pct)
    if br is None:
        log(f"evaluate: {variant}: no per-building figures (an evaluated building has no calibration part)")
        return
    row["per_building"] = br.per_building
    twin = f"{variant}-own"
    th = ", ".join(f"{b} {t:.4f}" for b, t in br.twin_thresholds.items())
    notes = (f"{FEATURES[variant]}, each pixel's residual over the building's mean residual on its calibration "
             f"auto-positives; a_th per building = {pct:g}th pct of that score on them ({th})")
    trow = metrics_row(twin, METHOD, f"{FEATURES[variant]}, own GO views", test.go.numpy(), br.twin_pred,
                       br.twin_score, None, notes, threshold=float(np.mean(list(br.twin_thresholds.values()))),
                       percentile=pct, maps="own", building_thresholds=br.twin_thresholds, profile=cfg.profile,
                       image_size=cfg.model.image_size)
    if br.twin_val is not None:
        trow["val"] = br.twin_val
    trow["per_building"] = br.twin_per_building
    write_metrics(run, twin, trow)
    auc = "n/a" if trow["auroc"] is None else f"{trow['auroc']:.3f}"
    log(f"evaluate: {twin}: AUROC {auc}, accuracy {trow['accuracy']:.3f} at each building's own a_th")


def run_reconstructors(run: RunLayout, dataset: object, cfg: TrainConfig, backbone: Backbone, test: LabeledSet,
                       val: LabeledSet | None, log: Callable[[str], None] = print,
                       parts: Mapping[str, Part] | None = None) -> list[ReconstructorResult]:
    """:func:`evaluate_reconstructors` on a run: the GAN pool as the run selected it and the train positives
    kept out of it; nothing (with a note) where the run records no such positives."""
    from training.train_fc import unseen_positives  # train_fc is heavier; only evaluation needs it here

    size = cfg.model.image_size
    train = load_labeled(dataset, "train", size)  # type: ignore[arg-type]
    try:
        pos = unseen_positives(run, backbone, train)
    except (CheckpointError, TrainingDataError) as exc:
        log(f"evaluate: no trivial reconstructor rows ({exc})")
        return []
    pool = gan_training_pool(dataset, size, cfg.gan, cfg.seed).pool.images  # type: ignore[arg-type]
    return evaluate_reconstructors(run, cfg, pool, train.images[torch.as_tensor(np.flatnonzero(pos))], test, val,
                                   log, parts)


def baseline_residuals(results: list[ReconstructorResult]) -> dict[str, float]:
    """The reconstructors' mean R_s on the unseen train positives, for the reconstruction check (PCA with its
    chosen k and with k = 10)."""
    out = {}
    for r in results:
        if r.variant == "recon-pca":
            out[f"recon-pca (k={r.row['pca_k']})"] = r.r_s_positives
            out["recon-pca (k=10)"] = float(r.row["r_s_positives_pca10"])
        else:
            out[r.variant] = r.r_s_positives
    return out
