"""A search of z after Gen^-1 (an option of ours, off by default: ``features.refine_steps``).

Gen^-1 maps X to z in one pass; the search then moves each image's z by ``steps`` Adam steps (learning rate
``lr``) to lower that image's saliency-weighted R_s of eq. 7, ``sum(s ⊙ |X - Gen(z)|) / sum(s)``, and X' is
Gen(z*). It starts where Gen^-1 ends, so ``steps = 0`` is the paper's X' = Gen(Gen^-1(X)) exactly. This is
AnoGAN's search (the paper's ref. [5]) started from Gen^-1's answer rather than from noise, and on GONet's own
weighted residual; the paper uses Gen^-1 alone. docs/unsupervised.md has the probe that motivated it (on the
36-building world, 100 steps bring X' below PCA-10's residual in every fold, where Gen^-1 alone stays above).

Images are searched together: every image has its own z and the loss is a sum over images, so each z follows
the path it would follow alone (Adam is element-wise and Gen runs in eval mode). The search runs in float32
with gradients on z only (the networks' parameters never collect a gradient), also when it is called under
``torch.no_grad``, ``torch.inference_mode`` or bf16 autocast.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


def weighted_rs(x: Tensor, x_rec: Tensor, w_img: Tensor) -> Tensor:
    """Per image R_s = sum(s ⊙ |X - X'|) / sum(s) over the image (N,), with ``w_img`` the 1 x 1 x H x 1 rows."""
    r = (x.float() - x_rec.float()).abs() * w_img
    out: Tensor = r.flatten(1).sum(1) / (w_img.sum() * r.shape[1] * r.shape[3])
    return out


def refine_latent(generator: nn.Module, x: Tensor, z0: Tensor, w_img: Tensor, steps: int, lr: float) -> Tensor:
    """z* after ``steps`` Adam steps from ``z0`` on each image's weighted R_s of ``x`` against Gen(z).

    Args:
        generator: Gen, in eval mode.
        x: the images X (N x 3 x S x S in [-1, 1]).
        z0: Gen^-1(X) (N x nz).
        w_img: the saliency rows (1 x 1 x S x 1), as :class:`training.features.GONetBackbone` holds them.
        steps: Adam steps (0 returns ``z0``).
        lr: Adam's learning rate.

    Returns:
        z* (N x nz, float32, detached).

    Raises:
        ValueError: negative ``steps`` or a learning rate that is not positive.
    """
    if steps < 0 or lr <= 0:
        raise ValueError(f"refine needs steps >= 0 and lr > 0 (got {steps}, {lr})")
    if steps == 0:
        return z0.detach().float()
    with torch.inference_mode(False), torch.enable_grad(), torch.autocast(x.device.type, enabled=False):
        target = x.detach().float().clone()
        weights = w_img.detach().float().clone()
        z = z0.detach().float().clone().requires_grad_(True)
        opt = torch.optim.Adam([z], lr=lr)
        for _ in range(steps):
            loss = weighted_rs(target, generator(z), weights).sum()
            (grad,) = torch.autograd.grad(loss, [z])
            z.grad = grad
            opt.step()
    return z.detach()
