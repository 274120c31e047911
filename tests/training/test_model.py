"""Shapes of the GONet networks against the paper's Tables I-III and the reference code, traced through each
network's own ``forward`` with forward hooks."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
from torch import nn

from training.config import ModelConfig
from training.model import (
    Discriminator,
    FCHead,
    Generator,
    InverseGenerator,
    feature_shapes,
    from_model_output,
    to_model_input,
)

PAPER = ModelConfig()


def _traced(model: nn.Module, run: Callable[[], torch.Tensor], kinds: tuple[type[nn.Module], ...],
            ) -> list[tuple[str, tuple[int, ...]]]:
    """(layer type, output shape) of every layer of ``kinds`` that ``run()`` calls, in call order, through real
    forward hooks on the model's own ``forward``."""
    calls: list[tuple[str, tuple[int, ...]]] = []
    handles = [m.register_forward_hook(lambda mod, _i, out: calls.append((type(mod).__name__, tuple(out.shape[1:]))))
               for m in model.modules() if isinstance(m, kinds)]
    try:
        with torch.no_grad():
            run()
    finally:
        for h in handles:
            h.remove()
    return calls


def test_generator_matches_table1() -> None:
    torch.manual_seed(0)
    gen = Generator(PAPER).eval()
    z = torch.randn(2, 100)
    assert gen.fc.in_features == 100 and gen.fc.out_features == 8 * 8 * 512
    relu_in: list[float] = []
    first = next(m for m in gen.deconv if isinstance(m, nn.ConvTranspose2d))
    first.register_forward_pre_hook(lambda _m, args: relu_in.append(float(args[0].detach().min())))
    calls = _traced(gen, lambda: gen(z), (nn.Linear, nn.BatchNorm1d, nn.ConvTranspose2d, nn.BatchNorm2d))
    # FC to 8x8x512, then BN (the reference code's, after FC1), then four 4x4 stride-2 deconvolutions with BN on
    # all but the last
    assert calls == [("Linear", (8 * 8 * 512,)), ("BatchNorm1d", (8 * 8 * 512,)),
                     ("ConvTranspose2d", (256, 16, 16)), ("BatchNorm2d", (256, 16, 16)),
                     ("ConvTranspose2d", (128, 32, 32)), ("BatchNorm2d", (128, 32, 32)),
                     ("ConvTranspose2d", (64, 64, 64)), ("BatchNorm2d", (64, 64, 64)),
                     ("ConvTranspose2d", (3, 128, 128))]
    assert relu_in and relu_in[0] >= 0.0  # the 8x8 map goes through a ReLU before the first deconvolution
    for layer in gen.deconv:
        if isinstance(layer, nn.ConvTranspose2d):
            assert layer.kernel_size == (4, 4) and layer.stride == (2, 2)
    # linear output (reference code): the image reaches the negative half of [-1, 1], unbounded by tanh
    with torch.no_grad():
        out = gen(z * 50)
    assert out.shape == (2, 3, 128, 128) and not isinstance(list(gen.deconv)[-1], nn.ReLU | nn.Tanh)
    assert float(out.min()) < 0.0


def test_generator_tanh_output_is_bounded() -> None:
    torch.manual_seed(0)
    gen = Generator(ModelConfig(image_size=32, width=8, gen_output="tanh")).eval()
    out = gen(torch.randn(4, 100) * 50)
    assert out.abs().max() <= 1.0


def test_discriminator_matches_table2() -> None:
    torch.manual_seed(0)
    dis = Discriminator(PAPER).eval()
    x = torch.randn(2, 3, 128, 128)
    calls = _traced(dis, lambda: dis(x), (nn.Conv2d, nn.BatchNorm2d, nn.ELU, nn.Linear))
    # conv, ELU (no BN on the first), then conv, BN, ELU three times, then FC to 2
    assert [c[0] for c in calls] == ["Conv2d", "ELU"] + ["Conv2d", "BatchNorm2d", "ELU"] * 3 + ["Linear"]
    assert [shape for kind, shape in calls if kind == "Conv2d"] == [(64, 64, 64), (128, 32, 32), (256, 16, 16),
                                                                   (512, 8, 8)]
    assert calls[-1] == ("Linear", (2,))
    assert dis.features(x).shape == (2, 512, 8, 8)


def test_invgen_matches_table3() -> None:
    torch.manual_seed(0)
    inv = InverseGenerator(PAPER).eval()
    x = torch.randn(2, 3, 128, 128)
    calls = _traced(inv, lambda: inv(x), (nn.Conv2d, nn.BatchNorm2d, nn.ReLU, nn.ELU, nn.Linear))
    # the discriminator's convolutions with the reference code's ReLU, then a linear FC to z
    assert [c[0] for c in calls] == ["Conv2d", "ReLU"] + ["Conv2d", "BatchNorm2d", "ReLU"] * 3 + ["Linear"]
    assert [shape for kind, shape in calls if kind == "Conv2d"] == [(64, 64, 64), (128, 32, 32), (256, 16, 16),
                                                                   (512, 8, 8)]
    assert calls[-1] == ("Linear", (100,))
    elu = InverseGenerator(ModelConfig(image_size=32, width=8, invgen_activation="elu")).eval()
    kinds = [c[0] for c in _traced(elu, lambda: elu(torch.randn(1, 3, 32, 32)), (nn.ReLU, nn.ELU))]
    assert kinds == ["ELU"] * 4


def test_fchead_matches_fig5_and_reference_sizes() -> None:
    head = FCHead(PAPER, "RDF")
    assert head.maps["R"].in_features == 3 * 128 * 128
    assert head.maps["D"].in_features == 512 * 8 * 8
    assert head.maps["F"].in_features == 512 * 8 * 8
    assert head.combine.in_features == 3 and head.combine.out_features == 1
    feats = {k: torch.randn(5, *s) for k, s in feature_shapes(PAPER).items()}
    assert head(feats).shape == (5,)


@pytest.mark.parametrize("subset", ["R", "D", "F", "RD", "RF", "DF", "RDF", "FDR"])
def test_fchead_any_subset(subset: str) -> None:
    cfg = ModelConfig(image_size=32, width=8)
    head = FCHead(cfg, subset)
    assert set(head.maps) == set(subset) and head.combine.in_features == len(subset)
    assert head.subset == "".join(ch for ch in "RDF" if ch in subset)
    feats = {k: torch.randn(3, *s) for k, s in feature_shapes(cfg).items()}
    assert head(feats).shape == (3,)


def test_fchead_rejects_bad_subset() -> None:
    with pytest.raises(ValueError):
        FCHead(PAPER, "RX")
    with pytest.raises(ValueError):
        FCHead(PAPER, "")


def test_cpu_structure_halves_widths_at_64() -> None:
    cfg = ModelConfig(image_size=64, width=32)
    dis = Discriminator(cfg)
    assert dis.features(torch.randn(1, 3, 64, 64)).shape == (1, 256, 4, 4)
    assert Generator(cfg).eval()(torch.randn(2, 100)).shape == (2, 3, 64, 64)


def test_input_scaling_is_reference() -> None:
    x = torch.tensor([[[[0, 128, 255]]]], dtype=torch.uint8).expand(1, 3, 1, 3)
    y = to_model_input(x)
    assert torch.allclose(y[0, 0, 0], torch.tensor([-1.0, 0.0, 127 / 128]))
    assert torch.equal(from_model_output(y), x)
