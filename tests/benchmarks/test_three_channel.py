"""The rewrites of the 3-channel layers that `bench_training --rewrites` times are exact: same outputs, same
gradients (to float32 rounding) as the layers themselves."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from benchmarks.three_channel import rewrite_report, s2d_conv, subpixel_deconv


@pytest.mark.parametrize("side", [8, 16])
def test_space_to_depth_is_the_strided_convolution(side: int) -> None:
    torch.manual_seed(1)
    conv = nn.Conv2d(3, 5, 4, 2, 1)
    x = torch.randn(2, 3, side, side, requires_grad=True)
    y = conv(x)
    g = torch.randn_like(y)
    y.backward(g)
    ref = (x.grad.clone(), conv.weight.grad.clone(), conv.bias.grad.clone())
    x.grad, conv.weight.grad, conv.bias.grad = None, None, None
    y2 = s2d_conv(x, conv.weight, conv.bias)
    assert y2.shape == y.shape
    torch.testing.assert_close(y2, y, rtol=1e-5, atol=1e-5)
    y2.backward(g)
    for got, want in zip((x.grad, conv.weight.grad, conv.bias.grad), ref, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("side", [4, 9])
def test_sub_pixel_is_the_strided_transposed_convolution(side: int) -> None:
    torch.manual_seed(2)
    deconv = nn.ConvTranspose2d(6, 3, 4, 2, 1)
    h = torch.randn(2, 6, side, side, requires_grad=True)
    y = deconv(h)
    g = torch.randn_like(y)
    y.backward(g)
    ref = (h.grad.clone(), deconv.weight.grad.clone(), deconv.bias.grad.clone())
    h.grad, deconv.weight.grad, deconv.bias.grad = None, None, None
    y2 = subpixel_deconv(h, deconv.weight, deconv.bias)
    assert y2.shape == y.shape == (2, 3, 2 * side, 2 * side)
    torch.testing.assert_close(y2, y, rtol=1e-5, atol=1e-5)
    y2.backward(g)
    for got, want in zip((h.grad, deconv.weight.grad, deconv.bias.grad), ref, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


def test_rewrite_report_times_both_layers() -> None:
    lines = rewrite_report(width=4, size=8, batch=2, reps=1, rounds=1)
    assert len(lines) == 3 and "Dis.conv.0" in lines[1] and "Gen.deconv.9" in lines[2]
    assert all("GFLOP/s" in line and "the rewrite x" in line for line in lines[1:])
