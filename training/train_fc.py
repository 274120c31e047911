"""Stage 3: the FC layers of Fig. 5 (near-unsupervised variants ``fc-<subset>``) and the thresholds of the
unsupervised variants (``unsup-<subset>``).

The FC layer is trained on the train split's ``labeled`` set (auto-positives = GO, hand NO GO), with early
stopping on a hold-out of whole recordings (a guarded time block where there is one recording only:
:func:`training.holdout.holdout_split`); with ``fc.flips`` each training frame's mirrored twin joins it with the
same label (twins stay on the same side of the hold-out). Features come from the fixed
backbone once, so every subset of {R, D, F} trains in seconds. Binary cross-entropy on the logit, Adam.
With a ``calibration`` (``shift``, ``map`` or ``features``: :mod:`training.calibration`) every train building's
statistics are taken from its GAN pool frames outside the labeled set, written to
``RUN_DIR/calibration/checkpoint.pt``, and the FC layer is fitted on each frame's maps standardised with its own
building's statistics (flipped twins and photometric copies too).

The unsupervised variants use no negatives: a_th is the ``eval.unsup_percentile`` percentile of A (eq. 5) on
the train labeled set's positives that the GAN and Gen^-1 never trained on (recorded in their checkpoints by
:func:`training.data.gan_training_pool`: in every profile some are kept out of the pool for this);
``scale`` (the standard deviation of A there) calibrates the score of :mod:`training.inference`.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from schemas.layout import RunLayout
from schemas.progress import report_progress
from training.calibration import (
    STATISTICS,
    RunCalibration,
    save_calibration,
    split_has_calibration,
    standardise,
    train_building_stats,
)
from training.checkpoint import Backbone, load_backbone, new_checkpoint, save_checkpoint
from training.config import TrainConfig
from training.data import LabeledSet, augment, degrade, flip, load_labeled, random_flip
from training.errors import CheckpointError, TrainingDataError
from training.features import ExtractedFeatures, anomaly_score, extract_features
from training.holdout import holdout_split
from training.loop import Log, default_log
from training.metrics import auroc, percentile_threshold
from training.model import FCHead, feature_shapes
from training.run import RunContext
from training.runtime import Runtime, make_runtime, seed_everything
from training.view_balance import resample_go, upper_lower_ratio


@dataclass(frozen=True)
class FCResult:
    """One trained FC variant."""

    variant: str
    epochs: int
    best_epoch: int
    val_loss: float
    val_accuracy: float
    budget_cut: bool = False  # the fc budget ended the fit before early stopping or the epoch limit
    holdout_auroc: float | None = None  # AUROC of the best head on the early-stopping hold-out


@dataclass(frozen=True)
class UnsupResult:
    """One fitted unsupervised variant."""

    variant: str
    threshold: float
    scale: float
    n_positives: int


def _features(backbone: Backbone, images: torch.Tensor, rt: Runtime) -> ExtractedFeatures:
    return extract_features(backbone.module, images, rt, batch_size=100)


def _cat(a: ExtractedFeatures, b: ExtractedFeatures) -> ExtractedFeatures:
    return ExtractedFeatures(feats={k: torch.cat([a.feats[k], b.feats[k]]) for k in a.feats},
                             r_s=np.concatenate([a.r_s, b.r_s]), d_s=np.concatenate([a.d_s, b.d_s]))


def _take(x: ExtractedFeatures, idx: np.ndarray) -> ExtractedFeatures:
    t = torch.as_tensor(idx, dtype=torch.long)
    return ExtractedFeatures(feats={k: v[t] for k, v in x.feats.items()}, r_s=x.r_s[idx], d_s=x.d_s[idx])


def fit_head(subset: str, fit: ExtractedFeatures, y_fit: torch.Tensor, val: ExtractedFeatures, y_val: torch.Tensor,
             cfg: TrainConfig, budget_s: float, rt: Runtime) -> tuple[FCHead, dict[str, list[float]], FCResult]:
    """Train one FC head with early stopping on the validation loss; returns the best head and its curves."""
    seed_everything(cfg.seed + 7)
    head = FCHead(cfg.model, subset).to(rt.device)
    opt = torch.optim.Adam(head.parameters(), lr=cfg.fc.lr, weight_decay=cfg.fc.weight_decay)
    fit_maps = {k: fit.feats[k].to(rt.device) for k in head.subset}
    val_maps = {k: val.feats[k].to(rt.device) for k in head.subset}
    y_fit_d, y_val_d = y_fit.float().to(rt.device), y_val.float().to(rt.device)
    n = y_fit.shape[0]
    gen = torch.Generator().manual_seed(cfg.seed)
    history: dict[str, list[float]] = {"train_loss": [], "val_loss": [], "val_accuracy": []}
    best = (float("inf"), 0, 0.0)
    best_state = {k: v.detach().clone() for k, v in head.state_dict().items()}
    t0 = time.perf_counter()
    epoch = 0
    out_of_time = False
    for epoch in range(1, cfg.fc.epochs + 1):
        head.train()
        perm = torch.randperm(n, generator=gen).to(rt.device)
        total = 0.0
        for start in range(0, n, cfg.fc.batch_size):
            idx = perm[start:start + cfg.fc.batch_size]
            logits = head({k: v[idx] for k, v in fit_maps.items()})
            loss = F.binary_cross_entropy_with_logits(logits, y_fit_d[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            total += float(loss.detach()) * idx.shape[0]
        head.eval()
        with torch.no_grad():
            v_logits = head(val_maps)
            v_loss = float(F.binary_cross_entropy_with_logits(v_logits, y_val_d))
            v_acc = float(((v_logits > 0) == (y_val_d > 0.5)).float().mean())
        history["train_loss"].append(total / n)
        history["val_loss"].append(v_loss)
        history["val_accuracy"].append(v_acc)
        if v_loss < best[0] - 1e-6:
            best = (v_loss, epoch, v_acc)
            best_state = {k: v.detach().clone() for k, v in head.state_dict().items()}
        out_of_time = budget_s > 0 and time.perf_counter() - t0 >= budget_s and epoch >= cfg.fc.min_epochs
        if epoch - best[1] >= cfg.fc.patience or out_of_time:
            break
    head.load_state_dict(best_state)
    head.eval()
    with torch.no_grad():
        hold = auroc(y_val.numpy() > 0.5, head(val_maps).double().cpu().numpy())
    cut = out_of_time and epoch - best[1] < cfg.fc.patience and epoch < cfg.fc.epochs
    return head.cpu(), history, FCResult(f"fc-{head.subset}", epoch, best[1], best[0], best[2], cut, hold)


def train_fc(ctx: RunContext, *, log: Log = default_log) -> tuple[list[FCResult], list[UnsupResult]]:
    """Train every configured FC subset and fit the unsupervised thresholds; writes one checkpoint per variant.

    Raises:
        CheckpointError: the GAN or Gen^-1 stage is missing, or records no positives kept out for a_th.
        TrainingDataError: the train labeled set is missing or lacks a class, or no positive was kept out.
    """
    cfg = ctx.config
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    backbone = load_backbone(ctx.run, cfg.features)
    rt.prepare(backbone.module)
    train = load_labeled(ctx.dataset, "train", cfg.model.image_size)
    split = holdout_split(train, cfg.fc.val_fraction, cfg.seed, cfg.fc.holdout_guard_s)
    fit_idx, val_idx = split.fit, split.val
    log(f"fc: train set {len(train)} frames ({train.n_go} GO, {train.n_no_go} NO GO): {split.describe()}"
        f"{'; + mirrored twins' if cfg.fc.flips else ''}"
        f"{f' + {cfg.augment.fc_copies} photometric copies' if cfg.augment.on('fc') else ''}"
        f"{' (blurred)' if cfg.augment.on('fc') and cfg.augment.fc_blur else ''}"
        f"{f' (noise {cfg.augment.fc_noise:g})' if cfg.augment.on('fc') and cfg.augment.fc_noise > 0 else ''}")
    feats = _features(backbone, train.images, rt)
    cal, cal_extra = calibrate_train(ctx, backbone, rt, train, feats, log)
    fit_buildings = [train.buildings[i] for i in fit_idx]

    def calibrated(x: ExtractedFeatures, buildings: Sequence[str]) -> ExtractedFeatures:
        return standardise(x, buildings, cal) if cal is not None else x

    fit = calibrated(_take(feats, fit_idx), fit_buildings)
    y_fit = train.go[torch.as_tensor(fit_idx)]
    if cfg.fc.flips:
        fit = _cat(fit, calibrated(_features(backbone, flip(train.images[torch.as_tensor(fit_idx)]), rt),
                                   fit_buildings))
        y_fit = torch.cat([y_fit, y_fit])
    if cfg.augment.on("fc") and cfg.augment.fc_copies > 0:
        aug_gen = torch.Generator().manual_seed(cfg.seed + 11)
        fit_images = train.images[torch.as_tensor(fit_idx)]
        y_orig = train.go[torch.as_tensor(fit_idx)]
        for _ in range(cfg.augment.fc_copies):
            images = augment(fit_images, cfg.augment, aug_gen)
            if cfg.fc.flips:
                images = random_flip(images, aug_gen)
            images = degrade(images, cfg.augment.fc_blur, cfg.augment.fc_noise, aug_gen)
            fit = _cat(fit, calibrated(_features(backbone, images, rt), fit_buildings))
            y_fit = torch.cat([y_fit, y_orig])
    if cfg.fc.go_resample == "view":
        copies, rest = divmod(y_fit.shape[0], len(fit_idx))  # the fit frames, their twins and copies, in order
        assert rest == 0
        r_fit = np.tile(upper_lower_ratio(train.images[torch.as_tensor(fit_idx)]), copies)
        go_fit = y_fit.numpy() > 0.5
        keep = resample_go(r_fit, go_fit, cfg.seed + 23)
        log(f"fc: GO fit examples redrawn to the NO GO examples' views (fc.go_resample=view): median r of GO "
            f"{np.median(r_fit[go_fit]):.2f} -> {np.median(r_fit[keep[int((~go_fit).sum()):]]):.2f}, of NO GO "
            f"{np.median(r_fit[~go_fit]):.2f}")
        fit = _take(fit, keep)
        y_fit = y_fit[torch.as_tensor(keep)]
    val = calibrated(_take(feats, val_idx), [train.buildings[i] for i in val_idx])
    y_val = train.go[torch.as_tensor(val_idx)]
    base_extra: dict[str, object] = {"gan_token": backbone.gan.token, "invgen_token": backbone.invgen.token,
                  "train_split_fingerprint": train.split_fingerprint,
                  "train_labels_fingerprint": train.labels_fingerprint, **cal_extra}
    results: list[FCResult] = []
    t0 = time.perf_counter()
    subsets = list(cfg.fc.subsets)
    with report_progress() as progress:
        task = progress.add_task("fc", total=len(subsets), info="")
        for i, subset in enumerate(subsets):
            left = cfg.fc.budget_s - (time.perf_counter() - t0) if cfg.fc.budget_s > 0 else 0.0
            budget = max(1.0, left / (len(subsets) - i)) if cfg.fc.budget_s > 0 else 0.0
            head, history, res = fit_head(subset, fit, y_fit, val, y_val, cfg, budget, rt)
            ckpt = new_checkpoint("fc", cfg)
            ckpt.modules = {"head": {k: v.detach().cpu() for k, v in head.state_dict().items()}}
            ckpt.step, ckpt.done, ckpt.history = res.epochs, True, history
            ckpt.extra = {**base_extra, "subset": head.subset, "best_epoch": res.best_epoch,
                          "val_loss": res.val_loss, "val_accuracy": res.val_accuracy, "threshold": 0.5,
                          "n_fit": int(y_fit.shape[0]), "n_val": int(y_val.shape[0]),
                          "holdout": split.describe(), "holdout_method": split.method,
                          "holdout_auroc": res.holdout_auroc, "budget_cut": res.budget_cut,
                          "holdout_recordings": list(split.val_recordings)}
            save_checkpoint(ctx.run.checkpoint(res.variant), ckpt)
            results.append(res)
            progress.update(task, advance=1, info=f"{res.variant} val acc {res.val_accuracy:.3f}")
            log(f"fc: {res.variant}: best epoch {res.best_epoch}/{res.epochs}, hold-out loss {res.val_loss:.4f}, "
                f"accuracy {res.val_accuracy:.3f}")
    unsup = fit_unsupervised(ctx.run, cfg, feats, train, unseen_positives(ctx.run, backbone, train), base_extra, log)
    return results, unsup


def calibrate_train(ctx: RunContext, backbone: Backbone, rt: Runtime, train: LabeledSet, feats: ExtractedFeatures,
                    log: Log = default_log) -> tuple[RunCalibration | None, dict[str, object]]:
    """With a ``calibration`` (``shift``, ``map``, ``features``): every train building's statistics
    (:mod:`training.calibration`), written to ``RUN_DIR/calibration/checkpoint.pt``; returns them and the checkpoint
    extras every variant records.

    A split without calibration parts (made without validation buildings) cannot calibrate its test buildings: the
    run then trains uncalibrated and says so.

    Raises:
        CalibrationError: a train building has too few auto-positives outside the labeled set.
    """
    cfg = ctx.config
    if cfg.calibration == "none":
        return None, {"calibration": "none"}
    if not split_has_calibration(ctx.dataset):
        note = (f"calibration={cfg.calibration} asked for, but the split has no calibration parts (made without "
                "--val-buildings or --calibration): trained uncalibrated")
        log(f"fc: warning: {note}; re-run `gonogo-data split` with --val-buildings B to calibrate")
        return None, {"calibration": "none", "calibration_note": note}
    stats = train_building_stats(ctx.dataset, backbone, rt, train, cfg.model.image_size, cfg.calibration)
    cal = RunCalibration(mode=cfg.calibration, token=uuid.uuid4().hex[:16], gan_token=backbone.gan.token,
                         invgen_token=backbone.invgen.token, buildings={s.building: s for s in stats})
    save_calibration(ctx.run, cal, cfg)
    names = np.asarray(train.buildings, dtype=object)
    go = train.go.numpy()
    for s in stats:
        own = go & (names == s.building)
        log(f"fc: calibration of {s.describe()} from {s.source}; median R_s {np.median(s.r_s):.4f} "
            f"(its labeled GO frames: {np.median(feats.r_s[own]) if own.any() else float('nan'):.4f})")
    return cal, {"calibration": cfg.calibration, "calibration_token": cal.token,
                 "calibration_statistic": STATISTICS[cfg.calibration]}


def unseen_positives(run: RunLayout, backbone: Backbone, train: LabeledSet) -> npt.NDArray[np.bool_]:
    """Which frames of the train labeled set are GO frames that neither the GAN nor Gen^-1 trained on.

    Raises:
        CheckpointError: the GAN or Gen^-1 checkpoint does not record its held-out positives (an older run).
        TrainingDataError: no such positive.
    """
    gan_ids, inv_ids = backbone.gan.extra.get("threshold_ids"), backbone.invgen.extra.get("threshold_ids")
    if gan_ids is None or inv_ids is None:
        path = run.gan_checkpoint if gan_ids is None else run.invgen_checkpoint
        raise CheckpointError(path, "records no train positives kept out of its pool for a_th (an older run)",
                              "re-run `gonogo-train all --restart`")
    unseen = set(gan_ids) & set(inv_ids)
    mask: npt.NDArray[np.bool_] = train.go.numpy() & np.array([f in unseen for f in train.frame_ids], dtype=bool)
    if not mask.any():
        raise TrainingDataError(f"sets/{train.split}/labeled.parquet",
                                "no train positive was kept out of the GAN and Gen^-1 pool for a_th",
                                "raise gan.threshold_holdout or label more positives, then re-run "
                                "`gonogo-train all --restart`")
    return mask


def fit_unsupervised(run: RunLayout, cfg: TrainConfig, feats: ExtractedFeatures, train: LabeledSet,
                     pos: npt.NDArray[np.bool_], base_extra: dict[str, object],
                     log: Log = default_log) -> list[UnsupResult]:
    """Choose a_th for each unsupervised variant from positives alone; writes their checkpoints.

    Args:
        run: the run directory.
        cfg: the run's config.
        feats: the backbone's features of ``train``.
        train: the train labeled set.
        pos: the rows of ``train`` a_th is taken from (:func:`unseen_positives`).
        base_extra: checkpoint extras every variant shares.
        log: where status lines go.
    """
    out: list[UnsupResult] = []
    n_go = train.n_go
    for subset in cfg.eval.unsup_subsets:
        a = anomaly_score(feats.r_s[pos], feats.d_s[pos], cfg.features.lam, subset)
        th = percentile_threshold(a, cfg.eval.unsup_percentile)
        scale = float(np.std(a)) or 1e-3
        variant = f"unsup-{subset}"
        ckpt = new_checkpoint("unsup", cfg)
        ckpt.done = True
        ckpt.extra = {**base_extra, "subset": subset, "threshold": th, "scale": scale, "lam": cfg.features.lam,
                      "percentile": cfg.eval.unsup_percentile, "n_positives": int(pos.sum()),
                      "threshold_positives": f"{int(pos.sum())} of the train labeled set's {n_go} positives, "
                                             "kept out of the GAN and Gen^-1 pool",
                      "paper_threshold": cfg.eval.paper_threshold}
        save_checkpoint(run.checkpoint(variant), ckpt)
        out.append(UnsupResult(variant, th, scale, int(pos.sum())))
        log(f"fc: {variant}: a_th = {th:.4f} ({cfg.eval.unsup_percentile:g}th percentile of A on "
            f"{int(pos.sum())} of {n_go} train positives, kept out of the GAN and Gen^-1 pool)")
    return out


def feature_shape_summary(cfg: TrainConfig) -> str:
    """E.g. ``R 3x128x128, D 512x8x8, F 512x8x8``."""
    return ", ".join(f"{k} {'x'.join(map(str, v))}" for k, v in feature_shapes(cfg.model).items())
