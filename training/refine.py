"""A search of z after Gen^-1 (an option of ours, off by default: ``features.refine_steps``).

Gen^-1 maps X to z in one pass; the search then moves each image's z by ``steps`` Adam steps (learning rate
``lr``) to lower that image's residual, GONet's saliency-weighted R_s of eq. 7 as the backbone passes it
(:func:`training.features.weighted_rs`, ``sum(s ⊙ |X - Gen(z)|) / sum(s)``), and X' is
Gen(z*). It starts where Gen^-1 ends, so ``steps = 0`` is the paper's X' = Gen(Gen^-1(X)) exactly. This is
AnoGAN's search (the paper's ref. [5]) started from Gen^-1's answer rather than from noise, and on GONet's own
weighted residual; the paper uses Gen^-1 alone. docs/unsupervised.md has the probe that motivated it (on the
36-building world, 100 steps bring X' below PCA-10's residual in every fold, where Gen^-1 alone stays above) and
the validation runs that refused it at 50 steps (docs/crossval.md).

Images are searched together: every image has its own z and the loss is a sum over images, so each z follows
the path it would follow alone (Adam is element-wise and Gen runs in eval mode). The search runs in float32
with gradients on z only (the networks' parameters never collect a gradient), also when it is called under
``torch.no_grad``, ``torch.inference_mode`` or bf16 autocast.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn


def refine_latent(generator: nn.Module, x: Tensor, z0: Tensor, residual: Callable[[Tensor, Tensor], Tensor],
                  steps: int, lr: float) -> Tensor:
    """z* after ``steps`` Adam steps from ``z0`` on each image's ``residual(X, Gen(z))``.

    Args:
        generator: Gen, in eval mode.
        x: the images X (N x 3 x S x S in [-1, 1]).
        z0: Gen^-1(X) (N x nz).
        residual: per image (N,) loss of X against X' (:func:`training.features.weighted_rs`, GONet's R_s).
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
        z = z0.detach().float().clone().requires_grad_(True)
        opt = torch.optim.Adam([z], lr=lr)
        for _ in range(steps):
            loss = residual(target, generator(z)).sum()
            (grad,) = torch.autograd.grad(loss, [z])
            z.grad = grad
            opt.step()
    return z.detach()
