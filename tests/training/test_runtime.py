"""bf16 autocast against float32, and the runtime choice."""

from __future__ import annotations

import os
import time

import pytest
import torch

from training.config import ModelConfig
from training.errors import ConfigError
from training.model import Discriminator, Generator, InverseGenerator
from training.runtime import cpu_bf16_supported, make_runtime


def test_make_runtime_fp32_on_cpu() -> None:
    rt = make_runtime("cpu", "fp32")
    assert rt.device.type == "cpu" and not rt.bf16
    assert "float32" in rt.description


def test_make_runtime_auto_follows_cpu_support() -> None:
    rt = make_runtime("cpu", "auto")
    assert rt.bf16 == cpu_bf16_supported()


def test_make_runtime_bf16_refused_without_support_or_cuda_absent() -> None:
    if not cpu_bf16_supported():
        with pytest.raises(ConfigError):
            make_runtime("cpu", "bf16")
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="no GPU"):
            make_runtime("cuda", "auto")


@pytest.mark.skipif(not cpu_bf16_supported(), reason="this CPU has no bf16 matrix instructions")
def test_bf16_agrees_with_fp32_on_a_batch() -> None:
    torch.manual_seed(0)
    cfg = ModelConfig(image_size=64, width=32)
    gen, dis, inv = Generator(cfg).eval(), Discriminator(cfg).eval(), InverseGenerator(cfg).eval()
    x = torch.rand(8, 3, 64, 64) * 2 - 1
    fp32, bf16 = make_runtime("cpu", "fp32"), make_runtime("cpu", "bf16")
    outs = {}
    for rt in (fp32, bf16):
        for m in (gen, dis, inv):
            rt.prepare(m)
        with torch.no_grad(), rt.autocast():
            xb = rt.batch(x)
            rec = gen(inv(xb))
            outs[rt.bf16] = (rec.float(), dis.features(xb).float(), dis(xb).float())
    for a, b in zip(outs[False], outs[True], strict=True):
        rel = (a - b).norm() / a.norm()
        assert rel < 0.03, float(rel)
    assert outs[True][0].dtype == torch.float32


def test_make_runtime_threads() -> None:
    import os

    before = torch.get_num_threads()
    try:
        make_runtime("cpu", "fp32", threads=1)
        assert torch.get_num_threads() == 1
        make_runtime("cpu", "fp32", threads=0)
        assert torch.get_num_threads() in (1, os.cpu_count())
    finally:
        torch.set_num_threads(before)


def test_load_counts_other_processes_now_not_the_load_average() -> None:
    import subprocess
    import sys

    from training.runtime import _free_threads, _load

    spin = subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() - t < 20: pass"])
    try:
        time.sleep(0.3)
        assert _load(0.5) > 0.6  # one core kept busy by another process
        assert _free_threads(1) == 1  # never fewer than one thread
    finally:
        spin.kill()
        spin.wait()


def test_the_thread_count_does_not_follow_the_machines_load(monkeypatch: pytest.MonkeyPatch) -> None:
    """The thread count changes float reductions, so a busy machine must not get another count (another model)."""
    import training.runtime as runtime

    before = torch.get_num_threads()
    try:
        for load in (0.0, 1.5, 64.0):
            monkeypatch.setattr(runtime, "_load", lambda load=load: load)
            make_runtime("cpu", "fp32", threads=0)
            assert torch.get_num_threads() == max(1, os.cpu_count() or 1)
    finally:
        torch.set_num_threads(before)
