"""The fast DCGAN and Gen^-1 steps do the maths of the original steps (seeded tiny networks, a few steps)."""

from __future__ import annotations

import itertools

import pytest
import torch
import torch.nn.functional as F

from training.config import ModelConfig
from training.gan_step import DcganStep, InvGenStep, StepOptions, make_adam
from training.model import Discriminator, Generator, InverseGenerator, to_model_input
from training.runtime import Runtime

CFG = ModelConfig(image_size=32, width=8, nz=16, gen_output="tanh")
RT = Runtime(torch.device("cpu"), bf16=False, channels_last=False)
BS = 6


def _nets(seed: int = 0) -> tuple[Generator, Discriminator]:
    torch.manual_seed(seed)
    return Generator(CFG), Discriminator(CFG)


def _batches(n: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    g = torch.Generator().manual_seed(3)
    return [(torch.randint(0, 256, (BS, 3, 32, 32), dtype=torch.uint8, generator=g),
             torch.randn(BS, CFG.nz, generator=g)) for _ in range(n)]


def _original_gan_steps(gen: Generator, dis: Discriminator, batches: list[tuple[torch.Tensor, torch.Tensor]],
                        real_label: float) -> list[float]:
    """The step as training.train_gan wrote it before the fast path (Adam per parameter)."""
    opt_g = torch.optim.Adam(gen.parameters(), lr=2e-4, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(dis.parameters(), lr=2e-4, betas=(0.5, 0.999))
    ones, zeros = torch.ones(BS, dtype=torch.long), torch.zeros(BS, dtype=torch.long)
    smooth = 2.0 * (1.0 - real_label)
    out = []
    for batch, z in batches:
        real = to_model_input(batch)
        fake = gen(z)
        logits_real = dis(real)
        loss_d = F.cross_entropy(logits_real, ones, label_smoothing=smooth) + \
            F.cross_entropy(dis(fake.detach()), zeros)
        opt_d.zero_grad(set_to_none=True)
        loss_d.backward()  # type: ignore[no-untyped-call]
        opt_d.step()
        loss_g = F.cross_entropy(dis(fake), ones)
        opt_g.zero_grad(set_to_none=True)
        loss_g.backward()  # type: ignore[no-untyped-call]
        opt_g.step()
        out += [float(loss_d.detach()), float(loss_g.detach()), float((logits_real.argmax(1) == 1).float().mean())]
    return out


def _cancelled_by_batch_norm(module: torch.nn.Module) -> set[str]:
    """Biases right before a batch norm: their exact gradient is 0, so Adam turns the rounding noise of their
    computed gradient into steps of +-lr whose sign depends on the order of float additions. They carry nothing
    (the batch norm subtracts them) and are left out of the comparison."""
    out = {"fc.bias"} if isinstance(module, Generator) else set()
    for name, seq in module.named_modules():
        if isinstance(seq, torch.nn.Sequential):
            kids = list(seq.named_children())
            for (n, m), (_, nxt) in itertools.pairwise(kids):
                bn = isinstance(nxt, torch.nn.BatchNorm1d | torch.nn.BatchNorm2d)
                if bn and getattr(m, "bias", None) is not None:
                    out.add(f"{name}.{n}.bias")
    return out


def _close(a: torch.nn.Module, b: torch.nn.Module) -> None:
    skip = _cancelled_by_batch_norm(a)
    for (name, pa), pb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        if name not in skip and not name.endswith("running_mean"):  # the running means hold those biases
            assert torch.allclose(pa.float(), pb.float(), rtol=1e-4, atol=1e-5), name


@pytest.mark.parametrize("channels_last", [False, True])
def test_dcgan_step_matches_the_original(channels_last: bool) -> None:
    batches = _batches(4)
    gen0, dis0 = _nets()
    ref = _original_gan_steps(gen0, dis0, batches, 0.9)
    gen1, dis1 = _nets()
    step = DcganStep(gen1, dis1, make_adam(gen1.parameters(), 2e-4, 0.5, RT.device),
                     make_adam(dis1.parameters(), 2e-4, 0.5, RT.device), RT, real_label=0.9,
                     options=StepOptions(channels_last=channels_last))
    got = [v for b, z in batches for v in step(b, z).tolist()]
    assert got == pytest.approx(ref, rel=1e-4, abs=1e-5)
    _close(gen0, gen1)
    _close(dis0, dis1)


def test_invgen_step_matches_the_original() -> None:
    gen, dis = _nets()
    gen.eval()
    dis.eval()
    for p in [*gen.parameters(), *dis.parameters()]:
        p.requires_grad_(False)
    torch.manual_seed(1)
    inv0 = InverseGenerator(CFG)
    inv1 = InverseGenerator(CFG)
    inv1.load_state_dict(inv0.state_dict())
    opt0 = torch.optim.Adam(inv0.parameters(), lr=2e-4, betas=(0.5, 0.999))
    step = InvGenStep(inv1, gen, dis, make_adam(inv1.parameters(), 2e-4, 0.5, RT.device), RT, lam=0.1)
    for batch, _ in _batches(3):
        x = to_model_input(batch)
        x_rec = gen(inv0(x))
        loss_r = (x - x_rec).abs().mean()
        loss_d = (dis.features(x) - dis.features(x_rec)).abs().mean()
        loss = 0.9 * loss_r + 0.1 * loss_d
        opt0.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        opt0.step()
        got = step(batch).tolist()
        assert got == pytest.approx([float(loss.detach()), float(loss_r.detach()), float(loss_d.detach())], rel=1e-4,
                                   abs=1e-6)
    _close(inv0, inv1)


def test_make_adam_is_fused_or_foreach() -> None:
    opt = make_adam(torch.nn.Linear(2, 2).parameters(), 1e-3, 0.5, RT.device)
    assert opt.defaults.get("fused") or opt.defaults.get("foreach")
