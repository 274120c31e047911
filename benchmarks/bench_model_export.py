"""Exported model vs PyTorch eager: GO / NO GO rates of the cpu profile's fc-RDF at batch 1 and batched, same run.

Builds the cpu profile's R+D+F pipeline (64x64, width 32; random weights: speed does not depend on them), exports
it to ONNX as ``gonogo-train export`` does (:func:`training.export.export_bytes`), and times, on ``--threads``
threads (2 by default: the target machine's cores), uint8 RGB in and probability of GO out:

- PyTorch eager, float32 (the baseline: what ``gonogo-map costmap`` runs);
- onnxruntime (CPU execution provider) on the exported file.

    python -m benchmarks.bench_model_export [--seconds 3] [--batch 64] [--threads 2]

Prints Hz at batch 1 and at ``--batch`` and the ratio onnxruntime / eager. On a machine busy with other work the
figures drop; compare the ratio within one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch

from schemas.model_contract import ExportManifest, InputContract
from training.classifier import GoNoGoClassifier
from training.config import FeatureConfig, ModelConfig
from training.contract import crop_contract
from training.export import export_bytes
from training.exported import open_exported
from training.features import GONetBackbone
from training.inference import fc_classifier
from training.model import Discriminator, FCHead, Generator, InverseGenerator
from training.runtime import make_runtime

CPU_MODEL = ModelConfig(image_size=64, width=32)


def cpu_profile_classifier(threads: int) -> GoNoGoClassifier:
    """The cpu profile's fc-RDF pipeline with random weights, float32 on the CPU."""
    torch.manual_seed(0)
    cfg = CPU_MODEL
    backbone = GONetBackbone(Generator(cfg), Discriminator(cfg), InverseGenerator(cfg), FeatureConfig())
    return fc_classifier("fc-RDF", backbone, FCHead(cfg, "RDF"), make_runtime("cpu", "fp32", threads))


def synthetic_manifest(fmt: str, image_size: int) -> ExportManifest:
    """A manifest for a model made here: THETA S 1280 front lens, 3 fps."""
    contract = InputContract(image_size=image_size, crops=(crop_contract("theta-s-1280", "front", 128, {}, None),),
                             sample_rate_hz=3.0)
    return ExportManifest(variant="fc-RDF", format=fmt, threshold=0.5, contract=contract,
                          source={"note": "random weights (benchmark)"})


def rate(fn: Callable[[npt.NDArray[np.uint8]], object], x: npt.NDArray[np.uint8], seconds: float) -> float:
    """Images/s of ``fn`` on ``x`` (after a warm-up call), timed for about ``seconds``."""
    fn(x)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn(x)
        n += 1
    return n * x.shape[0] / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    clf = cpu_profile_classifier(args.threads)
    s = clf.image_size
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fc-RDF.onnx"
        t0 = time.perf_counter()
        path.write_bytes(export_bytes(clf, "onnx", synthetic_manifest("onnx", s)))
        print(f"exported the cpu profile's fc-RDF ({s}x{s}, width {CPU_MODEL.width}) to ONNX in "
              f"{time.perf_counter() - t0:.1f} s, {path.stat().st_size / 1e6:.1f} MB")
        ort_model = open_exported(path, threads=args.threads)
        rng = np.random.default_rng(0)
        x1 = rng.integers(0, 256, (1, 3, s, s), dtype=np.uint8)
        xb = rng.integers(0, 256, (args.batch, 3, s, s), dtype=np.uint8)

        def eager(x: npt.NDArray[np.uint8]) -> object:
            return clf.prob_from_tensor(torch.from_numpy(x))

        diff = float(np.max(np.abs(ort_model.predict(xb) - eager(xb).numpy())))  # type: ignore[attr-defined]
        print(f"threads {args.threads}, load average {os.getloadavg()[0]:.1f}, torch {torch.__version__}; "
              f"max |dp| onnxruntime vs eager {diff:.1e}")
        results = {}
        for name, fn in (("PyTorch eager float32", eager), ("onnxruntime", ort_model.predict)):
            results[name] = (rate(fn, x1, args.seconds), rate(fn, xb, args.seconds))
        base1, baseb = results["PyTorch eager float32"]
        for name, (hz1, hzb) in results.items():
            print(f"{name:>22}: {hz1:7.1f} Hz batch 1 (x{hz1 / base1:.2f}), {hzb:7.1f} Hz batch {args.batch} "
                  f"(x{hzb / baseb:.2f} vs eager)")


if __name__ == "__main__":
    main()
