"""Device, precision and thread set-up shared by the trainers, evaluation and inference.

On CPUs with AVX-512-BF16 / AMX, ``torch.autocast("cpu", dtype=torch.bfloat16)`` with channels_last tensors
runs the GONet convolutions several times faster than float32; where the CPU lacks them we fall back to
float32. On a GPU bf16 autocast is used when the card supports it.
"""

from __future__ import annotations

import contextlib
import os
import platform
import random
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from training.errors import ConfigError


@dataclass(frozen=True)
class Runtime:
    """Where and how a run computes."""

    device: torch.device
    bf16: bool  # autocast to bfloat16
    channels_last: bool

    @property
    def description(self) -> str:
        """Human-readable hardware and precision, for logs, tables and cards."""
        return f"{hardware_description(self.device)}; {'bf16 autocast' if self.bf16 else 'float32'}" + (
            " + channels_last" if self.channels_last else "")

    @contextlib.contextmanager
    def autocast(self) -> Iterator[None]:
        """bf16 autocast when enabled, a no-op otherwise."""
        if self.bf16:
            with torch.autocast(self.device.type, dtype=torch.bfloat16):
                yield
        else:
            yield

    def prepare(self, module: nn.Module) -> nn.Module:
        """Move a module to the device (and channels_last memory format when enabled)."""
        module.to(self.device)
        if self.channels_last:
            module.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        return module

    def batch(self, x: torch.Tensor) -> torch.Tensor:
        """Move an image batch to the device in the preferred memory format."""
        x = x.to(self.device, non_blocking=True)
        if self.channels_last and x.dim() == 4:
            x = x.contiguous(memory_format=torch.channels_last)
        return x


def cpu_bf16_supported() -> bool:
    """Whether this CPU has native bf16 matrix instructions (AVX-512-BF16 or AMX)."""
    try:
        return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    except AttributeError:  # older or non-x86 builds
        return False


def make_runtime(device: str = "auto", precision: str = "auto", threads: int = 0) -> Runtime:
    """Pick the device and precision; sets the CPU thread count.

    ``threads`` 0 means every core of the machine, whatever its load: the thread count changes the float
    reductions, so a count that followed the load would give another model on a busier machine (measured: after
    6 tiny GAN steps, 1 and 2 threads differed by up to 1.6e-3 in Dis's weights). On a machine busy with other
    work fewer threads are faster; ``--set threads=N`` pins them (the config, and so the run, records it), and
    :func:`busy_warning` says how many cores are free.

    Raises:
        ConfigError: cuda requested but absent, or bf16 requested where unsupported.
    """
    if device == "auto":
        dev = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    elif device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device", "cuda requested but no GPU is visible", "use --set device=cpu or auto")
    else:
        dev = torch.device(device)
    if dev.type == "cpu":
        cores = max(1, os.cpu_count() or 1)
        torch.set_num_threads(threads if threads > 0 else cores)
        supported = cpu_bf16_supported()
    else:
        supported = bool(torch.cuda.is_bf16_supported())
        torch.backends.cudnn.benchmark = True
    if precision == "bf16" and not supported:
        raise ConfigError("precision", f"bf16 is not supported on {dev}", "use precision=auto or fp32")
    bf16 = supported if precision == "auto" else precision == "bf16"
    return Runtime(device=dev, bf16=bf16, channels_last=bf16 or dev.type == "cuda")


def _cpu_jiffies() -> tuple[int, int] | None:
    """(busy jiffies of the whole machine, jiffies of this process) from /proc, or None off Linux."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
        own = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    values = [int(v) for v in fields]
    idle = values[3] + (values[4] if len(values) > 4 else 0)  # idle + iowait
    return sum(values[:8]) - idle, int(own[11]) + int(own[12])  # utime + stime of this process


def _load(window_s: float = 0.3) -> float:
    """Cores kept busy by other processes right now (sampled over ``window_s``); the 1-minute load average
    where /proc is absent. Not the load average alone: it still counts work that ended a minute ago (a
    simulation or an ingest just before training), and one thread for a whole run would halve its speed."""
    before = _cpu_jiffies()
    if before is None:
        try:
            return os.getloadavg()[0]
        except OSError:
            return 0.0
    time.sleep(window_s)
    after = _cpu_jiffies()
    if after is None:
        return 0.0
    ticks = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    others = (after[0] - before[0]) - (after[1] - before[1])
    return max(0.0, others / ticks / window_s)


def _busy() -> bool:
    return _load() > 0.5


def _free_threads(cores: int) -> int:
    """The cores other processes leave free now (at least 1): torch threads beyond them wait on each other."""
    return max(1, min(cores, int(cores - _load() + 0.6)))


def busy_warning() -> str | None:
    """A warning when other processes keep the CPUs busy (speeds measured then are pessimistic), else None."""
    if not _busy():
        return None
    return (f"the machine is busy (other processes keep {_load():.1f} of {os.cpu_count() or 1} cores busy): "
            f"speeds measured now are pessimistic; torch uses {torch.get_num_threads()} thread(s), "
            f"{_free_threads(os.cpu_count() or 1)} core(s) are free now (`--set threads=N` pins the count: fewer "
            "threads run faster on a busy machine, and the same count gives the same model)")


def hardware_description(device: torch.device) -> str:
    """E.g. ``CPU (2 threads, x86_64, AVX512)`` or ``NVIDIA H100 80GB HBM3``."""
    if device.type == "cuda":
        return str(torch.cuda.get_device_name(device))
    cap = torch.backends.cpu.get_cpu_capability()
    extra = "+BF16/AMX" if cpu_bf16_supported() else ""
    n = torch.get_num_threads()
    return f"CPU ({n} thread{'s' if n != 1 else ''}, {platform.machine()}, {cap}{extra})"


def seed_everything(seed: int) -> torch.Generator:
    """Seed Python, NumPy and torch; returns a CPU generator for sampling."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def module_bytes(*modules: torch.nn.Module) -> int:
    """Bytes of the parameters and buffers of the given modules."""
    total = 0
    for m in modules:
        total += sum(p.numel() * p.element_size() for p in m.parameters())
        total += sum(b.numel() * b.element_size() for b in m.buffers())
    return total
