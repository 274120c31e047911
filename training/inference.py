"""Load a trained variant of a run and score images: the API downstream parts (the costmap) use.

>>> clf = load_classifier(Path("runs/demo"), "fc-RDF")        # doctest: +SKIP
>>> p_go = clf.predict_go(images)  # N x H x W x 3 uint8 RGB -> N probabilities of GO   # doctest: +SKIP

``fc-*`` variants return the FC layer's sigmoid. ``unsup-*`` variants return a calibrated score
sigmoid((a_th - A) / scale), which is 0.5 exactly at the threshold a_th of eq. 6 (``scale`` is the standard
deviation of A on the training positives). Images of any size are resized to the model's input side.
Baselines (``trivial``, ``resnet50`` / ``resnet152``, ``anogan-*``) are rebuilt by
:func:`training.baselines.load_baseline_classifier`. Every variant is a
:class:`~training.classifier.GoNoGoClassifier`.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor

from schemas.layout import RunLayout
from training.baselines import load_baseline_classifier
from training.checkpoint import (
    Backbone,
    Checkpoint,
    build_module,
    check_backbone_tokens,
    load_backbone,
    load_checkpoint,
)
from training.classifier import GoNoGoClassifier
from training.errors import CheckpointError
from training.features import GONetBackbone, GONetClassifier
from training.model import FCHead
from training.runtime import Runtime, make_runtime


def fc_classifier(variant: str, backbone: GONetBackbone, head: FCHead, runtime: Runtime) -> GoNoGoClassifier:
    """The near-unsupervised pipeline as a classifier: the FC layer on the features it uses, computed by only the
    networks those need (F alone: Dis once; R alone: Gen^-1 and Gen)."""
    model = GONetClassifier(backbone, head)
    runtime.prepare(model)
    model.eval()

    def forward(x: Tensor) -> Tensor:
        return torch.sigmoid(model(x).float())

    return GoNoGoClassifier(variant, forward, model.networks(), backbone.generator.cfg.image_size, runtime)


def unsup_classifier(variant: str, backbone: GONetBackbone, subset: str, lam: float, threshold: float,
                     scale: float, runtime: Runtime) -> GoNoGoClassifier:
    """The unsupervised pipeline: GO when A < a_th (eq. 6), as the score sigmoid((a_th - A) / scale); R alone
    runs Gen^-1 and Gen only."""
    runtime.prepare(backbone)
    backbone.eval()
    scale = max(float(scale), 1e-6)

    def forward(x: Tensor) -> Tensor:
        fb = backbone(x, subset)
        if subset == "R":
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


def classifier_from_checkpoint(variant: str, ckpt: Checkpoint, backbone: Backbone, runtime: Runtime,
                               path: Path) -> GoNoGoClassifier:
    """Build the classifier of an ``fc`` or ``unsup`` checkpoint on a loaded backbone.

    Raises:
        CheckpointError: another kind, or trained on another backbone.
    """
    check_backbone_tokens(ckpt, backbone, path)
    if ckpt.kind == "fc":
        head = build_module(ckpt, "head")
        assert isinstance(head, FCHead)
        return fc_classifier(variant, backbone.module, head, runtime)
    if ckpt.kind == "unsup":
        e = ckpt.extra
        return unsup_classifier(variant, backbone.module, str(e["subset"]), float(e["lam"]), float(e["threshold"]),
                                float(e["scale"]), runtime)
    raise CheckpointError(path, f"kind {ckpt.kind!r} is not a GONet variant", "use an fc-* or unsup-* variant")


def load_classifier(run_dir: Path, variant: str = "fc-RDF", device: str | None = None,
                    precision: str | None = None) -> GoNoGoClassifier:
    """Load a trained variant of a run, rebuilt from its checkpoints alone.

    Args:
        run_dir: the run directory (``RUN_DIR``).
        variant: ``fc-RDF`` (default), ``fc-R``, ..., ``unsup-RD``, or a baseline's folder name.
        device: ``cpu``, ``cuda`` or None (cuda when present).
        precision: ``fp32``, ``bf16``, ``auto`` or None (the run's own precision).

    Raises:
        CheckpointError: the variant was not trained in this run, or its checkpoints do not match.
        ConfigError: the device or precision asked for is not available here.
    """
    run = RunLayout(Path(run_dir))
    path = run.checkpoint(variant)
    if not path.exists():
        trained = sorted(p.parent.name for p in run.root.glob("*/checkpoint.pt")
                         if p.parent.name not in ("gan", "invgen"))
        raise CheckpointError(path, f"variant {variant!r} not trained in this run (trained: {trained})",
                              "run `gonogo-train fc` / `all`, or pick a trained variant")
    ckpt = load_checkpoint(path)
    cfg = ckpt.train_config
    runtime = make_runtime(device or "auto", precision or cfg.precision)
    if ckpt.kind in ("fc", "unsup"):
        return classifier_from_checkpoint(variant, ckpt, load_backbone(run, cfg.features), runtime, path)
    return load_baseline_classifier(run, variant, ckpt, runtime)
