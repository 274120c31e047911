"""Trivial reconstructors, the baselines a reviewer tries first against GONet's unsupervised variants.

GONet's unsupervised score rests on X' = Gen(Gen^-1(X)) reproducing the GO views the GAN learnt. Three
reconstructors that need no network say how much of that a plain model of the same images already gives:

* ``recon-mean``: X' is the per-pixel mean of the GO images (every frame gets the same average view);
* ``recon-pca``: X' is the projection of X on the first k principal components of the GO images (about their
  mean); k is chosen on the validation buildings (:func:`choose_k`), never on the test one;
* ``recon-nn``: X' is the nearest GO image (Euclidean distance of the [-1, 1] pixels).

They are fitted on the images the GAN trains on (the train split's auto-positives of the GAN pool) and scored
with the same saliency-weighted R_s as GONet's R (eq. 7, :func:`weighted_residual`) and the same a_th rule: the
``eval.unsup_percentile`` percentile of R_s on the train positives kept out of the pool (or the paper's fixed
a_th). They have no discriminator, so their score is R_s alone (GONet's ``unsup-R`` is the row to read them
against; ``unsup-RD`` adds D_s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from training.config import FeatureConfig
from training.features import saliency_rows, weighted_rs
from training.metrics import auroc
from training.model import to_model_input

PCA_KS = (1, 2, 5, 10, 20, 50, 100)  # the k tried on the validation buildings
CHUNK = 256  # images per chunk when reconstructing (bounds memory)


def weighted_residual(x: Tensor, x_rec: Tensor, cfg: FeatureConfig) -> Tensor:
    """Per image, the saliency-weighted mean |x - x_rec| (R_s of eq. 7) of N x 3 x S x S images in [-1, 1]."""
    return weighted_rs(x, x_rec, saliency_rows(x.shape[2], cfg).view(1, 1, -1, 1).to(x.dtype))


class Reconstructor:
    """Fit on uint8 N x 3 x S x S GO images; ``reconstruct`` gives X' in [-1, 1] for any such images."""

    name = "reconstructor"

    def fit(self, images_u8: Tensor) -> Reconstructor:
        raise NotImplementedError

    def reconstruct(self, images_u8: Tensor) -> Tensor:
        raise NotImplementedError

    def residuals(self, images_u8: Tensor, cfg: FeatureConfig) -> npt.NDArray[np.float64]:
        """R_s of each image against its reconstruction, in chunks."""
        out = []
        with torch.no_grad():
            for start in range(0, int(images_u8.shape[0]), CHUNK):
                chunk = images_u8[start:start + CHUNK]
                out.append(weighted_residual(to_model_input(chunk), self.reconstruct(chunk), cfg))
        if not out:
            return np.empty(0, np.float64)
        arr: npt.NDArray[np.float64] = torch.cat(out).double().numpy()
        return arr

    def residual_maps(self, images_u8: Tensor, cfg: FeatureConfig) -> Tensor:
        """The saliency-weighted residual map |X - X'| w of each image (N x 3 x S x S, float32), in chunks: the
        maps whose weighted mean is R_s (read against a building's own GO views by :mod:`training.own_maps`)."""
        out = []
        with torch.no_grad():
            for start in range(0, int(images_u8.shape[0]), CHUNK):
                chunk = images_u8[start:start + CHUNK]
                x = to_model_input(chunk)
                w = saliency_rows(x.shape[2], cfg).view(1, 1, -1, 1).to(x.dtype)
                out.append(((x - self.reconstruct(chunk)).abs() * w).float())
        return torch.cat(out) if out else torch.empty(0)


def _flat(images_u8: Tensor) -> Tensor:
    return to_model_input(images_u8).flatten(1)


def _check(images_u8: Tensor, at_least: int = 1) -> None:
    if images_u8.ndim != 4 or images_u8.shape[1] != 3 or images_u8.dtype != torch.uint8:
        raise ValueError(f"expected uint8 N x 3 x S x S, got {tuple(images_u8.shape)} {images_u8.dtype}")
    if images_u8.shape[0] < at_least:
        raise ValueError(f"need at least {at_least} image(s) to fit, got {images_u8.shape[0]}")


class MeanImage(Reconstructor):
    """X' = the per-pixel mean of the fitted images."""

    name = "recon-mean"

    def __init__(self) -> None:
        self.mean: Tensor | None = None

    def fit(self, images_u8: Tensor) -> MeanImage:
        _check(images_u8)
        self.mean = to_model_input(images_u8).mean(0, keepdim=True)
        return self

    def reconstruct(self, images_u8: Tensor) -> Tensor:
        if self.mean is None:
            raise RuntimeError("fit first")
        return self.mean.expand(images_u8.shape[0], -1, -1, -1)


