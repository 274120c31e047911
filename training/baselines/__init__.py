"""The paper's baselines for Table IV: AnoGAN (ref. [5]), ImageNet-feature ResNets (ref. [38]), a trivial floor.

:func:`load_baseline_classifier` is what :func:`training.inference.load_classifier` calls for a baseline's
checkpoint, so ``load_classifier(RUN_DIR, "resnet50")`` works like it does for ``fc-RDF``.
"""

from __future__ import annotations

from schemas.layout import RunLayout
from training.baselines.anogan import load_anogan
from training.baselines.resnet import load_resnet
from training.baselines.trivial import load_trivial
from training.checkpoint import Checkpoint, load_checkpoint
from training.classifier import GoNoGoClassifier
from training.errors import CheckpointError
from training.runtime import Runtime

__all__ = ["load_baseline_classifier"]


def load_baseline_classifier(run: RunLayout, variant: str, ckpt: Checkpoint, runtime: Runtime) -> GoNoGoClassifier:
    """Rebuild a baseline's classifier (``trivial``, ``resnet50``/``resnet152``, ``anogan-*``) from its checkpoint.

    Raises:
        CheckpointError: the checkpoint is of no baseline kind, or (AnoGAN) the run's GAN is missing.
        BaselineError: (ResNet) the weights file it names is gone or changed; (AnoGAN) the GAN changed.
    """
    if ckpt.kind == "trivial":
        return load_trivial(ckpt, runtime)
    if ckpt.kind == "resnet":
        return load_resnet(ckpt, runtime)
    if ckpt.kind == "anogan":
        return load_anogan(load_checkpoint(run.gan_checkpoint, "gan"), ckpt, runtime)
    raise CheckpointError(run.checkpoint(variant), f"kind {ckpt.kind!r} is not a baseline",
                          "use trivial, resnet50, resnet152 or anogan-R/D/RD")
