"""Per-frame latency of `gonogo-map live`: read, crop, classify, map update, p50 and p95, ONNX vs torch.export.

Simulates one recording (``gonogo-data simulate``: THETA S 1280x720 JPEG at 15 Hz, a robot driving a building),
exports the cpu profile's fc-RDF (64x64, width 32, random weights: latency does not depend on them) to ONNX and to
pt2, and runs the live runner over the log with each, at batch 1 on ``--threads`` threads (2 by default: the
target machine's cores). Prints p50 / p95 of each step and of the whole per-frame latency; the goal is a p95 below
30 ms for the ONNX model (a 3 fps camera allows 333 ms), and the ratio pt2 / ONNX is measured in the same run.

    python -m benchmarks.bench_live [--minutes 0.5] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_model_export import cpu_profile_classifier, synthetic_manifest
from costmap.live.messages import LivePrediction, LiveSummary
from costmap.live.model import load_live_model
from costmap.live.runner import LiveRunner
from costmap.live.sources import open_live_source
from simulator.simulate import SimConfig, simulate
from training.export import export_bytes

GOAL_P95_MS = 30.0


class Collect:
    """A sink that keeps the predictions (the benchmark writes no files)."""

    def __init__(self) -> None:
        self.rows: list[LivePrediction] = []

    def prediction(self, p: LivePrediction) -> None:
        self.rows.append(p)

    def costmap(self, costmap: object, stamp_ns: int, final: bool) -> None:
        pass

    def close(self, summary: LiveSummary) -> None:
        pass


def steps_ms(rows: list[LivePrediction]) -> dict[str, tuple[float, float]]:
    cols = {"read": [p.read_s for p in rows], "crop": [p.crop_s for p in rows],
            "classify": [p.classify_s for p in rows], "map": [p.map_s for p in rows],
            "total": [p.latency_s for p in rows]}
    return {k: (float(np.percentile(v, 50)) * 1e3, float(np.percentile(v, 95)) * 1e3) for k, v in cols.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=0.5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        simulate(root / "sim", SimConfig(fmt="mcap", buildings=1, minutes=args.minutes, contact_sheet=False,
                                         workers=2), progress=False)
        (log,) = sorted((root / "sim").rglob("*.mcap"))
        print(f"simulated {log.name}: {args.minutes:g} min, {log.stat().st_size / 1e6:.0f} MB in "
              f"{time.perf_counter() - t0:.0f} s")
        clf = cpu_profile_classifier(args.threads)
        results = {}
        for fmt in ("onnx", "pt2"):
            model_file = root / f"fc-RDF.{fmt}"
            model_file.write_bytes(export_bytes(clf, fmt, synthetic_manifest(fmt, clf.image_size)))
            model = load_live_model(model_file, threads=args.threads)
            sink = Collect()
            t1 = time.perf_counter()
            summary = LiveRunner(open_live_source(log), model, [sink]).run()
            wall = time.perf_counter() - t1
            results[fmt] = steps_ms(sink.rows)
            print(f"{fmt}: {summary.frames} frames of {summary.camera_messages} camera messages in {wall:.1f} s "
                  f"({summary.sampling['sample_hz']:.2f} Hz samples)")
        print(f"threads {args.threads}, load average {os.getloadavg()[0]:.1f} (other work on the machine inflates "
              "the tails)")
        base = results["onnx"]["total"][1]
        for fmt, steps in results.items():
            parts = ", ".join(f"{k} {p50:.1f}/{p95:.1f}" for k, (p50, p95) in steps.items() if k != "total")
            p50, p95 = steps["total"]
            print(f"{fmt:>5} per frame p50 {p50:.1f} ms, p95 {p95:.1f} ms (x{p95 / base:.2f} vs onnx p95; goal p95 < "
                  f"{GOAL_P95_MS:g} ms: {'met' if p95 < GOAL_P95_MS else 'NOT met'}); steps p50/p95 ms: {parts}")


if __name__ == "__main__":
    main()
