"""The AnoGAN baseline (the paper's ref. [5]): search z by back-propagation instead of Gen^-1.

For each test image X, z starts from a seeded N(0, 1) draw and is optimised with Adam for ``steps`` steps to
minimise eq. 2 with Gen and f (the discriminator's last convolution) fixed::

    L(z) = (1 - lambda) mean|X - Gen(z)| + lambda mean|f(X) - f(Gen(z))|

Then X' = Gen(z*) gives AnoGAN's own residuals, eq. 3-4 of the paper, **unweighted**: the residual loss
R_s = mean|X - X'| and the discrimination loss D_s = mean|f(X) - f(X')| (:func:`anogan_residuals`). GONet's
saliency weighting of the bottom rows (eq. 7-8) is GONet's, not the baseline's, so it is not applied here.
The anomaly score is eq. 5's: ``anogan-R`` uses R_s, ``anogan-D`` D_s, ``anogan-RD`` (1 - lambda) R_s +
lambda D_s. A frame is GO when A < a_th (eq. 6). Two thresholds are reported: a_th chosen as for our
unsupervised variant (a high percentile of A on training positives the GAN never saw, searched the same way;
the row's main figures) and the paper's fixed a_th = 0.17. One search serves the three variants (the search
does not depend on the score).

Images are searched in batches: every image has its own z and the loss is a sum over images, so each z
follows exactly the path it would follow alone (Adam is element-wise; Gen and Dis run in eval mode). The
search is slow by nature (``steps`` forward and backward passes through Gen and Dis per image), so the test
set can be replaced by a seeded, balanced subset; the steps and the number of images are in each row's notes.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from typing import cast

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from schemas.progress import report_progress
from training.baselines.common import BaselineInputs, BaselineOutcome, finish_variant
from training.baselines.errors import BaselineError
from training.checkpoint import Checkpoint, build_module, load_checkpoint, new_checkpoint, save_checkpoint
from training.classifier import GoNoGoClassifier
from training.data import LabeledSet, images_to_tensor
from training.errors import CheckpointError
from training.features import anomaly_score
from training.metrics import binary_metrics, percentile_threshold
from training.model import Discriminator, Generator, to_model_input
from training.runtime import Runtime
from training.throughput import Throughput

SUBSETS = ("R", "D", "RD")
PAPER_THRESHOLD = 0.17
RESIDUALS = "unweighted eq. 3-4"  # recorded in the checkpoint: thresholds chosen on other residuals are refused


@dataclass(frozen=True)
class AnoGANConfig:
    """The z search and the subsets it runs on."""

    steps: int = 500  # Adam steps per image (the paper's AnoGAN setting)
    lr: float = 0.05  # Adam learning rate of z
    lam: float = 0.1  # lambda of eq. 2 (search) and eq. 5 (score)
    batch_size: int = 32  # images searched together
    test_images: int = 0  # seeded, balanced subset of the test set; 0 = all of it
    threshold_images: int = 0  # seeded subset of the positives the GAN never saw, for the percentile a_th; 0 = all
    percentile: float = 95.0  # a_th = this percentile of A on those training positives
    paper_threshold: float = PAPER_THRESHOLD  # the paper's fixed a_th, reported alongside


@dataclass(frozen=True)
class SearchResult:
    """Scalar residuals of searched images, and how the search went."""

    r_s: npt.NDArray[np.float64]
    d_s: npt.NDArray[np.float64]
    final_loss: npt.NDArray[np.float64]
    seconds: float

    def __len__(self) -> int:
        return int(self.r_s.shape[0])


def _freeze(module: nn.Module, runtime: Runtime) -> nn.Module:
    runtime.prepare(module)
    module.eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def anogan_residuals(x: Tensor, x_rec: Tensor, f_x: Tensor, f_rec: Tensor) -> tuple[Tensor, Tensor]:
    """AnoGAN's residual and discrimination losses (the paper's eq. 3-4) per image, without any weighting.

    Args:
        x: the images X (N x 3 x S x S, in [-1, 1]).
        x_rec: Gen(z) for each image.
        f_x: f(X), the discriminator's last convolution of X.
        f_rec: f(Gen(z)).

    Returns:
        R_s = mean|X - Gen(z)| and D_s = mean|f(X) - f(Gen(z))|, each (N,) float32.
    """
    r = (x.float() - x_rec.float()).abs().flatten(1).mean(1)
    d = (f_x.float() - f_rec.float()).abs().flatten(1).mean(1)
    return r, d


def search_batch(gen: Generator, dis: Discriminator, x: Tensor, runtime: Runtime, cfg: AnoGANConfig,
                 seed: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Search z for a batch ``x`` (model input in [-1, 1], on the device); image ``i`` starts from the z drawn
    with seed ``seed + i``.

    Returns:
        z* (N x nz), R_s and D_s of Gen(z*) (:func:`anogan_residuals`, (N,) each) and the loss of eq. 2 at the
        last step's z (N,), on the CPU.
    """
    with torch.inference_mode(False), torch.enable_grad():
        x = x.detach().clone()
        # z_i ~ N(0, 1) seeded by the image's own index, so a batch searches exactly what single images would
        z0 = torch.stack([torch.randn(gen.cfg.nz, generator=torch.Generator().manual_seed(seed + i))
                          for i in range(x.shape[0])])
        z = z0.to(runtime.device).requires_grad_(True)
        opt = torch.optim.Adam([z], lr=cfg.lr)
        with torch.no_grad(), runtime.autocast():
            f_x = dis.features(x).float()
        per = torch.zeros(x.shape[0])
        for _ in range(cfg.steps):
            with runtime.autocast():
                x_rec = gen(z)
                f_rec = dis.features(x_rec)
            per_r, per_d = anogan_residuals(x, x_rec, f_x, f_rec)
            per_img = (1.0 - cfg.lam) * per_r + cfg.lam * per_d
            opt.zero_grad(set_to_none=True)
            per_img.sum().backward()  # type: ignore[no-untyped-call]
            opt.step()
            per = per_img.detach().cpu()
    z_star = z.detach()
    with torch.no_grad(), runtime.autocast():
        x_star = gen(z_star)
        f_star = dis.features(x_star)
    r_s, d_s = anogan_residuals(x, x_star, f_x, f_star)
    return z_star.cpu(), r_s.cpu(), d_s.cpu(), per


