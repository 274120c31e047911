"""Load a trained variant of a run and score images: the API downstream parts (the costmap) use.

>>> clf = load_classifier(Path("runs/demo"), "fc-RDF")        # doctest: +SKIP
>>> p_go = clf.predict_go(images)  # N x H x W x 3 uint8 RGB -> N probabilities of GO   # doctest: +SKIP

``fc-*`` variants return the FC layer's sigmoid. ``unsup-*`` variants return a calibrated score
sigmoid((a_th - A) / scale), which is 0.5 exactly at the threshold a_th of eq. 6 (``scale`` is the standard
deviation of A on the training positives). Images of any size are resized to the model's input side.
A variant trained with a ``calibration`` (``shift``, ``map``, ``features``) standardises the features with the
statistics of the frames' building (``load_classifier(..., building=B)``; :mod:`training.calibration`), and a
calibrated ``unsup-*`` variant uses that building's own a_th and scale.
:func:`load_ensemble` serves a seed ensemble (the ``ens-<variant>`` rows of a fold sweep): the mean logit of one
FC variant's models trained in several runs.
Baselines (``trivial``, ``resnet50`` / ``resnet152``, ``anogan-*``) are rebuilt by
:func:`training.baselines.load_baseline_classifier`. Every variant is a
:class:`~training.classifier.GoNoGoClassifier`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from torch import Tensor

from schemas.layout import RunLayout
from training.baselines import load_baseline_classifier
from training.calibration import STAGE, BuildingStats, load_calibration, stats_for
from training.checkpoint import (
    Backbone,
    Checkpoint,
    build_module,
    check_backbone_tokens,
    load_backbone,
    load_checkpoint,
)
from training.classifier import GoNoGoClassifier
from training.errors import CalibrationError, CheckpointError
from training.features import FeatureStandardiser, GONetBackbone, GONetClassifier
from training.model import FCHead
from training.own_maps import OWN_SCALE, OwnMaps, base_variant, is_own, own_scores_maps
from training.runtime import Runtime, make_runtime


def _fc_model(backbone: GONetBackbone, head: FCHead, runtime: Runtime,
              standardiser: FeatureStandardiser | None = None) -> GONetClassifier:
    """The FC layer on the backbone's features (logits out), prepared for the runtime, in eval mode."""
    model = GONetClassifier(backbone, head, standardiser)
    runtime.prepare(model)
    model.eval()
    return model


def fc_classifier(variant: str, backbone: GONetBackbone, head: FCHead, runtime: Runtime,
                  standardiser: FeatureStandardiser | None = None) -> GoNoGoClassifier:
    """The near-unsupervised pipeline as a classifier: the FC layer on the features it uses, computed by only the
    networks those need (F alone: Dis once; R alone: Gen^-1 and Gen), standardised first by a calibrated
    variant's ``standardiser``."""
    model = _fc_model(backbone, head, runtime, standardiser)

    def forward(x: Tensor) -> Tensor:
        return torch.sigmoid(model(x).float())

    return GoNoGoClassifier(variant, forward, model.networks(), backbone.generator.cfg.image_size, runtime)


def unsup_classifier(variant: str, backbone: GONetBackbone, subset: str, lam: float, threshold: float,
                     scale: float, runtime: Runtime, own: OwnMaps | None = None) -> GoNoGoClassifier:
    """The unsupervised pipeline: GO when A < a_th (eq. 6), as the score sigmoid((a_th - A) / scale); R alone
    runs Gen^-1 and Gen only. With ``own``, A is A_own against that building's GO views (:mod:`training.own_maps`)."""
    runtime.prepare(backbone)
    backbone.eval()
    scale = max(float(scale), 1e-6)

    def forward(x: Tensor) -> Tensor:
        fb = backbone(x, subset)
        if own is not None:
            w_img: Tensor = backbone.w_img  # type: ignore[assignment]
            w_feat: Tensor = backbone.w_feat  # type: ignore[assignment]
            a = own_scores_maps(fb.R, fb.D, own, subset, lam, w_img.cpu(), w_feat.cpu()).to(x.device)
        elif subset == "R":
            assert fb.R_s is not None
            a = fb.R_s
        elif subset == "D":
            assert fb.D_s is not None
            a = fb.D_s
        else:
            assert fb.R_s is not None and fb.D_s is not None
            a = (1.0 - lam) * fb.R_s + lam * fb.D_s
        return torch.sigmoid((threshold - a.float()) / scale)

    return GoNoGoClassifier(variant, forward, backbone.networks(subset), backbone.generator.cfg.image_size, runtime)


