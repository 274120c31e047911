"""Label-free adaptation to a new building: fine-tune Gen^-1 on the building's own auto-positives.

A robot in a new building produces GO views on its own (Algorithm 1's auto-positives need no person). The
split sets some of them aside per validation and test building, its *calibration part* (``split.json``, fixed at
split time; no frame of it, nor its flipped twin, is in the building's queues or labeled sets, and no label is
read to choose it: :func:`pipeline.sets.calibration_frames`). Here Gen^-1 (only Gen^-1: Gen and Dis stay as the
GAN learnt them, so R and D keep their meaning) is trained a few hundred more steps on eq. 2 with those frames,
so that X' follows the building's GO views, and the unsupervised score A is then computed with the adapted
Gen^-1.

The calibration part is split in two by sha256 of the frame id (no seed, no label): the *fit* half trains Gen^-1,
the *held* half, which the fine-tuning never saw, gives the building's own a_th (the ``percentile`` of A on it),
so neither half's own A is used where it was fitted. Without adaptation the same held half gives the same kind of
a_th, so with and without differ only in Gen^-1.
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from pipeline.curation.sets import calibration_frames
from pipeline.labels.store import unflipped_id
from schemas.layout import DatasetLayout
from training.checkpoint import Backbone
from training.data import load_images, shuffled_batches
from training.features import GONetBackbone, anomaly_score, extract_features
from training.gan_step import InvGenStep, StepOptions, make_adam
from training.metrics import auroc, binary_metrics, percentile_threshold
from training.runtime import Runtime

DEFAULT_STEPS = 300  # fine-tuning steps per building
DEFAULT_LR = 1e-4  # half of Gen^-1's training rate: a fine-tune, not a new fit


@dataclass(frozen=True)
class AdaptConfig:
    """How Gen^-1 is fine-tuned on a building's calibration part."""

    steps: int = DEFAULT_STEPS
    lr: float = DEFAULT_LR
    beta1: float = 0.5
    batch_size: int = 64
    lam: float = 0.1  # eq. 2's lambda, as Gen^-1 was trained
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"steps": self.steps, "lr": self.lr, "beta1": self.beta1, "batch_size": self.batch_size,
                "lam": self.lam, "seed": self.seed}


def split_halves(frame_ids: list[str]) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(fit, held) masks over calibration rows: a frame and its twin fall in the same half, by sha256 of the
    unflipped id (every other frame in sha256 order goes to the held half)."""
    frames = sorted({unflipped_id(f) for f in frame_ids}, key=lambda f: hashlib.sha256(f.encode()).hexdigest())
    held_ids = set(frames[1::2])
    held = np.array([unflipped_id(f) in held_ids for f in frame_ids], dtype=bool)
    return ~held, held


def load_calibration_images(layout: DatasetLayout, building: str, image_size: int) -> tuple[Tensor, list[str]]:
    """The building's calibration-part auto-positives (flipped twins included) as uint8 images, and their ids;
    reads no label."""
    frames = calibration_frames(layout, building, flipped_twins=True)
    ids = [str(f) for f in frames.column("frame_id").to_pylist()]
    images = load_images(layout, [str(p) for p in frames.column("image_path").to_pylist()],
                         [bool(f) for f in frames.column("flipped").to_pylist()], image_size,
                         f"calibration of {building}")
    return images, ids


def adapt_invgen(backbone: GONetBackbone, images_u8: Tensor, rt: Runtime, cfg: AdaptConfig) -> GONetBackbone:
    """A copy of ``backbone`` whose Gen^-1 is fine-tuned ``cfg.steps`` steps of eq. 2 on ``images_u8``; Gen and
    Dis are shared and stay frozen (eval mode).

    Raises:
        ValueError: fewer than 2 images.
    """
    if images_u8.shape[0] < 2:
        raise ValueError(f"{images_u8.shape[0]} calibration image(s): need at least 2 to fine-tune Gen^-1")
    inv = copy.deepcopy(backbone.invgen)
    gen, dis = backbone.generator, backbone.discriminator
    gen.eval()
    dis.eval()
    frozen = [(p, p.requires_grad) for m in (gen, dis) for p in m.parameters()]
    for p, _ in frozen:
        p.requires_grad_(False)
    for p in inv.parameters():
        p.requires_grad_(True)
    inv.train()
    try:
        opt = make_adam(inv.parameters(), cfg.lr, cfg.beta1, rt.device)
        step = InvGenStep(inv, gen, dis, opt, rt, lam=cfg.lam, options=StepOptions(channels_last=rt.channels_last))
        g = torch.Generator().manual_seed(cfg.seed)
        batches = shuffled_batches(images_u8, min(cfg.batch_size, int(images_u8.shape[0])), g)
        for _ in range(cfg.steps):
            step(next(batches))
    finally:
        for p, flag in frozen:
            p.requires_grad_(flag)
    inv.eval()
    return GONetBackbone(gen, dis, inv, backbone.feature_cfg).to(rt.device)


@dataclass(frozen=True)
class BuildingScores:
    """One building's frames scored without and with adaptation."""

    building: str
    with_adaptation: dict[str, Any]
    without: dict[str, Any]
    n_fit: int
    n_held: int


def _score(backbone: GONetBackbone, images: Tensor, go: npt.NDArray[np.bool_], held: Tensor, rt: Runtime,
           subset: str, lam: float, percentile: float) -> dict[str, Any]:
    f = extract_features(backbone, images, rt, keep="")
    a = anomaly_score(f.r_s, f.d_s, lam, subset)
    fh = extract_features(backbone, held, rt, keep="")
    th = percentile_threshold(anomaly_score(fh.r_s, fh.d_s, lam, subset), percentile)
    m = binary_metrics(go, a < th)
    return {"auroc": auroc(go, -a), "accuracy": m.accuracy, "recall_go": m.recall_go,
            "recall_no_go": m.recall_no_go, "a_th": th, "mean_r_s": float(f.r_s.mean())}


def compare_adaptation(backbone: Backbone, rt: Runtime, layout: DatasetLayout, building: str, images: Tensor,
                       go: npt.NDArray[np.bool_], image_size: int, cfg: AdaptConfig, *, subset: str = "RD",
                       lam: float = 0.1, percentile: float = 95.0) -> BuildingScores:
    """Score a building's labeled frames (``images``, ``go``: the labels are read only to score, after every
    choice) with the run's Gen^-1 and with one fine-tuned on the fit half of the building's calibration part; each
    with a_th the ``percentile`` of A on the held half."""
    cal, ids = load_calibration_images(layout, building, image_size)
    fit, held = split_halves(ids)
    held_images = cal[torch.as_tensor(np.flatnonzero(held))]
    fit_images = cal[torch.as_tensor(np.flatnonzero(fit))]
    without = _score(backbone.module, images, go, held_images, rt, subset, lam, percentile)
    adapted = adapt_invgen(backbone.module, fit_images, rt, cfg)
    with_ = _score(adapted, images, go, held_images, rt, subset, lam, percentile)
    return BuildingScores(building, with_, without, int(fit.sum()), int(held.sum()))