def search_images(gen: Generator, dis: Discriminator, images_u8: Tensor, runtime: Runtime, cfg: AnoGANConfig,
                  seed: int, what: str = "images") -> SearchResult:
    """Search z for every image (uint8 N x 3 x S x S), in batches, with a progress bar."""
    _freeze(gen, runtime)
    _freeze(dis, runtime)
    n = images_u8.shape[0]
    r_s = np.empty(n)
    d_s = np.empty(n)
    loss = np.empty(n)
    t0 = time.perf_counter()
    with report_progress() as progress:
        task = progress.add_task(f"AnoGAN z search ({cfg.steps} steps) on {what}", total=n, info="")
        for start in range(0, n, cfg.batch_size):
            x = runtime.batch(to_model_input(images_u8[start:start + cfg.batch_size]))
            _, r, d, per = search_batch(gen, dis, x, runtime, cfg, seed + start)
            stop = start + x.shape[0]
            r_s[start:stop], d_s[start:stop], loss[start:stop] = r.double().numpy(), d.double().numpy(), \
                per.double().numpy()
            rate = stop / max(time.perf_counter() - t0, 1e-9)
            progress.update(task, completed=stop, info=f"{rate * cfg.steps:.0f} image-steps/s")
    return SearchResult(r_s=r_s, d_s=d_s, final_loss=loss, seconds=time.perf_counter() - t0)


