"""Run every benchmark in turn (``make bench``), each in its own process, and print their figures.

The quick set runs by default (about 15-25 minutes on 2 cores). ``--all`` adds the demo-size Table IV
ablation (up to an hour) and the 1 GB memory run at full size. Each benchmark prints a ratio against a
baseline measured in the same run; see each module's docstring for what it measures.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

QUICK = [
    ["benchmarks.bench_ingest", "--seconds", "60"],
    ["benchmarks.bench_ingest_jobs", "--seconds", "20"],
    ["benchmarks.bench_ingest_memory", "--small-mb", "100", "--large-mb", "400"],
    ["benchmarks.bench_simulator"],
    ["benchmarks.bench_labels"],
    ["benchmarks.bench_export"],
    ["benchmarks.bench_training"],
    ["benchmarks.bench_app_latency", "--frames", "100000", "--presses", "20"],
    ["benchmarks.bench_model_export", "--seconds", "2"],
    ["benchmarks.bench_live", "--minutes", "0.5"],
    ["benchmarks.bench_labelling", "--ui-frames", "30"],
]
FULL = [
    ["benchmarks.bench_ingest"],
    ["benchmarks.bench_ingest_jobs"],
    ["benchmarks.bench_ingest_memory"],
    ["benchmarks.bench_simulator"],
    ["benchmarks.trivial_baseline"],
    ["benchmarks.bench_labels"],
    ["benchmarks.bench_export"],
    ["benchmarks.bench_training"],
    ["benchmarks.bench_app_latency"],
    ["benchmarks.bench_labelling", "--model-effect"],
    ["benchmarks.bench_ablation"],
    ["benchmarks.bench_model_export"],
    ["benchmarks.bench_live", "--minutes", "2"],
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="full sizes, plus the trivial baseline and the ablation")
    args = ap.parse_args()
    failed = []
    for cmd in FULL if args.all else QUICK:
        print(f"\n=== python -m {' '.join(cmd)}", flush=True)
        start = time.monotonic()
        rc = subprocess.call([sys.executable, "-m", *cmd])
        print(f"=== {cmd[0]}: exit {rc} in {time.monotonic() - start:.0f} s", flush=True)
        if rc:
            failed.append(cmd[0])
    if failed:
        print(f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
