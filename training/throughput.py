"""Speed and memory of a feed-forward pipeline (Table IV's Hz and peak memory columns).

Timing method: the callable under test gets uint8 RGB images exactly as a user would pass them (N x H x W x 3)
and returns its GO probabilities, so decoding to the model's input, the device transfer and every network
count. Each variant is measured through its own pipeline, which runs only the networks its features need
(:meth:`training.features.GONetBackbone.networks`): the paper's F alone runs at 329 Hz where R+D+F runs at 90.
After a warm-up, it is called repeatedly for ``seconds`` at batch 1 on its own, then at ``batch_size``; the
rate is images / wall-clock seconds (``time.perf_counter``, CUDA synchronised). Peak memory is measured for
each of the two runs separately (the table's figure is batch 1's): on a GPU, the peak allocated by torch
during that run; on the CPU, the parameters' size plus the peak rise of the process's resident set size
(sampled every 2 ms) above its level before that run.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch

if TYPE_CHECKING:
    from training.classifier import GoNoGoClassifier

TIMING_METHOD = (
    "uint8 RGB in, GO probability out, the variant's own pipeline incl. preprocessing (only the networks its "
    "features need); warm-up then repeated calls for a fixed time at batch 1 on its own, then batched; wall clock "
    "(perf_counter, CUDA synchronised); peak memory of the batch-1 run"
)


class Throughput(NamedTuple):
    """Frames per second at batch 1 and batched, peak memory in MB of each run, and the parameters' MB."""

    hz_batch1: float
    hz_batched: float
    peak_mem_mb: float  # of the batch-1 run
    peak_mem_mb_batched: float = math.nan
    param_mb: float = math.nan  # parameters and buffers of the networks the pipeline runs


def _rss_bytes() -> int:
    try:
        with Path("/proc/self/statm").open() as f:
            pages = int(f.read().split()[1])
        import resource

        return pages * resource.getpagesize()
    except (OSError, ValueError, IndexError):
        return 0


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process to its current RSS (Linux ``clear_refs`` 5); False where
    that is not possible."""
    try:
        with Path("/proc/self/clear_refs").open("w") as f:
            f.write("5")
    except OSError:
        return False
    return _peak_rss_bytes() > 0


def _peak_rss_bytes() -> int:
    """The kernel's peak RSS of this process since the last reset (``VmHWM``), 0 when unknown."""
    try:
        with Path("/proc/self/status").open() as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


class _RssSampler:
    """Peak RSS over a block: the kernel's high-water mark where it can be reset (exact: a buffer that lives for
    less than one sampling interval, or while a C call holds the GIL, still counts), else a sampling thread."""

    def __init__(self) -> None:
        self.hwm = _reset_peak_rss()
        self.base = _rss_bytes()
        self.peak = self.base
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, _rss_bytes())
            self._stop.wait(0.002)

    def __enter__(self) -> _RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_bytes(), _peak_rss_bytes() if self.hwm else 0)


def _sync(device: torch.device | None) -> None:
    if device is not None and device.type == "cuda":
        torch.cuda.synchronize(device)


def _rate(fn: Callable[[npt.NDArray[np.uint8]], Any], batch: npt.NDArray[np.uint8], seconds: float,
          device: torch.device | None, min_calls: int = 3) -> float:
    fn(batch)  # warm-up
    fn(batch)
    _sync(device)
    calls, t0 = 0, time.perf_counter()
    while True:
        fn(batch)
        calls += 1
        _sync(device)
        dt = time.perf_counter() - t0
        if calls >= min_calls and dt >= seconds:
            break
    return float(calls * batch.shape[0] / dt)


def measure_throughput(fn: Callable[[npt.NDArray[np.uint8]], Any], images: npt.NDArray[np.uint8],
                       batch_size: int = 64, seconds: float = 2.0, device: torch.device | str | None = None,
                       param_bytes: int = 0) -> Throughput:
    """Hz at batch 1, Hz at ``batch_size`` and peak memory of ``fn`` on ``images`` (N x H x W x 3 uint8).

    Args:
        fn: the whole pipeline, uint8 RGB images in, one score per image out.
        images: sample images; repeated if fewer than ``batch_size``.
        batch_size: the batched measurement's batch.
        seconds: how long each measurement runs (after warm-up).
        device: the device the pipeline computes on (for CUDA synchronisation and memory).
        param_bytes: size of the pipeline's parameters (added to the CPU memory figure).

    Returns:
        ``Throughput(hz_batch1, hz_batched, peak_mem_mb, peak_mem_mb_batched, param_mb)`` (a NamedTuple).
    """
    dev = torch.device(device) if isinstance(device, str) else device
    imgs = np.asarray(images)
    if imgs.shape[0] < batch_size:
        imgs = np.concatenate([imgs] * (batch_size // max(1, imgs.shape[0]) + 1))
    one, many = imgs[:1], imgs[:batch_size]
    with torch.inference_mode():
        hz1, peak1 = _measure(fn, one, seconds, dev, param_bytes)
        hzb, peakb = _measure(fn, many, seconds, dev, param_bytes)
    return Throughput(hz1, hzb, peak1, peakb, param_bytes / 2**20)


def _measure(fn: Callable[[npt.NDArray[np.uint8]], Any], batch: npt.NDArray[np.uint8], seconds: float,
             dev: torch.device | None, param_bytes: int) -> tuple[float, float]:
    """Rate and peak memory (MB) of one run of repeated calls on ``batch``."""
    if dev is not None and dev.type == "cuda":
        torch.cuda.synchronize(dev)
        torch.cuda.reset_peak_memory_stats(dev)
        hz = _rate(fn, batch, seconds, dev)
        return hz, float(torch.cuda.max_memory_allocated(dev) / 2**20)
    with _RssSampler() as sampler:
        hz = _rate(fn, batch, seconds, dev)
    return hz, float((param_bytes + max(0, sampler.peak - sampler.base)) / 2**20)


def measure_classifier(clf: GoNoGoClassifier, images_u8: torch.Tensor, batch_size: int,
                       seconds: float) -> Throughput:
    """Hz at batch 1 / batched and peak memory of one classifier's own pipeline on sample images (each variant
    is measured on its own: its classifier runs only the networks its features need).

    Args:
        clf: the classifier (it runs only the networks its variant needs).
        images_u8: sample images, uint8 N x 3 x H x W (repeated if fewer than ``batch_size``).
        batch_size: the batched measurement's batch.
        seconds: how long each measurement runs.
    """
    images = images_u8[: max(batch_size, 1)].permute(0, 2, 3, 1).contiguous().numpy()

    def fn(batch: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
        return clf.predict_go(batch, batch_size=batch_size)

    return measure_throughput(fn, images, batch_size=batch_size, seconds=seconds, device=clf.runtime.device,
                              param_bytes=clf.param_bytes)