def balanced_subset(go: Tensor, n: int, seed: int) -> list[int]:
    """A seeded subset of ``n`` indices with as many GO as NO GO as the set allows (all when ``n`` <= 0 or
    ``n`` >= the set)."""
    total = int(go.shape[0])
    if n <= 0 or n >= total:
        return list(range(total))
    rng = np.random.default_rng(seed)
    pos = np.flatnonzero(go.numpy())
    neg = np.flatnonzero(~go.numpy())
    n_pos = min(pos.size, max(n // 2, n - neg.size))
    n_neg = min(neg.size, n - n_pos)
    pick = np.concatenate([rng.choice(pos, n_pos, replace=False), rng.choice(neg, n_neg, replace=False)])
    return sorted(int(i) for i in pick)


def positives_subset(train: LabeledSet, n: int, seed: int, unseen: frozenset[str]) -> list[int]:
    """A seeded subset of ``n`` training positives (GO frames) among those in ``unseen`` (the frames the GAN never
    trained on); all of those when ``n`` <= 0."""
    idx = np.flatnonzero(train.go.numpy() & np.array([f in unseen for f in train.frame_ids], dtype=bool))
    if 0 < n < idx.size:
        idx = np.sort(np.random.default_rng(seed + 1).choice(idx, n, replace=False))
    return [int(i) for i in idx]


def _resized(s: LabeledSet, size: int) -> LabeledSet:
    """The set with its images at the GAN's input side (area interpolation, as :mod:`training.data` loads)."""
    if s.images.shape[-1] == size:
        return s
    return replace(s, images=images_to_tensor(s.images.permute(0, 2, 3, 1).numpy(), size))


def build_classifier(gen: Generator, dis: Discriminator, cfg: AnoGANConfig, subset: str, threshold: float,
                     scale: float, runtime: Runtime, seed: int = 0) -> GoNoGoClassifier:
    """AnoGAN as a classifier: P(GO) = sigmoid((a_th - A) / scale), 0.5 exactly at a_th (slow: a z search
    per call)."""
    _freeze(gen, runtime)
    _freeze(dis, runtime)
    scale = max(float(scale), 1e-6)

    def forward(x: Tensor) -> Tensor:
        _, r, d, _ = search_batch(gen, dis, x, runtime, cfg, seed)
        a = torch.from_numpy(anomaly_score(r, d, cfg.lam, subset)).float()
        return torch.sigmoid((threshold - a) / scale)

    return GoNoGoClassifier(f"anogan-{subset}", forward, [gen, dis], gen.cfg.image_size, runtime)


def train_anogan(inputs: BaselineInputs, cfg: AnoGANConfig, subsets: tuple[str, ...] = SUBSETS,
                 ) -> list[BaselineOutcome]:
    """Run the AnoGAN baseline on a run's GAN and write ``anogan-R``, ``anogan-D``, ``anogan-RD``.

    Raises:
        CheckpointError: the run has no GAN checkpoint.
        CheckpointError: the run's GAN records no positives kept out of its pool (an older run).
        BaselineError: no training positives kept out of the GAN's pool, or no test images.
    """
    t0 = time.perf_counter()
    gan = load_checkpoint(inputs.run.gan_checkpoint, "gan")
    gen = cast(Generator, build_module(gan, "generator"))
    dis = cast(Discriminator, build_module(gan, "discriminator"))
    test_idx = balanced_subset(inputs.test.go, cfg.test_images, inputs.seed)
    unseen = gan.extra.get("threshold_ids")
    if unseen is None:
        raise CheckpointError(inputs.run.gan_checkpoint, "records no train positives kept out of its pool for a_th "
                              "(an older run)", "re-run `gonogo-train all --restart`")
    pos_idx = positives_subset(inputs.train, cfg.threshold_images, inputs.seed, frozenset(unseen))
    if not pos_idx or not test_idx:
        raise BaselineError("labeled sets", "AnoGAN needs training positives the GAN never saw and test images",
                            "re-run `gonogo-data sets`")
    size = gen.cfg.image_size
    test = _resized(inputs.test.subset(test_idx), size)
    train_pos = _resized(inputs.train.subset(pos_idx), size)
    rt = inputs.runtime
    th_search = search_images(gen, dis, train_pos.images, rt, cfg, inputs.seed + 7919,
                              f"{len(train_pos)} training positives the GAN never saw")
    test_search = search_images(gen, dis, test.images, rt, cfg, inputs.seed, f"{len(test)} test images")
    # frame rate: images per second of the full search, batched (the run above) and for one image alone
    hz_batched = len(test) / max(test_search.seconds, 1e-9)
    one = search_images(gen, dis, test.images[:1], rt, cfg, inputs.seed, "1 image (timing)")
    hz_batch1 = 1.0 / max(one.seconds, 1e-9)
    go = test.go.numpy()
    outcomes: list[BaselineOutcome] = []
    speed = Throughput(hz_batch1=hz_batch1, hz_batched=hz_batched, peak_mem_mb=math.nan)
    for subset in subsets:
        variant = f"anogan-{subset}"
        a_train = anomaly_score(th_search.r_s, th_search.d_s, cfg.lam, subset)
        a_test = anomaly_score(test_search.r_s, test_search.d_s, cfg.lam, subset)
        a_th = percentile_threshold(a_train, cfg.percentile)
        scale = float(np.std(a_train)) or 1.0
        paper = binary_metrics(go, a_test < cfg.paper_threshold)
        subset_note = "" if len(test) == len(inputs.test) else \
            f" (a seeded, balanced subset of the {len(inputs.test)} test images)"
        notes = [
            f"z search: {cfg.steps} Adam steps (lr {cfg.lr}) per image on {len(test)} test images{subset_note}",
            f"a_th = {a_th:.4f} = {cfg.percentile:g}th percentile of A on {len(train_pos)} training positives kept "
            "out of the GAN's pool",
            f"with the paper's a_th = {cfg.paper_threshold:g}: accuracy {paper.accuracy:.3f}",
            "Hz = images per second of the full z search (no feed-forward pipeline); memory not measured",
        ]
        ckpt = new_checkpoint("anogan", inputs.config)
        ckpt.step, ckpt.done = cfg.steps, True
        ckpt.modules = {}  # AnoGAN has no weights of its own: it searches z on the run's GAN
        ckpt.extra = {"variant": variant, "subset": subset, "gan_token": gan.token, "anogan": asdict(cfg),
                      "threshold": a_th, "paper_threshold": cfg.paper_threshold, "scale": scale,
                      "residuals": RESIDUALS}
        save_checkpoint(inputs.run.checkpoint(variant), ckpt)
        score = {"R": "R_s", "D": "D_s", "RD": "(1 - lambda) R_s + lambda D_s"}[subset]
        summary = (f"The AnoGAN baseline of Table IV (the paper's ref. [5]), score {score}: for each image, z is "
                   f"searched by back-propagation ({cfg.steps} Adam steps, Gen and f fixed) to minimise eq. 2, "
                   "R_s and D_s are AnoGAN's unweighted residual and discrimination losses (eq. 3-4, without "
                   "GONet's saliency weighting), and the frame is GO when A(X) < a_th. No negatives are used.")
        stages = (f"- GAN: the run's DCGAN (`gan/checkpoint.pt`, {gan.step} steps).\n"
                  f"- z search: {cfg.steps} Adam steps, lr {cfg.lr}, lambda {cfg.lam}, batches of {cfg.batch_size} "
                  f"(each image keeps its own z), {rt.description}.\n"
                  f"- Threshold: a_th = {a_th:.4f}, the {cfg.percentile:g}th percentile of A on {len(train_pos)} "
                  f"training positives kept out of the GAN's pool, searched the same way.")
        extra_md = (f"With the paper's fixed a_th = {cfg.paper_threshold:g}: accuracy {paper.accuracy:.4f}, "
                    f"recall GO {paper.recall_go:.4f}, recall NO GO {paper.recall_no_go:.4f}. Scored on "
                    f"{len(test)} test images{subset_note}.")
        path, row, card = finish_variant(
            inputs, variant, a_test < a_th, -a_test, speed, notes, test=test, summary=summary, stages=stages,
            extra_metrics=extra_md, extra_tags=["anogan"],
            threshold=a_th,
            threshold_source=f"{cfg.percentile:g}th percentile of A on training positives kept out of the GAN's pool",
            paper_threshold={"a_th": cfg.paper_threshold, "accuracy": paper.accuracy, "precision": paper.precision,
                             "recall": paper.recall, "f1": paper.f1, "recall_go": paper.recall_go,
                             "recall_no_go": paper.recall_no_go},
            anogan=asdict(cfg), test_frame_ids=list(test.frame_ids), n_threshold_positives=len(train_pos),
            mean_A_go=float(a_test[go].mean()) if go.any() else None,
            mean_A_no_go=float(a_test[~go].mean()) if (~go).any() else None,
            mean_final_loss=float(test_search.final_loss.mean()),
            search_seconds=test_search.seconds + th_search.seconds)
        outcomes.append(BaselineOutcome(variant, row, path, inputs.run.checkpoint(variant), card, (),
                                        time.perf_counter() - t0))
    return outcomes


def load_anogan(run_gan: Checkpoint, ckpt: Checkpoint, runtime: Runtime) -> GoNoGoClassifier:
    """Rebuild an AnoGAN variant from its checkpoint and the run's GAN checkpoint.

    Raises:
        BaselineError: the run's GAN is not the one the threshold was chosen on.
    """
    if ckpt.extra.get("residuals") != RESIDUALS:
        raise BaselineError(str(ckpt.extra.get("variant", "anogan")),
                            "its threshold was chosen on saliency-weighted residuals (an older version)",
                            "re-run `gonogo-train ablation --retrain --variants anogan-R,anogan-D,anogan-RD`")
    if ckpt.extra.get("gan_token") != run_gan.token:
        raise BaselineError(str(ckpt.extra.get("variant", "anogan")), "its threshold was chosen on another GAN",
                            "re-run `gonogo-train ablation --retrain`")
    gen = cast(Generator, build_module(run_gan, "generator"))
    dis = cast(Discriminator, build_module(run_gan, "discriminator"))
    cfg = AnoGANConfig(**ckpt.extra["anogan"])
    return build_classifier(gen, dis, cfg, str(ckpt.extra["subset"]), float(ckpt.extra["threshold"]),
                            float(ckpt.extra["scale"]), runtime)
