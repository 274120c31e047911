"""GONet's features and anomaly score (the paper's eq. 3-8).

For an input X (in [-1, 1]), the inverse generator gives z = Gen^-1(X) and the generator X' = Gen(z). Then

* R = s_img ⊙ |X - X'|          (residual image, 3 x 128 x 128)
* D = s_feat ⊙ |f(X) - f(X')|    (feature residual, 512 x 8 x 8)
* F = f(X)                       (discriminator features, 512 x 8 x 8)

where f is the discriminator's last convolution and s the saliency weighting of eq. 7-8: rows in the bottom
``saliency_fraction`` of the image (the floor right in front of the robot; the bottom eighth by default, and
the matching bottom row of the 8 x 8 feature map) count ``saliency_weight`` times, all others once.
The scalar residuals are weighted means, R_s = sum(s ⊙ |X - X'|) / sum(s) (and D_s alike), and the
anomaly score of eq. 5 is A = (1 - lambda) R_s + lambda D_s; a frame is GO when A < a_th (eq. 6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from training.config import FeatureConfig, ModelConfig
from training.model import Discriminator, FCHead, Generator, InverseGenerator, to_model_input
from training.refine import refine_latent
from training.runtime import Runtime


def saliency_rows(height: int, cfg: FeatureConfig) -> Tensor:
    """Per-row weight (H,): ``saliency_weight`` on the bottom ``saliency_fraction`` of the rows, else 1."""
    w = torch.ones(height)
    n = round(cfg.saliency_fraction * height) if cfg.saliency_fraction > 0 else 0
    if cfg.saliency_fraction > 0:
        n = max(1, n)
    if n:
        w[height - n:] = cfg.saliency_weight
    return w


def weighted_mean(r: Tensor, w: Tensor) -> Tensor:
    """Per image (N,), sum(s ⊙ |.|) / sum(s) of a map ``r`` = s ⊙ |.| (N x C x H x W) already weighted by the rows
    ``w`` (1 x 1 x H x 1): R_s and D_s of eq. 7-8."""
    out: Tensor = r.flatten(1).sum(1) / (w.sum() * r.shape[1] * r.shape[3])
    return out


def weighted_rs(x: Tensor, x_rec: Tensor, w_img: Tensor) -> Tensor:
    """Per image (N,), R_s = sum(s ⊙ |X - X'|) / sum(s) for images N x 3 x S x S and the rows ``w_img``."""
    return weighted_mean((x - x_rec).abs().float() * w_img, w_img)


def networks_for(keep: str) -> tuple[str, ...]:
    """The networks the features in ``keep`` need, by attribute name: F = f(X) needs Dis once; R needs Gen^-1
    and Gen (no Dis); D needs Gen^-1, Gen and Dis twice (f(X) and f(X')).

    Raises:
        ValueError: ``keep`` is empty or names something other than R, D, F.
    """
    if not keep or any(ch not in "RDF" for ch in keep):
        raise ValueError(f"bad feature subset {keep!r}: use a non-empty subset of R, D, F")
    rec = ("invgen", "generator") if "R" in keep or "D" in keep else ()
    return rec + (("discriminator",) if "D" in keep or "F" in keep else ())


@dataclass(frozen=True)
class FeatureBatch:
    """Features of a batch (tensors on the computing device unless moved); None where not computed."""

    R: Tensor | None  # N x 3 x S x S, weighted |X - X'|
    D: Tensor | None  # N x C x s x s, weighted |f(X) - f(X')|
    F: Tensor | None  # N x C x s x s, f(X)
    R_s: Tensor | None  # N, weighted mean of |X - X'| (with R)
    D_s: Tensor | None  # N, weighted mean of |f(X) - f(X')| (with D)
    x_rec: Tensor | None  # N x 3 x S x S, X' in [-1, 1] (with R or D)

    def as_dict(self) -> dict[str, Tensor]:
        """The feature maps computed, by name."""
        return {k: v for k, v in (("R", self.R), ("D", self.D), ("F", self.F)) if v is not None}


class GONetBackbone(nn.Module):
    """Gen^-1 -> Gen -> Dis: X -> (R, D, F, R_s, D_s, X'). All three networks are used in eval mode.

    ``forward(x, keep)`` runs only the networks the features in ``keep`` need (:func:`networks_for`), so a
    variant that uses F alone never runs Gen^-1 or Gen, and one that uses R alone never runs Dis.
    """

    def __init__(self, generator: Generator, discriminator: Discriminator, invgen: InverseGenerator,
                 features: FeatureConfig) -> None:
        super().__init__()
        self.generator, self.discriminator, self.invgen = generator, discriminator, invgen
        self.feature_cfg = features
        mcfg: ModelConfig = generator.cfg
        self.register_buffer("w_img", saliency_rows(mcfg.image_size, features).view(1, 1, -1, 1), persistent=False)
        self.register_buffer("w_feat", saliency_rows(mcfg.feature_size, features).view(1, 1, -1, 1),
                             persistent=False)

    def networks(self, keep: str = "RDF") -> list[nn.Module]:
        """The networks ``forward(x, keep)`` runs."""
        return [getattr(self, name) for name in networks_for(keep)]

    def reconstruct(self, x: Tensor) -> Tensor:
        """X' = Gen(Gen^-1(X)); with ``features.refine_steps`` > 0, Gen(z*) after a search of z started at
        Gen^-1(X) (:func:`training.refine.refine_latent`, ours: the paper uses Gen^-1 alone)."""
        z = self.invgen(x)
        cfg = self.feature_cfg
        if cfg.refine_steps > 0:
            w_img: Tensor = self.w_img  # type: ignore[assignment]
            z = refine_latent(self.generator, x, z, lambda a, b: weighted_rs(a, b, w_img), cfg.refine_steps,
                              cfg.refine_lr)
        out: Tensor = self.generator(z)
        return out

    def forward(self, x: Tensor, keep: str = "RDF") -> FeatureBatch:
        """Features ``keep`` (a subset of ``RDF``) of ``x`` (N x 3 x S x S in [-1, 1]), and their scalars."""
        need = networks_for(keep)
        x_rec = self.reconstruct(x) if "generator" in need else None
        f_real = self.discriminator.features(x) if "discriminator" in need else None
        w_img: Tensor = self.w_img  # type: ignore[assignment]
        w_feat: Tensor = self.w_feat  # type: ignore[assignment]
        r = r_s = d = d_s = None
        if "R" in keep:
            assert x_rec is not None
            r = (x - x_rec).abs().float() * w_img
            r_s = weighted_mean(r, w_img)
        if "D" in keep:
            assert x_rec is not None and f_real is not None
            f_rec = self.discriminator.features(x_rec.to(x.dtype) if x_rec.dtype != x.dtype else x_rec)
            d = (f_real - f_rec).abs().float() * w_feat
            d_s = weighted_mean(d, w_feat)
        f = f_real.float() if "F" in keep and f_real is not None else None
        return FeatureBatch(R=r, D=d, F=f, R_s=r_s, D_s=d_s, x_rec=x_rec.float() if x_rec is not None else None)


def anomaly_score(r_s: Tensor | npt.NDArray[np.float64], d_s: Tensor | npt.NDArray[np.float64], lam: float,
                  subset: str = "RD") -> npt.NDArray[np.float64]:
    """A of eq. 5 from the scalar residuals: ``RD`` -> (1 - lam) R_s + lam D_s, ``R`` -> R_s, ``D`` -> D_s."""
    r = np.asarray(r_s.detach().cpu() if isinstance(r_s, Tensor) else r_s, dtype=np.float64)
    d = np.asarray(d_s.detach().cpu() if isinstance(d_s, Tensor) else d_s, dtype=np.float64)
    if subset == "R":
        return r
    if subset == "D":
        return d
    if subset == "RD":
        out: npt.NDArray[np.float64] = (1.0 - lam) * r + lam * d
        return out
    raise ValueError(f"unknown anomaly subset {subset!r}")


class FeatureStandardiser(nn.Module):
    """One building's calibration of the feature maps: (x - center) / scale, per unit of each map
    (:mod:`training.calibration` computes ``center`` and ``scale`` on the building's auto-positives)."""

    def __init__(self, center: dict[str, Tensor], scale: dict[str, Tensor]) -> None:
        super().__init__()
        if set(center) != set(scale) or not center or any(k not in "RDF" for k in center):
            raise ValueError(f"center and scale must name the same maps among R, D, F: {sorted(center)}, "
                             f"{sorted(scale)}")
        self.maps = "".join(k for k in "RDF" if k in center)
        for k in self.maps:
            if center[k].shape != scale[k].shape:
                raise ValueError(f"{k}: center {tuple(center[k].shape)} vs scale {tuple(scale[k].shape)}")
            self.register_buffer(f"center_{k}", center[k].float().clone())
            self.register_buffer(f"scale_{k}", scale[k].float().clone())

    def forward(self, feats: dict[str, Tensor]) -> dict[str, Tensor]:
        """The maps of ``feats`` (each N x C x H x W), standardised; maps this standardiser lacks are refused."""
        out = {}
        for k, v in feats.items():
            if k not in self.maps:
                raise ValueError(f"no calibration of feature {k!r} (calibrated: {self.maps})")
            center: Tensor = getattr(self, f"center_{k}")
            scale: Tensor = getattr(self, f"scale_{k}")
            out[k] = (v.float() - center) / scale
        return out


class GONetClassifier(nn.Module):
    """The near-unsupervised pipeline of one variant: image in [-1, 1] -> logit of GO (Fig. 5), computing only
    the features its head uses; with a ``standardiser`` (a calibrated variant) the head sees the building's
    standardised features."""

    def __init__(self, backbone: GONetBackbone, head: FCHead, standardiser: FeatureStandardiser | None = None) -> None:
        super().__init__()
        self.backbone, self.head, self.standardiser = backbone, head, standardiser

    def networks(self) -> list[nn.Module]:
        """The networks ``forward`` runs: those of the head's features, the standardiser if any, and the head."""
        extra = [self.standardiser] if self.standardiser is not None else []
        return [*self.backbone.networks(self.head.subset), *extra, self.head]

    def forward(self, x: Tensor) -> Tensor:
        feats = self.backbone(x, self.head.subset).as_dict()
        if self.standardiser is not None:
            feats = self.standardiser(feats)
        out: Tensor = self.head(feats)
        return out


@dataclass(frozen=True)
class ExtractedFeatures:
    """Features of a whole set, on the CPU (float32)."""

    feats: dict[str, Tensor]  # R, D, F: N x C x H x W
    r_s: npt.NDArray[np.float64]
    d_s: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.r_s.shape[0])


