"""The two 3-channel convolutions of the DCGAN step, and two exact rewrites of them that oneDNN might run faster.

`--layers` of ``bench_training`` found the layers that read or write 3 channels (Dis.conv.0, 3 -> w, and
Gen's last deconvolution, w -> 3; both 4x4, stride 2, padding 1) at about a third of the float32 roof, against
73-84 % for the wide layers. Two rewrites give the same outputs and gradients with more channels a kernel:

- **space-to-depth** (:func:`s2d_conv`): pad the image by one pixel, fold each 2x2 block into channels
  (``pixel_unshuffle``: 3 -> 12 channels at half the side) and run a 2x2 convolution of stride 1 with the
  weights rearranged (:func:`s2d_weight`). The same operations as the 4x4, stride-2 convolution.
- **sub-pixel** (:func:`subpixel_deconv`): a stride-2 transposed convolution is four stride-1 convolutions, one
  per output phase; one 3x3 convolution to 4 x 3 channels holds all four (each phase uses 2 x 2 of its taps, the
  rest are zero) and ``pixel_shuffle`` puts the phases in place. 9/4 of the operations, in wider kernels.

:func:`rewrite_report` times each layer and its rewrite (forward and both gradients, channels_last, one call
each in turn) and prints the ratio; ``tests/benchmarks`` check that the rewrites are exact.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def s2d_weight(w: Tensor) -> Tensor:
    """A 4x4 convolution's weights (O x C x 4 x 4) as the 2x2 weights over the space-to-depth input
    (O x 4C x 2 x 2): ``W'[o, 4c + 2i + j, a, b] = W[o, c, 2a + i, 2b + j]``, ``pixel_unshuffle``'s channel order."""
    o, c = w.shape[:2]
    return w.reshape(o, c, 2, 2, 2, 2).permute(0, 1, 3, 5, 2, 4).reshape(o, c * 4, 2, 2)


def s2d_conv(x: Tensor, w: Tensor, b: Tensor | None) -> Tensor:
    """``conv2d(x, w, b, stride=2, padding=1)`` for a 4x4 ``w`` and an even side, by space-to-depth."""
    return F.conv2d(F.pixel_unshuffle(F.pad(x, (1, 1, 1, 1)), 2), s2d_weight(w), b)


def subpixel_weight(w: Tensor) -> Tensor:
    """A 4x4, stride-2, padding-1 transposed convolution's weights (Cin x Cout x 4 x 4) as a 3x3 convolution's
    (4 Cout x Cin x 3 x 3) over the input padded by one: output channel ``4k + 2a + b`` is phase (a, b) of
    channel k. Output row ``2y + a`` takes input row ``y + t - 1`` through kernel row ``2 (1 - t) + a + 1``."""
    cin, cout = w.shape[:2]
    out = w.new_zeros(cout * 4, cin, 3, 3)
    chans = torch.arange(cout) * 4
    for a in range(2):
        for b in range(2):
            for t in range(3):
                ka = 2 * (1 - t) + a + 1
                for u in range(3):
                    kb = 2 * (1 - u) + b + 1
                    if 0 <= ka <= 3 and 0 <= kb <= 3:
                        out[chans + 2 * a + b, :, t, u] = w[:, :, ka, kb].t()
    return out


def subpixel_deconv(h: Tensor, w: Tensor, b: Tensor | None) -> Tensor:
    """``conv_transpose2d(h, w, b, stride=2, padding=1)`` for a 4x4 ``w``, by one 3x3 convolution and
    ``pixel_shuffle``."""
    bias = None if b is None else b.repeat_interleave(4)
    return F.pixel_shuffle(F.conv2d(F.pad(h, (1, 1, 1, 1)), subpixel_weight(w), bias), 2)


def _seconds(fn: Callable[[], None], reps: int) -> float:
    fn()
    c0 = time.process_time()
    for _ in range(reps):
        fn()
    return (time.process_time() - c0) / reps


def _pair(layer: nn.Conv2d | nn.ConvTranspose2d, rewrite: Callable[[Tensor, Tensor, Tensor | None], Tensor],
          x: Tensor, reps: int, rounds: int) -> tuple[float, float]:
    """Median seconds of (the layer, its rewrite): forward, input and weight gradients, interleaved."""
    g = torch.randn_like(layer(x))

    def base() -> None:
        layer.zero_grad(set_to_none=True)
        x.grad = None
        layer(x).backward(g)  # type: ignore[no-untyped-call]

    def alt() -> None:
        layer.zero_grad(set_to_none=True)
        x.grad = None
        rewrite(x, layer.weight, layer.bias).backward(g)  # type: ignore[no-untyped-call]

    times: list[tuple[float, float]] = [(_seconds(base, reps), _seconds(alt, reps)) for _ in range(rounds)]
    bs, als = sorted(t[0] for t in times), sorted(t[1] for t in times)
    return bs[len(bs) // 2], als[len(als) // 2]


def rewrite_report(width: int = 32, size: int = 64, batch: int = 100, reps: int = 5, rounds: int = 3) -> list[str]:
    """Lines: each 3-channel layer of the cpu profile's DCGAN (``width``, ``size`` px) against its exact rewrite,
    its nominal operations' rate (those of the layer itself, 2 x MACs x 3 for forward and both gradients)."""
    torch.manual_seed(0)
    cl = torch.channels_last
    conv = nn.Conv2d(3, width, 4, 2, 1).to(memory_format=cl)  # type: ignore[call-overload]
    deconv = nn.ConvTranspose2d(width, 3, 4, 2, 1).to(memory_format=cl)  # type: ignore[call-overload]
    img = torch.randn(batch, 3, size, size).contiguous(memory_format=cl).requires_grad_(True)
    feat = torch.randn(batch, width, size // 2, size // 2).contiguous(memory_format=cl).requires_grad_(True)
    flops = 2.0 * 3 * 16 * width * (size // 2) ** 2 * batch * 3
    lines = [f"the 3-channel layers and their exact rewrites ({size} px, width {width}, batch {batch}, "
             f"{torch.get_num_threads()} thread(s), channels_last, forward + both gradients):"]
    for name, layer, rewrite, x in (("Dis.conv.0 / space-to-depth", conv, s2d_conv, img),
                                    ("Gen.deconv.9 / sub-pixel", deconv, subpixel_deconv, feat)):
        tb, ta = _pair(layer, rewrite, x, reps, rounds)
        lines.append(f"  {name:<28}: {1e3 * tb:6.1f} ms ({flops / tb / 1e9:5.1f} GFLOP/s) against "
                     f"{1e3 * ta:6.1f} ms ({flops / ta / 1e9:5.1f}): the rewrite x{tb / ta:.2f}")
    return lines
