"""Score NO GO candidates with a trained run and write the ranked queue through :mod:`pipeline.curation.ranking`.

``anomaly``: the unsupervised anomaly score A = (1 - lambda) R_s + lambda D_s (eq. 5) of the run's GAN and
Gen^-1 (lambda and the saliency weights from the run's config), which need positives only and so exist before
any label. ``model``: P(NO GO) = 1 - P(GO) of an FC variant (default ``fc-RDF``), once one is trained. Higher
is more likely NO GO. The scorer's fingerprint is the sha256 of the checkpoint files it ran. The command is
``gonogo-train rank --model RUN --dataset DIR --order anomaly|model`` (:func:`rank_candidates`); the data layer
never imports this module.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch

from pipeline.curation.ranking import RankReport, candidate_pool, restore_seeded_order, write_ranking
from pipeline.dataset.images import load_frame_image
from schemas.layout import DatasetLayout, RunLayout
from schemas.progress import report_progress
from training.checkpoint import load_backbone
from training.data import images_to_tensor
from training.errors import CheckpointError
from training.features import anomaly_score
from training.inference import load_classifier
from training.model import to_model_input
from training.runtime import make_runtime

ANOMALY_VARIANT = "gan+invgen"


@dataclass(frozen=True)
class Scores:
    """One score per frame, and what computed them."""

    values: npt.NDArray[np.float64]
    order: str
    variant: str
    fingerprint: str


def checkpoints_fingerprint(paths: Sequence[Path]) -> str:
    """sha256 over the bytes of the checkpoint files (in the order given)."""
    h = hashlib.sha256()
    for p in paths:
        with p.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def score_candidates(run_dir: Path, layout: DatasetLayout, image_paths: Sequence[str], *, order: str,
                     variant: str | None = None, device: str | None = None, batch: int = 256) -> Scores:
    """Score frames (images relative to the dataset) with a run: see the module docstring.

    Raises:
        CheckpointError: the run lacks the GAN / Gen^-1 (anomaly) or the variant (model).
        DatasetError: an image is missing or outside the dataset.
    """
    run = RunLayout(Path(run_dir))
    values = np.empty(len(image_paths), np.float64)
    if order == "anomaly":
        for p in (run.gan_checkpoint, run.invgen_checkpoint):
            if not p.exists():
                raise CheckpointError(p, "missing: the anomaly ranking needs the run's GAN and Gen^-1",
                                      "run `gonogo-train gan` and `gonogo-train invgen` (positives only) first")
        backbone = load_backbone(run)
        cfg = backbone.invgen.train_config
        rt = make_runtime(device or "auto", cfg.precision)
        module = backbone.module
        rt.prepare(module)
        size, lam = module.generator.cfg.image_size, float(module.feature_cfg.lam)
        fingerprint = checkpoints_fingerprint([run.gan_checkpoint, run.invgen_checkpoint])
        used = ANOMALY_VARIANT
    elif order == "model":
        used = variant or "fc-RDF"
        clf = load_classifier(run.root, used, device=device)
        size = clf.image_size
        fingerprint = checkpoints_fingerprint([run.gan_checkpoint, run.invgen_checkpoint, run.checkpoint(used)])
    else:
        raise CheckpointError(order, "not a scoring order", "use anomaly or model")
    with report_progress(transient=True) as progress, torch.inference_mode():
        task = progress.add_task(f"scoring candidates ({order})", total=len(image_paths), info="")
        for start in range(0, len(image_paths), batch):
            imgs = images_to_tensor([load_frame_image(layout, p) for p in image_paths[start:start + batch]], size)
            if order == "anomaly":
                x = rt.batch(to_model_input(imgs))
                with rt.autocast():
                    fb = module(x, "RD")
                assert fb.R_s is not None and fb.D_s is not None
                a = anomaly_score(fb.R_s.float(), fb.D_s.float(), lam, "RD")
            else:
                a = 1.0 - clf.prob_from_tensor(imgs).double().numpy()
            values[start:start + len(imgs)] = a
            progress.advance(task, len(imgs))
    return Scores(values, order, used, fingerprint)


def rank_candidates(layout: DatasetLayout, order: str, model: Path | None, variant: str = "fc-RDF", *,
                    device: str | None = None) -> RankReport:
    """Order the train NO GO candidates: ``random`` (the seeded order back, no model) or by a run's score.

    Raises:
        CheckpointError: the run lacks what ``order`` scores with.
        SplitError: no split, or a stale one.
    """
    if order == "random" or model is None:
        return restore_seeded_order(layout)
    pool = candidate_pool(layout)
    scores = score_candidates(model, layout, pool.image_paths, order=order, variant=variant, device=device)
    return write_ranking(layout, pool, dict(zip(pool.frame_ids, scores.values.tolist(), strict=True)),
                         order=order, model=str(model), variant=scores.variant, fingerprint=scores.fingerprint)
