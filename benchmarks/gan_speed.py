"""DCGAN and Gen^-1 training steps: today's code against the fast step (:mod:`training.gan_step`), same run.

Each variant is timed in rounds, interleaved (round r runs every variant once, in turn), so that a machine whose
load changes during the run slows every variant alike; each figure is the median over rounds, and the ratio
against today's code is the median of the per-round ratios (with their range). Time is measured twice: wall clock
and the process's CPU time. On a machine shared with other work the CPU time is the steadier one (a thread
waiting for a core is not charged), so the achieved GFLOP/s and the share of the float32 roof are computed on CPU
time, per thread, against a matrix product timed the same way with the same threads.

"Today's code" is the step as ``training.train_gan`` / ``training.train_invgen`` wrote it before the fast path:
Adam's per-parameter loop, built inside the stage.

On a CPU with native bf16 (AVX-512-BF16 or AMX) the stages train under bf16 autocast with channels_last (the
runtime's ``precision=auto``), so the fast step runs that way too ("fast + channels_last + bf16", the step as
trained there). Its operations are the same, so its share of the float32 roof says how much faster than float32
the cores run it; its share of the bf16 roof (the faster of a bf16 matrix product and a bf16 wide convolution,
timed at the start) is printed beside it.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.utils.flop_counter import FlopCounterMode

from training.config import ModelConfig
from training.gan_step import DcganStep, InvGenStep, StepOptions, make_adam
from training.model import Discriminator, Generator, InverseGenerator, to_model_input
from training.runtime import Runtime

Step = Callable[[], None]
CPU = torch.device("cpu")


def _batch(cfg: ModelConfig, n: int) -> torch.Tensor:
    return torch.randint(0, 256, (n, 3, cfg.image_size, cfg.image_size), dtype=torch.uint8,
                         generator=torch.Generator().manual_seed(0))


def today_gan_step(cfg: ModelConfig, batch: int) -> Step:
    """The DCGAN step of ``training.train_gan`` before the fast path (float32, contiguous)."""
    torch.manual_seed(0)
    gen, dis = Generator(cfg), Discriminator(cfg)
    opt_g = torch.optim.Adam(gen.parameters(), lr=2e-4, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(dis.parameters(), lr=2e-4, betas=(0.5, 0.999))
    ones, zeros = torch.ones(batch, dtype=torch.long), torch.zeros(batch, dtype=torch.long)
    u8 = _batch(cfg, batch)

    def step() -> None:
        real = to_model_input(u8)
        z = torch.randn(batch, cfg.nz)
        fake = gen(z)
        logits_real = dis(real)
        loss_d = F.cross_entropy(logits_real.float(), ones, label_smoothing=0.2) + \
            F.cross_entropy(dis(fake.detach()).float(), zeros)
        opt_d.zero_grad(set_to_none=True)
        loss_d.backward()  # type: ignore[no-untyped-call]
        opt_d.step()
        loss_g = F.cross_entropy(dis(fake).float(), ones)
        opt_g.zero_grad(set_to_none=True)
        loss_g.backward()  # type: ignore[no-untyped-call]
        opt_g.step()
        float(loss_d.detach()), float(loss_g.detach()), float((logits_real.argmax(1) == 1).float().mean())

    return step


def fast_gan_step(cfg: ModelConfig, batch: int, options: StepOptions, bf16: bool = False) -> Step:
    """:class:`training.gan_step.DcganStep` as ``training.train_gan`` runs it (under bf16 autocast with ``bf16``)."""
    torch.manual_seed(0)
    gen, dis = Generator(cfg), Discriminator(cfg)
    rt = Runtime(CPU, bf16=bf16, channels_last=options.channels_last)
    step = DcganStep(gen, dis, make_adam(gen.parameters(), 2e-4, 0.5, CPU, options.fused),
                     make_adam(dis.parameters(), 2e-4, 0.5, CPU, options.fused), rt, real_label=0.9, options=options)
    u8 = _batch(cfg, batch)

    def run() -> None:
        step(u8, torch.randn(batch, cfg.nz)).tolist()

    return run


def _frozen(cfg: ModelConfig) -> tuple[Generator, Discriminator]:
    torch.manual_seed(0)
    gen, dis = Generator(cfg), Discriminator(cfg)
    for m in (gen, dis):
        m.eval()
        for p in m.parameters():
            p.requires_grad_(False)
    return gen, dis


def today_invgen_step(cfg: ModelConfig, batch: int) -> Step:
    """The Gen^-1 step of ``training.train_invgen`` before the fast path."""
    gen, dis = _frozen(cfg)
    inv = InverseGenerator(cfg)
    opt = torch.optim.Adam(inv.parameters(), lr=2e-4, betas=(0.5, 0.999))
    u8 = _batch(cfg, batch)

    def step() -> None:
        x = to_model_input(u8)
        x_rec = gen(inv(x))
        loss_r = (x - x_rec.float()).abs().mean()
        loss_d = (dis.features(x).float() - dis.features(x_rec).float()).abs().mean()
        loss = 0.9 * loss_r + 0.1 * loss_d
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        float(loss.detach()), float(loss_r.detach()), float(loss_d.detach())

    return step


def fast_invgen_step(cfg: ModelConfig, batch: int, options: StepOptions, bf16: bool = False) -> Step:
    gen, dis = _frozen(cfg)
    inv = InverseGenerator(cfg)
    rt = Runtime(CPU, bf16=bf16, channels_last=options.channels_last)
    step = InvGenStep(inv, gen, dis, make_adam(inv.parameters(), 2e-4, 0.5, CPU, options.fused), rt, lam=0.1,
                      options=options)
    u8 = _batch(cfg, batch)

    def run() -> None:
        step(u8).tolist()

    return run


def step_flops(make: Callable[[], Step]) -> float:
    """Floating-point operations (2 per multiply-add) of one step, forward and backward (the optimiser's
    element-wise work is not counted)."""
    step = make()
    with FlopCounterMode(display=False) as counter:
        step()
    return float(counter.get_total_flops())


def _cpu_gflops(fn: Callable[[], object], flops: float, seconds: float) -> float:
    """GFLOP/s of ``fn`` (``flops`` a call) per CPU-second of this process, over about ``seconds`` of calls."""
    fn()
    calls, w0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - w0 < seconds or calls < 3:
        fn()
        calls += 1
    return flops * calls / max(time.process_time() - c0, 1e-9) / 1e9


def gemm_cpu_gflops(seconds: float, n: int = 1024) -> float:
    """GFLOP/s of a float32 n x n matrix product (the BLAS's, MKL in the CPU wheel) per CPU-second."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    return _cpu_gflops(lambda: torch.mm(a, b), 2.0 * n**3, seconds)


def conv_cpu_gflops(seconds: float, channels: int = 256, side: int = 32, batch: int = 8,
                    dtype: torch.dtype = torch.float32) -> float:
    """GFLOP/s of a 3x3 convolution in ``dtype``, ``channels`` to ``channels`` at ``side`` px, channels_last
    (oneDNN's kernel, the one the steps' convolutions run), per CPU-second."""
    x = torch.randn(batch, channels, side, side, dtype=dtype).contiguous(memory_format=torch.channels_last)
    w = torch.randn(channels, channels, 3, 3, dtype=dtype).contiguous(memory_format=torch.channels_last)
    return _cpu_gflops(lambda: torch.nn.functional.conv2d(x, w, padding=1),
                       2.0 * batch * side * side * channels * channels * 9, seconds)


def roof_cpu_gflops(seconds: float) -> float:
    """The float32 roof per thread: the faster of the BLAS's matrix product and oneDNN's wide convolution, half of
    ``seconds`` each. On Intel cores MKL's matrix product is the fast path; on AMD cores with AVX-512 it runs a
    narrower one (72-77 GFLOP/s a thread on these EPYC cores, where oneDNN's convolution reaches
    about 190), and a roof from it alone put steps at 110-130 % of the "roof"."""
    return max(gemm_cpu_gflops(seconds / 2), conv_cpu_gflops(seconds / 2))


def bf16_roof_cpu_gflops(seconds: float, n: int = 1024) -> float:
    """The bf16 roof per thread: the faster of a bf16 n x n matrix product and oneDNN's bf16 wide convolution."""
    a, b = torch.randn(n, n, dtype=torch.bfloat16), torch.randn(n, n, dtype=torch.bfloat16)
    return max(_cpu_gflops(lambda: torch.mm(a, b), 2.0 * n**3, seconds / 2),
               conv_cpu_gflops(seconds / 2, dtype=torch.bfloat16))


@dataclass(frozen=True)
class Timing:
    """One variant's rounds: images per wall-second and per CPU-second, and the ratio to the baseline."""

    name: str
    wall: list[float]
    cpu: list[float]

    def ratio(self, base: Timing, cpu: bool = True) -> tuple[float, float, float]:
        a, b = (self.cpu, base.cpu) if cpu else (self.wall, base.wall)
        r = [x / y for x, y in zip(a, b, strict=True)]
        return statistics.median(r), min(r), max(r)


def interleaved(variants: dict[str, Step], batch: int, steps: int, rounds: int,
                roof_seconds: float = 0.5) -> tuple[dict[str, Timing], list[float]]:
    """Warm every variant up (two steps: a compiled one compiles here), then ``rounds`` rounds of ``steps`` steps
    per variant, in turn, each round ending with the float32 roof timed again (:func:`roof_cpu_gflops`): the
    roofs, one per round, come back beside the timings. A core's speed moves between runs (its clock, a
    neighbour's load; by a quarter on these machines), so each round's share is taken against that round's roof."""
    for step in variants.values():
        step()
        step()
    wall: dict[str, list[float]] = {k: [] for k in variants}
    cpu: dict[str, list[float]] = {k: [] for k in variants}
    roofs: list[float] = []
    for _ in range(rounds):
        for k, step in variants.items():
            w0, c0 = time.perf_counter(), time.process_time()
            for _ in range(steps):
                step()
            n = steps * batch
            wall[k].append(n / (time.perf_counter() - w0))
            cpu[k].append(n / max(time.process_time() - c0, 1e-9))
        roofs.append(roof_cpu_gflops(roof_seconds))
    return {k: Timing(k, wall[k], cpu[k]) for k in variants}, roofs


def roof_shares(t: Timing, flops_per_image: float, roofs: Sequence[float]) -> list[float]:
    """The share of the float32 roof in each round: the round's GFLOP/s per thread over the round's roof."""
    return [rate * flops_per_image / 1e9 / roof for rate, roof in zip(t.cpu, roofs, strict=True)]


def report(title: str, measured: tuple[dict[str, Timing], list[float]], flops: dict[str, float],
           bf16_roof: float | None = None) -> list[str]:
    """Lines: per variant images/s (wall, per CPU-second), GFLOP/s per thread and the share of the roof (on the
    variant's own operations per image; the median of the rounds' shares against each round's own roof, with their
    range), ratios against the first variant (today's)."""
    timings, roofs = measured
    base = next(iter(timings.values()))
    per = ", ".join(f"{k} {v / 1e6:.0f}" for k, v in flops.items())
    lines = [f"{title}: MFLOP per image (forward + backward): {per}; fp32 roof per round {min(roofs):.1f}-"
             f"{max(roofs):.1f} GFLOP/s per thread (median {statistics.median(roofs):.1f})"]
    for t in timings.values():
        cpu_rate = statistics.median(t.cpu)
        gflops = cpu_rate * flops[t.name] / 1e9  # per CPU-second = per thread-second
        shares = roof_shares(t, flops[t.name], roofs)
        rc, lo, hi = t.ratio(base)
        rw = t.ratio(base, cpu=False)[0]
        lines.append(f"  {t.name:>22}: {statistics.median(t.wall):7.1f} img/s wall, {cpu_rate:7.1f} img/s "
                     f"per thread-second | {gflops:5.1f} GFLOP/s per thread = {100 * statistics.median(shares):3.0f}% "
                     f"of the fp32 roof (rounds {100 * min(shares):.0f}-{100 * max(shares):.0f}%) | x{rc:.2f} vs "
                     f"today (CPU time; rounds {lo:.2f}-{hi:.2f}), x{rw:.2f} (wall)"
                     + (f" | {100 * gflops / bf16_roof:3.0f}% of the bf16 roof"
                        if bf16_roof and t.name.endswith(BF16_SUFFIX) else ""))
    return lines


BF16_SUFFIX = " + bf16"


def run_gan_benchmark(sizes: dict[int, ModelConfig], *, batch: int, steps: int, rounds: int, threads: int,
                      seconds: float, compile: bool, bf16: bool = False) -> Iterator[str]:
    """Every size: the DCGAN and the Gen^-1 step, today's against the fast variants (with ``bf16``, the fast
    channels_last step under bf16 autocast too); the lines to print, as each measurement ends."""
    roof = roof_cpu_gflops(seconds)
    yield from [f"fp32 roof (the faster of a 1024x1024 matrix product and a 256-channel 3x3 convolution, per "
             f"CPU-second = per thread): {roof:.1f} GFLOP/s with "
             f"{threads} thread(s) at the start; timed again after every round, and each round's share is taken "
             f"against its own"]
    top16 = bf16_roof_cpu_gflops(seconds) if bf16 else None
    if top16:
        yield f"bf16 roof (the same two kernels in bf16): {top16:.1f} GFLOP/s per thread at the start"
    fast: dict[str, tuple[StepOptions, bool]] = {"fast (fused Adam)": (StepOptions(channels_last=False), False),
                                                 "fast + channels_last": (StepOptions(channels_last=True), False)}
    if compile:
        fast["fast + compile"] = (StepOptions(channels_last=False, compile=True), False)
    if bf16:
        fast["fast + channels_last" + BF16_SUFFIX] = (StepOptions(channels_last=True), True)
    if bf16 and compile:  # the step as trained on bf16 cores, with its networks compiled (gan.compile=true)
        fast["fast + channels_last + compile" + BF16_SUFFIX] = (StepOptions(channels_last=True, compile=True), True)

    def uncompiled(o: StepOptions) -> StepOptions:  # the operations counted are those of the eager step
        return StepOptions(channels_last=o.channels_last, fused=o.fused)

    for size, cfg in sizes.items():
        gan = {"today": today_gan_step(cfg, batch),
               **{k: fast_gan_step(cfg, batch, o, b) for k, (o, b) in fast.items()}}
        flops = {"today": step_flops(partial(today_gan_step, cfg, batch)) / batch,
                 **{k: step_flops(partial(fast_gan_step, cfg, batch, uncompiled(o), b)) / batch
                    for k, (o, b) in fast.items()}}
        yield from report(f"DCGAN step {size}x{size} width {cfg.width}, batch {batch}",
                        interleaved(gan, batch, steps, rounds), flops, top16)
        inv = {"today": today_invgen_step(cfg, batch),
               **{k: fast_invgen_step(cfg, batch, o, b) for k, (o, b) in fast.items()}}
        flops = {"today": step_flops(partial(today_invgen_step, cfg, batch)) / batch,
                 **{k: step_flops(partial(fast_invgen_step, cfg, batch, uncompiled(o), b)) / batch
                    for k, (o, b) in fast.items()}}
        yield from report(f"Gen^-1 step {size}x{size} width {cfg.width}, batch {batch}",
                        interleaved(inv, batch, steps, rounds), flops, top16)
    yield f"threads {threads}; load {' / '.join(f'{v:.1f}' for v in os.getloadavg())}"


@dataclass(frozen=True)
class LayerRate:
    """One convolution of Gen or Dis, alone: forward and backward (input and weight gradients) at the step's
    batch, channels_last, timed on CPU time against the roof timed beside it."""

    name: str
    shape: tuple[int, ...]
    mflop_per_image: float
    gflops: float
    roof: float

    @property
    def share(self) -> float:
        return self.gflops / self.roof


def conv_layers(cfg: ModelConfig, batch: int) -> list[tuple[str, nn.Module, tuple[int, ...]]]:
    """Every convolution of Gen and Dis with the input shape it sees in the step (one forward pass, recorded)."""
    torch.manual_seed(0)
    gen, dis = Generator(cfg), Discriminator(cfg)
    found: list[tuple[str, nn.Module, tuple[int, ...]]] = []
    hooks = []
    for net, tag in ((gen, "Gen"), (dis, "Dis")):
        for name, m in net.named_modules():
            if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
                def hook(mod: nn.Module, args: tuple[Tensor, ...], label: str = f"{tag}.{name}") -> None:
                    found.append((label, mod, tuple(args[0].shape)))
                hooks.append(m.register_forward_pre_hook(hook))
    with torch.no_grad():
        dis(gen(torch.randn(batch, cfg.nz)))
    for h in hooks:
        h.remove()
    return found


def layer_rates(cfg: ModelConfig, batch: int, reps: int = 3, roof_seconds: float = 0.5) -> list[LayerRate]:
    """Each convolution's own rate (what oneDNN reaches on that shape) and its share of the roof."""
    out = []
    for label, mod, shape in conv_layers(cfg, batch):
        mod = mod.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        x = torch.randn(shape).contiguous(memory_format=torch.channels_last).requires_grad_(True)

        def once(m: nn.Module = mod, xin: Tensor = x) -> None:
            m.zero_grad(set_to_none=True)
            y = m(xin)
            y.backward(torch.ones_like(y))  # type: ignore[no-untyped-call]

        once()
        with FlopCounterMode(display=False) as counter:
            once()
        flops = float(counter.get_total_flops())
        c0 = time.process_time()
        for _ in range(reps):
            once()
        rate = flops * reps / max(time.process_time() - c0, 1e-9) / 1e9
        out.append(LayerRate(label, shape, flops / batch / 1e6, rate, roof_cpu_gflops(roof_seconds)))
    return out


def layer_report(cfg: ModelConfig, batch: int) -> list[str]:
    """Lines: every convolution's operations per image, GFLOP/s and share of the roof, and what the step would
    reach if every convolution ran at its own measured rate (time-weighted: total operations over total time)."""
    rates = layer_rates(cfg, batch)
    lines = [f"convolutions alone ({cfg.image_size} px, width {cfg.width}, batch {batch}, channels_last, forward + "
             f"input and weight gradients):"]
    for r in rates:
        lines.append(f"  {r.name:<14} in {'x'.join(map(str, r.shape[1:])):>11}: {r.mflop_per_image:6.1f} MFLOP/image, "
                     f"{r.gflops:5.1f} GFLOP/s = {100 * r.share:3.0f}% of the roof")
    total = sum(r.mflop_per_image for r in rates)
    seconds = sum(r.mflop_per_image / r.gflops for r in rates)
    roof = statistics.median(r.roof for r in rates)
    lines.append(f"  all of them, time-weighted: {total / seconds:.1f} GFLOP/s = {100 * total / seconds / roof:.0f}% "
                 f"of the roof ({roof:.1f}): the ceiling of a step made of these kernels")
    return lines
