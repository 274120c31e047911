"""The rewrites of the 3-channel layers that `bench_training --rewrites` times are exact: same outputs, same
gradients (to float32 rounding) as the layers themselves."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
from torch import Tensor, nn

from benchmarks.three_channel import rewrite_report, s2d_conv, subpixel_deconv


def _assert_same(layer: nn.Conv2d | nn.ConvTranspose2d, rewrite: Callable[[Tensor, Tensor, Tensor | None], Tensor],
                 x: Tensor) -> Tensor:
    """The rewrite's output and its three gradients (input, weight, bias) against the layer's; the output."""
    y = layer(x)
    g = torch.randn_like(y)
    y.backward(g)
    assert x.grad is not None and layer.weight.grad is not None and layer.bias is not None
    assert layer.bias.grad is not None
    ref = (x.grad.clone(), layer.weight.grad.clone(), layer.bias.grad.clone())
    x.grad, layer.weight.grad, layer.bias.grad = None, None, None
    y2 = rewrite(x, layer.weight, layer.bias)
    assert y2.shape == y.shape
    torch.testing.assert_close(y2, y, rtol=1e-5, atol=1e-5)
    y2.backward(g)
    for got, want in zip((x.grad, layer.weight.grad, layer.bias.grad), ref, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    return y2


@pytest.mark.parametrize("side", [8, 16])
def test_space_to_depth_is_the_strided_convolution(side: int) -> None:
    torch.manual_seed(1)
    y = _assert_same(nn.Conv2d(3, 5, 4, 2, 1), s2d_conv, torch.randn(2, 3, side, side, requires_grad=True))
    assert y.shape == (2, 5, side // 2, side // 2)


@pytest.mark.parametrize("side", [4, 9])
def test_sub_pixel_is_the_strided_transposed_convolution(side: int) -> None:
    torch.manual_seed(2)
    y = _assert_same(nn.ConvTranspose2d(6, 3, 4, 2, 1), subpixel_deconv,
                     torch.randn(2, 6, side, side, requires_grad=True))
    assert y.shape == (2, 3, 2 * side, 2 * side)


def test_rewrite_report_times_both_layers() -> None:
    lines = rewrite_report(width=4, size=8, batch=2, reps=1, rounds=1)
    assert len(lines) == 3 and "Dis.conv.0" in lines[1] and "Gen.deconv.9" in lines[2]
    assert all("GFLOP/s" in line and "the rewrite x" in line for line in lines[1:])
