"""GONet training and inference speed on this machine: float32 and bf16, eager and compiled, with a roofline.

Times

- a **DCGAN step** (Dis then Gen update, batch 100) and a **Gen^-1 step** at the paper's 128x128 / width 64 and
  at the cpu profile's 64x64 / width 32: today's code against the fast step of :mod:`training.gan_step` (fused
  Adam, channels_last, optionally ``torch.compile``), interleaved rounds in the same run, with the achieved
  GFLOP/s and the share of the float32 roof (:mod:`benchmarks.gan_speed`);
- the **R+D+F feed-forward pipeline** (Gen^-1, Gen, Dis, FC layer; uint8 RGB in, probability out) at batch 1 and
  batched, in every mode of ``--modes``: float32 / bf16 autocast, contiguous / channels_last (``cl``), eager /
  ``torch.compile`` (``compile``);
- with ``--rewrites``, the two **3-channel layers against exact rewrites** of them
  (:mod:`benchmarks.three_channel`: space-to-depth for Dis.conv.0, sub-pixel for Gen's last deconvolution);
- with ``--layers``, every **convolution of Gen and Dis alone** (forward and both gradients, at the step's batch,
  channels_last): its GFLOP/s and share of the roof, and the time-weighted share of them all, which is the
  ceiling a step made of these kernels can reach;
- a **roofline**: the pipeline's floating-point operations per image (counted with
  ``torch.utils.flop_counter``), the rate of a large matrix product in float32 and in bf16 (what the cores can
  do at best here), and, per mode, the GFLOP/s achieved and the fixed cost per call that the batch-1 rate
  implies (``t1 = overhead + flops / batched rate``).

Prints images/s and the ratio against the float32 eager baseline measured in the same run (the paper reports
89.7 Hz on a TITAN X).

    python -m benchmarks.bench_training [--steps 3] [--seconds 2] [--sizes 128,64] [--threads 0]
        [--modes fp32,fp32+cl,fp32+compile,bf16,bf16+cl,bf16+cl+compile] [--no-gan] [--no-pipeline]
        [--rounds 5] [--gan-steps 2] [--gan-batch 100] [--compile] [--layers] [--rewrites]

On a machine busy with other work, two threads wait on each other and every figure drops many times over
(`os.getloadavg()` shows it); compare ratios within one run only.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.gan_speed import layer_report, run_gan_benchmark
from benchmarks.three_channel import rewrite_report
from training.classifier import GoNoGoClassifier
from training.config import FeatureConfig, ModelConfig
from training.features import GONetBackbone
from training.inference import fc_classifier
from training.model import Discriminator, FCHead, Generator, InverseGenerator, to_model_input
from training.runtime import Runtime, cpu_bf16_supported, make_runtime
from training.throughput import measure_throughput

SIZES = {128: ModelConfig(), 64: ModelConfig(image_size=64, width=32)}
MODES = ("fp32", "fp32+cl", "fp32+compile", "bf16", "bf16+cl", "bf16+cl+compile")


@dataclass(frozen=True)
class Mode:
    """One way of running the pipeline."""

    name: str
    bf16: bool
    channels_last: bool
    compile: bool

    @staticmethod
    def parse(name: str) -> Mode:
        parts = set(name.split("+"))
        if not parts <= {"fp32", "bf16", "cl", "compile"} or len(parts & {"fp32", "bf16"}) != 1:
            raise SystemExit(f"bad mode {name!r}: fp32 or bf16, optionally +cl and +compile")
        return Mode(name, "bf16" in parts, "cl" in parts, "compile" in parts)

    def runtime(self, device: torch.device) -> Runtime:
        return Runtime(device=device, bf16=self.bf16, channels_last=self.channels_last)


def _loadavg() -> str:
    """The 1/5/15-minute load averages (the machine may be shared: state it beside every figure)."""
    try:
        return " / ".join(f"{v:.1f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def make_pipeline(cfg: ModelConfig, rt: Runtime) -> GoNoGoClassifier:
    """The R+D+F classifier with random weights (speed does not depend on the weights)."""
    torch.manual_seed(0)
    backbone = GONetBackbone(Generator(cfg), Discriminator(cfg), InverseGenerator(cfg), FeatureConfig())
    return fc_classifier("fc-RDF", backbone, FCHead(cfg, "RDF"), rt)


def pipeline_flops(cfg: ModelConfig) -> float:
    """Floating-point operations (2 per multiply-add) of one image through the R+D+F pipeline."""
    clf = make_pipeline(cfg, Runtime(torch.device("cpu"), bf16=False, channels_last=False))
    x = to_model_input(torch.zeros(1, 3, cfg.image_size, cfg.image_size, dtype=torch.uint8))
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        clf._forward(x)  # the networks alone: preprocessing is a few element-wise operations
    return float(counter.get_total_flops())


def gemm_gflops(dtype: torch.dtype, seconds: float, n: int = 2048) -> float:
    """GFLOP/s of an n x n matrix product: the compute roof this machine reaches in ``dtype``."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    torch.mm(a, b)
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or calls < 3:
        torch.mm(a, b)
        calls += 1
    return 2 * n**3 * calls / (time.perf_counter() - t0) / 1e9


