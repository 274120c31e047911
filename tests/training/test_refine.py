"""The search of z after Gen^-1 (training.refine, ``features.refine_steps``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from training.config import FeatureConfig, ModelConfig
from training.errors import ConfigError
from training.features import GONetBackbone, extract_features, weighted_rs
from training.model import Discriminator, Generator, InverseGenerator, to_model_input
from training.refine import refine_latent
from training.runtime import make_runtime


def _backbone(steps: int, lr: float = 0.05) -> GONetBackbone:
    torch.manual_seed(0)
    cfg = ModelConfig(image_size=32, width=8, nz=16)
    return GONetBackbone(Generator(cfg), Discriminator(cfg), InverseGenerator(cfg),
                         FeatureConfig(refine_steps=steps, refine_lr=lr)).eval()


def _frames(n: int, seed: int = 1) -> torch.Tensor:
    return torch.randint(0, 256, (n, 3, 32, 32), dtype=torch.uint8, generator=torch.Generator().manual_seed(seed))


def test_zero_steps_is_the_papers_reconstruction() -> None:
    bb = _backbone(0)
    x = to_model_input(_frames(3))
    with torch.no_grad():
        assert torch.equal(bb.reconstruct(x), bb.generator(bb.invgen(x)))


def test_the_search_lowers_every_images_residual_and_starts_from_invgen() -> None:
    bb, off = _backbone(30), _backbone(0)
    x = to_model_input(_frames(5))
    with torch.no_grad():
        z0 = off.invgen(x)
        before = weighted_rs(x, off.generator(z0), off.w_img)  # type: ignore[arg-type]
        fb, fb0 = bb(x, "R"), off(x, "R")
    assert fb.R_s is not None and fb0.R_s is not None
    assert torch.allclose(fb0.R_s, before, atol=1e-6)  # R_s of the backbone is the search's loss
    assert (fb.R_s < fb0.R_s).all(), (fb.R_s, fb0.R_s)
    # one step from z0 moves each coordinate by at most lr (Adam's first step is lr * g / (|g| + eps))
    step = (refine_latent(bb.generator, x, z0, lambda a, b: weighted_rs(a, b, bb.w_img), 1, 0.05)  # type: ignore[arg-type]
            - z0).abs()
    assert 0.025 < float(step.max()) <= 0.05 + 1e-6


def test_each_image_is_searched_as_it_would_be_alone() -> None:
    bb = _backbone(10)
    x = to_model_input(_frames(4))
    with torch.no_grad():
        together = bb(x, "R").R_s
        alone = torch.cat([bb(x[i:i + 1], "R").R_s for i in range(4)])  # type: ignore[misc]
    assert together is not None
    assert torch.allclose(together, alone, atol=1e-5)


def test_under_inference_mode_and_no_parameter_gradients() -> None:
    bb = _backbone(5)
    for p in bb.parameters():
        p.requires_grad_(True)
    x = to_model_input(_frames(2))
    with torch.inference_mode():
        rec = bb.reconstruct(x)
    assert rec.shape == x.shape and torch.isfinite(rec).all()
    assert all(p.grad is None for p in bb.parameters())
    ex = extract_features(bb, _frames(3), make_runtime("cpu", "fp32"), batch_size=2)
    with torch.no_grad():
        one = bb(to_model_input(_frames(3)))
    assert one.R_s is not None and np.allclose(ex.r_s, one.R_s.double().numpy(), atol=1e-5)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="refine_steps"):
        FeatureConfig(refine_steps=-1)
    with pytest.raises(ConfigError, match="refine_steps"):
        FeatureConfig(refine_lr=0.0)
    bb = _backbone(0)
    with pytest.raises(ValueError, match="steps >= 0"):
        refine_latent(bb.generator, torch.zeros(1, 3, 32, 32), torch.zeros(1, 16), lambda a, b: (a - b).abs(), -1, 0.1)