def variant_calibration(ckpt: Checkpoint) -> str:
    """The per-building calibration a variant was trained with (``shift``, ``map``, ``features``), else ``none``
    (older checkpoints too)."""
    return str(ckpt.extra.get("calibration", "none"))


def is_calibrated(ckpt: Checkpoint) -> bool:
    """Whether a variant was trained with a per-building calibration."""
    return variant_calibration(ckpt) != "none"


def unsup_threshold(ckpt: Checkpoint, stats: BuildingStats | None) -> tuple[float, float]:
    """(a_th, scale) of an unsupervised variant on a building: the checkpoint's (from train positives) unless the
    variant is calibrated and ``stats`` is a validation or test building's, whose own auto-positives then give
    them (:meth:`BuildingStats.threshold`)."""
    e = ckpt.extra
    if stats is None or stats.split == "train" or not is_calibrated(ckpt):
        return float(e["threshold"]), float(e["scale"])
    return stats.threshold(str(e["subset"]), float(e["lam"]), float(e["percentile"]))


def classifier_from_checkpoint(variant: str, ckpt: Checkpoint, backbone: Backbone, runtime: Runtime,
                               path: Path, stats: BuildingStats | None = None,
                               own: tuple[OwnMaps, float] | None = None) -> GoNoGoClassifier:
    """Build the classifier of an ``fc`` or ``unsup`` checkpoint on a loaded backbone.

    Args:
        stats: the statistics of the building it will score (:mod:`training.calibration`); needed by a calibrated
            ``fc`` variant, used by a calibrated ``unsup`` one for its a_th, ignored by uncalibrated ones.
        own: the building's own GO views (:mod:`training.own_maps`) and its own a_th on them, needed by an
            ``-own`` unsupervised variant (its checkpoint extra ``maps`` is ``own``).

    Raises:
        CheckpointError: another kind, or trained on another backbone.
        CalibrationError: a calibrated ``fc`` variant without ``stats``, or an ``-own`` variant without ``own``.
    """
    check_backbone_tokens(ckpt, backbone, path)
    if ckpt.kind == "fc":
        head = build_module(ckpt, "head")
        assert isinstance(head, FCHead)
        standardiser = None
        if is_calibrated(ckpt):
            if stats is None:
                raise CalibrationError(path, "a calibrated variant needs the statistics of the building it scores",
                                       "pass a building's statistics (training.calibration)")
            standardiser = stats.standardiser()
        clf = fc_classifier(variant, backbone.module, head, runtime, standardiser)
    elif ckpt.kind == "unsup":
        e = ckpt.extra
        threshold, scale = unsup_threshold(ckpt, stats)
        if e.get("maps") == "own":
            if own is None:
                raise CalibrationError(path, "an -own variant scores against the GO views of the building it scores",
                                       "pass that building's own maps (training.own_maps.own_maps)")
            threshold, scale = own[1], OWN_SCALE
        clf = unsup_classifier(variant, backbone.module, str(e["subset"]), float(e["lam"]), threshold, scale, runtime,
                               own[0] if own is not None and e.get("maps") == "own" else None)
    else:
        raise CheckpointError(path, f"kind {ckpt.kind!r} is not a GONet variant", "use an fc-* or unsup-* variant")
    if is_calibrated(ckpt) and stats is not None:
        clf.calibration = stats.describe()
    return clf


def calibrated_stats(run: RunLayout, ckpt: Checkpoint, backbone: Backbone, path: Path,
                     building: str | None) -> BuildingStats | None:
    """The statistics a variant uses on ``building`` (None for an uncalibrated variant).

    Raises:
        CheckpointError: the run's calibration is missing, or is not the one the FC layer was fitted with.
        CalibrationError: ``building`` has no calibration in the run.
    """
    if not is_calibrated(ckpt):
        return None
    cal = load_calibration(run, backbone)
    if ckpt.kind == "fc" and ckpt.extra.get("calibration_token") != cal.token:
        raise CheckpointError(path, "fitted on other calibration statistics than the run's current ones",
                              "re-run `gonogo-train fc` (then `evaluate`) on this run")
    return stats_for(cal, building)


