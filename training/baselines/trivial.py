"""The trivial baseline: logistic regression on 16x16 thumbnails, a floor that shows how hard the data is.

Each image is averaged down to 16 x 16 x 3 (area pooling of the stored 128 x 128 RGB), scaled to [0, 1] and
flattened (768 values); a :class:`~training.baselines.probe.LinearProbe` is fitted on the train split's
``labeled`` set (flipped twins added, as for the FC layer) with early stopping on the FC layer's hold-out of
whole recordings.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from schemas.layout import DatasetLayout, RunLayout
from training.baselines.common import BaselineInputs, BaselineOutcome, evaluate_classifier, finish_variant, holdout_rows
from training.baselines.probe import LinearProbe, ProbeConfig, fit_probe
from training.checkpoint import Checkpoint, new_checkpoint, save_checkpoint
from training.classifier import GoNoGoClassifier
from training.config import TrainConfig
from training.data import load_labeled
from training.model import to_model_input
from training.runtime import Runtime, make_runtime

THUMB = 16


def thumbnails(x: Tensor, size: int = THUMB) -> Tensor:
    """Model input N x 3 x H x W in [-1, 1] -> float N x (3 * size * size) in [0, 1], area-averaged."""
    x01 = (x.float() * 128.0 + 128.0) / 255.0
    return F.adaptive_avg_pool2d(x01, (size, size)).flatten(1)


class ThumbnailFeatures(nn.Module):
    """Model input in [-1, 1] -> 16x16 thumbnail vectors (no parameters)."""

    def __init__(self, size: int = THUMB) -> None:
        super().__init__()
        self.size = size

    def forward(self, x: Tensor) -> Tensor:
        return thumbnails(x, self.size)


class TrivialPipeline(nn.Module):
    """The whole trivial classifier: model input N x 3 x H x W in [-1, 1] -> logit of GO (N,)."""

    def __init__(self, probe: LinearProbe, size: int = THUMB) -> None:
        super().__init__()
        self.features = ThumbnailFeatures(size)
        self.probe = probe

    def forward(self, x: Tensor) -> Tensor:
        out: Tensor = self.probe(self.features(x))
        return out


def feature_dim(size: int = THUMB) -> int:
    """Length of a thumbnail vector."""
    return 3 * size * size


@torch.no_grad()
def extract(images_u8: Tensor, size: int = THUMB, batch: int = 512) -> Tensor:
    """Thumbnail vectors of a whole set of uint8 N x 3 x H x W images, in batches."""
    parts = [thumbnails(to_model_input(images_u8[i:i + batch]), size) for i in range(0, images_u8.shape[0], batch)]
    return torch.cat(parts) if parts else torch.empty((0, feature_dim(size)))


def build_classifier(probe: LinearProbe, runtime: Runtime, image_size: int = 128) -> GoNoGoClassifier:
    """The trivial pipeline as a :class:`~training.classifier.GoNoGoClassifier` (uint8 RGB in, P(GO) out)."""
    model = TrivialPipeline(probe).eval()
    runtime.prepare(model)

    def forward(x: Tensor) -> Tensor:
        return torch.sigmoid(model(x).float())

    return GoNoGoClassifier("trivial", forward, [model], image_size, runtime)


def train_trivial(inputs: BaselineInputs, probe_cfg: ProbeConfig | None = None) -> BaselineOutcome:
    """Fit, evaluate and save the trivial baseline (``RUN_DIR/trivial``: checkpoint, metrics, card)."""
    t0 = time.perf_counter()
    cfg = probe_cfg or ProbeConfig()
    rows = holdout_rows(inputs.train, inputs.config, inputs.seed)
    probe, fit = fit_probe(extract(rows.fit_images), rows.fit_go, extract(rows.val_images), rows.val_go, cfg,
                           inputs.seed)
    clf = build_classifier(probe, inputs.runtime, inputs.train.images.shape[-1])
    probs, speed = evaluate_classifier(clf, inputs)
    ckpt = new_checkpoint("trivial", inputs.config)
    ckpt.modules = {"probe": probe.state_dict()}
    ckpt.step, ckpt.done = fit.steps, True
    ckpt.extra = {"variant": "trivial", "thumb": THUMB, "dim": feature_dim(), "probe": asdict(cfg),
                  "fit": asdict(fit)}
    save_checkpoint(inputs.run.checkpoint("trivial"), ckpt)
    notes = [f"logistic regression on {THUMB}x{THUMB} thumbnails ({feature_dim()} values); "
             f"{fit.n_fit} fit / {fit.n_val} held-out rows"]
    stages = (f"- Linear probe: full-batch Adam (lr {cfg.lr}, L2 {cfg.weight_decay}), {fit.steps} steps, best "
              f"held-out loss {fit.val_loss:.4f} at step {fit.best_step} (held-out accuracy {fit.val_accuracy:.3f}); "
              f"{fit.n_fit} fitting rows, {fit.n_val} held-out rows"
              f"{' (flipped twins included)' if inputs.config.fc.flips else ''}.")
    path, row, card = finish_variant(
        inputs, "trivial", probs >= 0.5, probs, speed, notes,
        summary=("The trivial floor of Table IV: logistic regression on 16x16 RGB thumbnails of the 128x128 "
                 "frames, trained on the train split's labeled set. It shows how hard the data is: a GONet "
                 "variant that does not beat it learned nothing beyond coarse colour layout."),
        stages=stages, fit=asdict(fit), probe=asdict(cfg))
    return BaselineOutcome("trivial", row, path, inputs.run.checkpoint("trivial"), card, (),
                           time.perf_counter() - t0)


def train_trivial_into(run: RunLayout, dataset: DatasetLayout, config: TrainConfig,
                       seed: int) -> BaselineOutcome | None:
    """Fit the trivial baseline into ``run`` on ``dataset``'s train and test sets (what a fold sweep does for every
    fold and seed); None, and nothing trained, where its metrics already hold each test building's figures."""
    metrics = run.metrics("trivial")
    if metrics.is_file() and "per_building" in json.loads(metrics.read_text(encoding="utf-8")):
        return None
    runtime = make_runtime(config.device, config.precision, config.threads)
    inputs = BaselineInputs(run=run, config=config, runtime=runtime, train=load_labeled(dataset, "train", 128),
                            test=load_labeled(dataset, "test", 128), dataset=dataset.root, seed=seed)
    return train_trivial(inputs, ProbeConfig())


def load_trivial(ckpt: Checkpoint, runtime: Runtime) -> GoNoGoClassifier:
    """Rebuild the trivial classifier from its checkpoint alone."""
    probe = LinearProbe(int(ckpt.extra["dim"]))
    probe.load_state_dict(ckpt.modules["probe"])
    return build_classifier(probe, runtime, 128)