class PCA(Reconstructor):
    """X' = M + (X - M) V_k V_k^T, V_k the first ``k`` principal directions of the fitted images."""

    name = "recon-pca"

    def __init__(self, k: int) -> None:
        if k < 1:
            raise ValueError(f"k = {k}: need at least one component")
        self.k = k
        self.mean: Tensor | None = None
        self.components: Tensor | None = None  # k x D
        self.shape: tuple[int, ...] = ()

    def fit(self, images_u8: Tensor) -> PCA:
        _check(images_u8, 2)
        self.fit_basis(images_u8, self.k)
        return self

    def fit_basis(self, images_u8: Tensor, k_max: int) -> None:
        """Fit the first ``k_max`` components (then :meth:`with_k` gives any k up to it without refitting)."""
        x = _flat(images_u8).double()
        self.shape = tuple(images_u8.shape[1:])
        self.mean = x.mean(0, keepdim=True)
        xc = x - self.mean
        # the components from the N x N Gram matrix (N images, D = 3 S^2 pixels, N < D usually)
        n = xc.shape[0]
        if n <= xc.shape[1]:
            evals, evecs = torch.linalg.eigh(xc @ xc.T)
            order = torch.argsort(evals, descending=True)[:min(k_max, n - 1)]
            keep = evals[order] > evals.max() * 1e-10
            order = order[keep]
            comps = (xc.T @ evecs[:, order]) / evals[order].sqrt()
            self.components = comps.T.float()
        else:
            _, _, vh = torch.linalg.svd(xc, full_matrices=False)
            self.components = vh[:k_max].float()
        self.mean = self.mean.float()

    def with_k(self, k: int) -> PCA:
        """The same fit with the first ``k`` components."""
        if self.components is None or self.mean is None:
            raise RuntimeError("fit first")
        out = PCA(k)
        out.mean, out.components, out.shape = self.mean, self.components[:k], self.shape
        return out

    @property
    def n_components(self) -> int:
        return 0 if self.components is None else int(self.components.shape[0])

    def reconstruct(self, images_u8: Tensor) -> Tensor:
        if self.components is None or self.mean is None:
            raise RuntimeError("fit first")
        xc = _flat(images_u8) - self.mean
        rec = self.mean + (xc @ self.components.T) @ self.components
        return rec.view(images_u8.shape[0], *images_u8.shape[1:])


class NearestFrame(Reconstructor):
    """X' = the fitted image nearest to X (Euclidean distance of the [-1, 1] pixels)."""

    name = "recon-nn"

    def __init__(self) -> None:
        self.bank: Tensor | None = None  # N x D float
        self.norms: Tensor | None = None
        self.shape: tuple[int, ...] = ()

    def fit(self, images_u8: Tensor) -> NearestFrame:
        _check(images_u8)
        self.bank = _flat(images_u8)
        self.norms = (self.bank * self.bank).sum(1)
        self.shape = tuple(images_u8.shape[1:])
        return self

    def nearest(self, images_u8: Tensor) -> Tensor:
        """Index of the nearest fitted image for each image."""
        if self.bank is None or self.norms is None:
            raise RuntimeError("fit first")
        q = _flat(images_u8)
        # |q - b|^2 = |q|^2 - 2 q.b + |b|^2; |q|^2 is the same for every b
        return (self.norms.view(1, -1) - 2.0 * (q @ self.bank.T)).argmin(1)

    def reconstruct(self, images_u8: Tensor) -> Tensor:
        assert self.bank is not None
        return self.bank[self.nearest(images_u8)].view(images_u8.shape[0], *self.shape)


@dataclass(frozen=True)
class KChoice:
    """PCA's k chosen on the validation buildings: the AUROC of -R_s for each k tried, and the pick."""

    k: int
    val_auroc: dict[int, float | None]

    def line(self) -> str:
        tried = ", ".join(f"{k}: {'n/a' if a is None else f'{a:.3f}'}" for k, a in self.val_auroc.items())
        return f"k = {self.k} chosen on the validation buildings by the AUROC of -R_s ({tried})"


def choose_k(fitted: PCA, val_images_u8: Tensor, val_go: npt.NDArray[np.bool_], cfg: FeatureConfig,
             ks: Sequence[int] = PCA_KS) -> KChoice:
    """The k (of ``ks``, at most the fitted components) whose R_s ranks the validation frames best (AUROC of
    -R_s, GO the positive class); the smallest k on a tie; the largest fitted k where no AUROC is defined."""
    tried: dict[int, float | None] = {}
    for k in ks:
        if k > fitted.n_components:
            continue
        tried[k] = auroc(val_go, -fitted.with_k(k).residuals(val_images_u8, cfg))
    if not tried:
        return KChoice(fitted.n_components, {})
    defined = {k: a for k, a in tried.items() if a is not None}
    if not defined:
        return KChoice(max(tried), tried)
    best = max(defined.values())
    return KChoice(min(k for k, a in defined.items() if a == best), tried)