def pipeline_rates(cfg: ModelConfig, mode: Mode, seconds: float) -> tuple[float, float, float]:
    """(Hz batch 1, Hz batch 64, peak MB) of the R+D+F pipeline in one mode."""
    clf = make_pipeline(cfg, mode.runtime(torch.device("cpu")))
    if mode.compile:
        clf.compile()
    images = np.random.default_rng(0).integers(0, 256, (64, cfg.image_size, cfg.image_size, 3), dtype=np.uint8)
    if mode.compile:  # compile for both batch shapes before timing
        clf.predict_go(images[:1])
        clf.predict_go(images)
    return measure_throughput(clf.predict_go, images, batch_size=64, seconds=seconds, device=clf.runtime.device,
                              param_bytes=clf.param_bytes)[:3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--sizes", default="128,64")
    ap.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0 = every core; 1 on a busy machine)")
    ap.add_argument("--no-gan", action="store_true", help="skip the DCGAN and Gen^-1 step timings")
    ap.add_argument("--no-pipeline", action="store_true", help="skip the feed-forward pipeline timings")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds of the training-step timings")
    ap.add_argument("--gan-steps", type=int, default=2, help="steps per variant and round")
    ap.add_argument("--gan-batch", type=int, default=100,
                    help="batch of the training-step timings (the cpu profile trains the GAN at 40, Gen^-1 at 32)")
    ap.add_argument("--compile", action="store_true", help="also time the torch.compile'd fast step")
    ap.add_argument("--layers", action="store_true",
                    help="also time every convolution of Gen and Dis alone: the ceiling its kernels set on the step")
    ap.add_argument("--rewrites", action="store_true",
                    help="also time the two 3-channel layers against their exact rewrites (space-to-depth, sub-pixel)")
    args = ap.parse_args()
    make_runtime("cpu", "fp32", args.threads)  # sets the thread count
    modes = [Mode.parse(m) for m in args.modes.split(",")]
    if not cpu_bf16_supported():
        print("this CPU has no bf16 matrix instructions: float32 modes only")
        modes = [m for m in modes if not m.bf16]
    print(f"threads {torch.get_num_threads()}, torch {torch.__version__}, load {_loadavg()}")
    sizes = {s: SIZES[s] for s in (int(v) for v in args.sizes.split(","))}
    if not args.no_gan:
        for line in run_gan_benchmark(sizes, batch=args.gan_batch, steps=args.gan_steps, rounds=args.rounds,
                                      threads=torch.get_num_threads(), seconds=args.seconds, compile=args.compile,
                                      bf16=cpu_bf16_supported()):
            print(line, flush=True)
        print(f"load after the training steps: {_loadavg()}")
    if args.layers:
        for cfg in sizes.values():
            for line in layer_report(cfg, 100):
                print(line, flush=True)
    if args.rewrites:
        for cfg in sizes.values():
            for line in rewrite_report(cfg.width, cfg.image_size, 100):
                print(line, flush=True)
    if args.no_pipeline:
        return
    roof = {"fp32": gemm_gflops(torch.float32, args.seconds)}
    if any(m.bf16 for m in modes):
        roof["bf16"] = gemm_gflops(torch.bfloat16, args.seconds)
    print("compute roof (2048x2048 matrix product): " + ", ".join(f"{k} {v:.0f} GFLOP/s" for k, v in roof.items()))
    for size, cfg in sizes.items():
        flops = pipeline_flops(cfg)
        print(f"R+D+F pipeline {size}x{size}: {flops / 1e9:.2f} GFLOP per image")
        base1 = baseb = 0.0
        for m in modes:
            hz1, hzb, mem = pipeline_rates(cfg, m, args.seconds)
            base1, baseb = base1 or hz1, baseb or hzb
            top = roof["bf16" if m.bf16 else "fp32"]
            overhead_ms = max(0.0, 1e3 / hz1 - 1e3 / hzb)
            print(f"  {m.name:>16}: {hz1:7.1f} Hz batch 1 (x{hz1 / base1:.2f}), {hzb:7.1f} Hz batch 64 "
                  f"(x{hzb / baseb:.2f}), {mem:5.0f} MB | {hz1 * flops / 1e9:6.0f} / {hzb * flops / 1e9:6.0f} "
                  f"GFLOP/s = {100 * hzb * flops / 1e9 / top:3.0f}% of the {'bf16' if m.bf16 else 'fp32'} roof "
                  f"batched; fixed cost per call {overhead_ms:5.1f} ms")


if __name__ == "__main__":
    main()