@torch.no_grad()
def extract_features(backbone: GONetBackbone, images_u8: Tensor, runtime: Runtime, batch_size: int = 100,
                     keep: str = "RDF") -> ExtractedFeatures:
    """Run the backbone over uint8 images (N x 3 x S x S) in batches; keep only the named feature maps."""
    backbone.eval()
    out: dict[str, list[Tensor]] = {k: [] for k in keep}
    rs, ds = [], []
    for start in range(0, images_u8.shape[0], batch_size):
        x = runtime.batch(to_model_input(images_u8[start:start + batch_size]))
        with runtime.autocast():
            fb = backbone(x)
        maps = fb.as_dict()
        assert fb.R_s is not None and fb.D_s is not None
        for k in keep:
            out[k].append(maps[k].float().cpu().contiguous())
        rs.append(fb.R_s.float().cpu())
        ds.append(fb.D_s.float().cpu())
    return ExtractedFeatures(
        feats={k: torch.cat(v) for k, v in out.items()},
        r_s=torch.cat(rs).double().numpy(), d_s=torch.cat(ds).double().numpy(),
    )


@torch.no_grad()
def reconstruct(backbone: GONetBackbone, images_u8: Tensor, runtime: Runtime) -> Tensor:
    """X' (:meth:`GONetBackbone.reconstruct`) for uint8 images, as float in [-1, 1] on the CPU."""
    backbone.eval()
    x = runtime.batch(to_model_input(images_u8))
    with runtime.autocast():
        rec = backbone.reconstruct(x)
    return rec.float().cpu()
