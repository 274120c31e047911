"""One DCGAN step (eq. 1) and one Gen^-1 step (eq. 2), built once and run for every batch: the fast path.

The maths is that of the stages' original steps: Dis is updated on a real and a generated batch (two passes,
one per batch, as its batch-norm statistics are per batch), then Gen on a second pass of the same fakes through
the *updated* Dis. That second pass stays: with one pass, Gen's gradient would come from Dis before its update
(simultaneous gradient descent, another algorithm), so the alternating update of eq. 1 needs both.

What is faster, with the same maths (equal within float32 rounding, ``tests/training/test_gan_step.py``):

* Adam as one fused kernel over all parameters (``fused=True`` where the build has it on the device, else the
  multi-tensor ``foreach`` form) instead of one small loop per parameter;
* channels_last tensors where the convolution library is faster with them (``channels_last``; measured per
  machine by ``benchmarks/bench_training``);
* no weight gradients of Dis in Gen's pass: the original step computed them and threw them away (Dis's next
  update starts from cleared gradients), so only the gradient through Dis to the fakes is computed there;
* the losses' and accuracy's scalars returned as one tensor read once per step (no extra synchronisation);
* optionally ``torch.compile`` of the networks (``compile``): where it compiles (a C++ compiler is needed on
  CPU), the first steps pay for the compilation.

The images arrive as uint8 batches (the pool is held as uint8, a quarter of float32's memory) and become
floats in [-1, 1] here, in the step.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from training.model import Discriminator, Generator, InverseGenerator, to_model_input
from training.runtime import Runtime


def make_adam(params: Iterable[nn.Parameter], lr: float, beta1: float, device: torch.device,
              fused: bool = True) -> torch.optim.Adam:
    """Adam (betas ``(beta1, 0.999)``), fused where the build supports it on ``device``, else ``foreach``."""
    plist = list(params)
    if fused:
        try:
            return torch.optim.Adam(plist, lr=lr, betas=(beta1, 0.999), fused=True)
        except (RuntimeError, TypeError):  # pragma: no cover - builds without a fused Adam for this device
            pass
    return torch.optim.Adam(plist, lr=lr, betas=(beta1, 0.999), foreach=True)


@dataclass(frozen=True)
class StepOptions:
    """How the step runs (none of these changes the maths)."""

    channels_last: bool = False
    fused: bool = True
    compile: bool = False

    @staticmethod
    def for_runtime(rt: Runtime, compile: bool = False) -> StepOptions:
        """The options a runtime implies: fused Adam; channels_last where the runtime has it, and on a CPU in
        float32 too (the training steps ran 1.08-1.16x faster with it on the 2-core AVX2 machines,
        ``benchmarks/bench_training``, docs/gan_speed.md; the feed-forward pipeline keeps the runtime's format)."""
        return StepOptions(channels_last=rt.channels_last or rt.device.type == "cpu", fused=True, compile=compile)


def _maybe_compile(module: nn.Module, on: bool) -> nn.Module:
    if not on:
        return module
    return torch.compile(module)  # type: ignore[return-value]


class DcganStep:
    """The DCGAN step of ``training.train_gan``: ``step(batch_u8, z)`` updates Dis, then Gen; returns
    ``(loss_d, loss_g, d_acc_real)`` as one float tensor of 3."""

    def __init__(self, gen: Generator, dis: Discriminator, opt_g: torch.optim.Optimizer,
                 opt_d: torch.optim.Optimizer, rt: Runtime, *, real_label: float = 1.0,
                 options: StepOptions | None = None) -> None:
        self.options = options or StepOptions.for_runtime(rt)
        self.rt = rt
        self.gen, self.dis = gen, dis
        if self.options.channels_last:
            gen.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
            dis.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self._gen = _maybe_compile(gen, self.options.compile)
        self._dis = _maybe_compile(dis, self.options.compile)
        self.opt_g, self.opt_d = opt_g, opt_d
        # cross_entropy's label_smoothing e gives the true class 1 - e/2: real_label 0.9 <=> e = 0.2
        self.smooth = 2.0 * (1.0 - real_label)
        self._labels: dict[int, tuple[Tensor, Tensor]] = {}
        self._dis_params = [p for p in dis.parameters() if p.requires_grad]

    def _freeze_dis(self, frozen: bool) -> None:
        for p in self._dis_params:
            p.requires_grad_(not frozen)

    def labels(self, n: int) -> tuple[Tensor, Tensor]:
        if n not in self._labels:
            self._labels[n] = (torch.ones(n, dtype=torch.long, device=self.rt.device),
                               torch.zeros(n, dtype=torch.long, device=self.rt.device))
        return self._labels[n]

    def real_batch(self, batch_u8: Tensor) -> Tensor:
        x = to_model_input(batch_u8.to(self.rt.device, non_blocking=True))
        if self.options.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return x

    def __call__(self, batch_u8: Tensor, z: Tensor) -> Tensor:
        rt = self.rt
        real = self.real_batch(batch_u8)
        ones, zeros = self.labels(real.shape[0])
        z = z.to(rt.device)
        with rt.autocast():
            fake = self._gen(z)
            logits_real = self._dis(real)
            logits_fake = self._dis(fake.detach())
            loss_d = F.cross_entropy(logits_real.float(), ones, label_smoothing=self.smooth) + \
                F.cross_entropy(logits_fake.float(), zeros)
        self.opt_d.zero_grad(set_to_none=True)
        loss_d.backward()  # type: ignore[no-untyped-call]
        self.opt_d.step()
        # Gen's pass: Dis's own weight gradients would be thrown away (the next step clears them before Dis's
        # update), so they are not computed: only the gradient through Dis to the fakes is
        self._freeze_dis(True)
        try:
            with rt.autocast():
                loss_g = F.cross_entropy(self._dis(fake).float(), ones)
            self.opt_g.zero_grad(set_to_none=True)
            loss_g.backward()  # type: ignore[no-untyped-call]
        finally:
            self._freeze_dis(False)
        self.opt_g.step()
        d_real = (logits_real.detach().argmax(1) == 1).float().mean()
        return torch.stack([loss_d.detach(), loss_g.detach(), d_real]).cpu()


class InvGenStep:
    """The Gen^-1 step of ``training.train_invgen`` (Gen and Dis fixed, in eval mode): returns
    ``(loss, residual, feature_residual)`` as one float tensor of 3."""

    def __init__(self, inv: InverseGenerator, gen: Generator, dis: Discriminator, opt: torch.optim.Optimizer,
                 rt: Runtime, *, lam: float, options: StepOptions | None = None) -> None:
        self.options = options or StepOptions.for_runtime(rt)
        self.rt = rt
        if self.options.channels_last:
            for m in (inv, gen, dis):
                m.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.inv = inv
        self._inv = _maybe_compile(inv, self.options.compile)
        self._gen = _maybe_compile(gen, self.options.compile)
        self._features = _maybe_compile(_Features(dis), self.options.compile)
        self.opt = opt
        self.lam = lam

    def __call__(self, batch_u8: Tensor) -> Tensor:
        rt = self.rt
        x = to_model_input(batch_u8.to(rt.device, non_blocking=True))
        if self.options.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        with rt.autocast():
            x_rec = self._gen(self._inv(x))
            f_x = self._features(x)
            f_rec = self._features(x_rec)
            loss_r = (x - x_rec.float()).abs().mean()
            loss_d = (f_x.float() - f_rec.float()).abs().mean()
            loss = (1.0 - self.lam) * loss_r + self.lam * loss_d
        self.opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self.opt.step()
        return torch.stack([loss.detach(), loss_r.detach(), loss_d.detach()]).cpu()


class _Features(nn.Module):
    """Dis's f(X) as a module of its own (so that it can be compiled without the logits)."""

    def __init__(self, dis: Discriminator) -> None:
        super().__init__()
        self.dis = dis

    def forward(self, x: Tensor) -> Tensor:
        out: Tensor = self.dis.features(x)
        return out