def load_classifier(run_dir: Path, variant: str = "fc-RDF", device: str | None = None,
                    precision: str | None = None, building: str | None = None) -> GoNoGoClassifier:
    """Load a trained variant of a run, rebuilt from its checkpoints alone.

    Args:
        run_dir: the run directory (``RUN_DIR``).
        variant: ``fc-RDF`` (default), ``fc-R``, ..., ``unsup-RD``, or a baseline's folder name.
        device: ``cpu``, ``cuda`` or None (cuda when present).
        precision: ``fp32``, ``bf16``, ``auto`` or None (the run's own precision).
        building: the building the frames come from, for a calibrated variant (``calibration=features``): a train,
            validation or test building of the run (`evaluate` calibrates the latter two). Without it a calibrated
            variant uses the train buildings' pooled statistics, with a
            :class:`~training.calibration.CalibrationWarning`.

    Raises:
        CheckpointError: the variant was not trained in this run, or its checkpoints do not match.
        CalibrationError: ``building`` has no calibration in this run.
        ConfigError: the device or precision asked for is not available here.
    """
    run = RunLayout(Path(run_dir))
    path = run.checkpoint(variant)
    if is_own(variant):
        raise CheckpointError(path, "an own-view twin is scored by `gonogo-train evaluate` against the GO views of "
                              "each building's calibration part; it has no model of its own to load",
                              f"load its model `{base_variant(variant)}`")
    if not path.exists():
        trained = sorted(p.parent.name for p in run.root.glob("*/checkpoint.pt")
                         if p.parent.name not in ("gan", "invgen", STAGE))
        raise CheckpointError(path, f"variant {variant!r} not trained in this run (trained: {trained})",
                              "run `gonogo-train fc` / `all`, or pick a trained variant")
    ckpt = load_checkpoint(path)
    cfg = ckpt.train_config
    runtime = make_runtime(device or "auto", precision or cfg.precision)
    if ckpt.kind in ("fc", "unsup"):
        backbone = load_backbone(run, cfg.features)
        stats = calibrated_stats(run, ckpt, backbone, path, building)
        return classifier_from_checkpoint(variant, ckpt, backbone, runtime, path, stats)
    return load_baseline_classifier(run, variant, ckpt, runtime)


def load_ensemble(run_dirs: Sequence[Path], variant: str = "fc-RDF", device: str | None = None,
                  precision: str | None = None) -> GoNoGoClassifier:
    """A seed ensemble of an FC variant: p(GO) = sigmoid(mean of the logits of the variant's model in each run),
    each model on its own run's GAN and Gen^-1 (what a fold sweep reports as ``ens-<variant>``).

    Raises:
        CheckpointError: fewer than two runs, a run given twice, a run without the variant, an unsupervised or
            calibrated variant, or models of different input sizes.
    """
    if len(run_dirs) < 2:
        raise CheckpointError(Path(run_dirs[0]) if run_dirs else Path(), "an ensemble needs two or more runs",
                              "pass every seed's run folder, or use load_classifier for one run")
    seen: set[Path] = set()
    for d in run_dirs:
        if Path(d).resolve() in seen:
            raise CheckpointError(Path(d), "given twice: an ensemble's runs are one config's runs with other seeds",
                                  "pass each seed's run folder once")
        seen.add(Path(d).resolve())
    models: list[GONetClassifier] = []
    runtime: Runtime | None = None
    size: int | None = None
    for d in run_dirs:
        run = RunLayout(Path(d))
        path = run.checkpoint(variant)
        if not path.exists():
            raise CheckpointError(path, f"variant {variant!r} not trained in this run",
                                  "pass runs that all trained it (`gonogo-train all`)")
        ckpt = load_checkpoint(path)
        if ckpt.kind != "fc" or is_calibrated(ckpt):
            raise CheckpointError(path, "only uncalibrated fc-* variants are ensembled (mean logit)",
                                  "pick an fc-* variant trained with calibration=none")
        cfg = ckpt.train_config
        if runtime is None:
            runtime = make_runtime(device or "auto", precision or cfg.precision)
        backbone = load_backbone(run, cfg.features)
        check_backbone_tokens(ckpt, backbone, path)
        head = build_module(ckpt, "head")
        assert isinstance(head, FCHead)
        if size is not None and backbone.module.generator.cfg.image_size != size:
            raise CheckpointError(path, f"input side {backbone.module.generator.cfg.image_size}, the first run's is "
                                  f"{size}", "ensemble runs of the same config")
        size = backbone.module.generator.cfg.image_size
        models.append(_fc_model(backbone.module, head, runtime))
    assert runtime is not None and size is not None

    def forward(x: Tensor) -> Tensor:
        return torch.sigmoid(torch.stack([m(x).float() for m in models]).mean(0))

    return GoNoGoClassifier(f"ens-{variant}", forward, [n for m in models for n in m.networks()], size, runtime)
