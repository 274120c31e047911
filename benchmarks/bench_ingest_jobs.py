"""Many logs at once: 8 simulated logs ingested one after another vs ``--jobs 2`` (and a dask LocalCluster of 2
workers), in the same run, on the same logs; plus the cost of the driver's commit as the dataset grows.

The logs are ROS1 bags of THETA S-like 1280x720 JPEG frames at 15 fps with odometry at 30 Hz
(:func:`benchmarks.bench_ingest.write_jpeg_log`). Each mode ingests all 8 into a fresh dataset (previews off);
imports and the workers' start-up are warmed on a small log first, so the figures are the steady state (a
``--jobs`` call pays about a second more to start its workers' forkserver, a dask call a few seconds to start its
cluster). The modes run in turn, ``--repeat`` times, and the best run of each counts (a neighbour's busy moment
then hits no mode alone). The three datasets are checked to be the same. Prints messages/s and input MB/s per
mode and the ratio against one after another, then the commit's time per source at 8 and at 2,000 recordings (the driver
rewrites ``recordings.parquet`` once per finished source).

    python -m benchmarks.bench_ingest_jobs [--logs 8] [--seconds 30] [--jobs 2] [--repeat 2] [--no-dask]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from benchmarks.bench_ingest import write_jpeg_log
from pipeline.dataset.manifest import read_frames, read_recordings, write_recordings
from pipeline.ingest.engine import IngestParams, ingest_paths
from pipeline.ingest.jobs import cores
from pipeline.ingest.store import RowCommit, commit_rows
from schemas.layout import DatasetLayout
from schemas.tables import RECORDINGS


def run_mode(logs: Path, ds: Path, jobs: int, executor: str) -> float:
    params = IngestParams(camera="theta-s-1280", preview=False, workers=0)
    start = time.perf_counter()
    results = ingest_paths([logs], ds, params, jobs=jobs, executor=executor)
    took = time.perf_counter() - start
    bad = [r.error for r in results if not r.ok]
    assert not bad, bad
    return took


def commit_ms(ds: Path, n_rows: int, repeat: int = 5) -> float:
    """Milliseconds of one driver commit on a recordings table of ``n_rows`` rows (copies of a real row)."""
    layout = DatasetLayout(ds)
    row = read_recordings(layout).to_pylist()[0]
    rows = [{**row, "recording_id": f"{k:016x}", "path": f"/logs/r{k}.bag"} for k in range(n_rows)]
    write_recordings(layout, RECORDINGS.from_rows(rows, layout.recordings))
    start = time.perf_counter()
    for k in range(repeat):
        commit_rows(layout, [RowCommit(Path(f"/logs/r{k}.bag"), f"{k:016x}", rows[k], frozenset())])
    return (time.perf_counter() - start) / repeat * 1000


def cluster_s(jobs: int) -> float:
    """Seconds to start and stop the dask LocalCluster an ``--executor dask`` call starts (no task)."""
    from pipeline.ingest.dask_jobs import DaskExecutor

    start = time.perf_counter()
    with DaskExecutor(jobs):
        pass
    return time.perf_counter() - start


def same_dataset(a: Path, b: Path) -> bool:
    fa, fb = read_frames(DatasetLayout(a)), read_frames(DatasetLayout(b))
    key = ["recording_id", "frame_id"]
    if not fa.sort_by([(k, "ascending") for k in key]).equals(fb.sort_by([(k, "ascending") for k in key])):
        return False
    images = sorted(p.relative_to(a) for p in (a / "images").rglob("*.png"))
    return images == sorted(p.relative_to(b) for p in (b / "images").rglob("*.png")) and all(
        (a / p).read_bytes() == (b / p).read_bytes() for p in images)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=30.0, help="length of each log (s)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-dask", action="store_true", help="leave out the dask LocalCluster run")
    ap.add_argument("--repeat", type=int, default=2, help="runs per mode, in turn (the best counts)")
    ap.add_argument("--keep", type=Path, default=None, help="work folder to keep (default: a temp folder)")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="gonogo-bench-jobs-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        size = 0
        for i in range(args.logs):
            log = work / "logs" / f"b{i % 4}" / f"run{i}.bag"
            log.parent.mkdir(parents=True, exist_ok=True)
            size += write_jpeg_log(log, 1280, args.seconds + i * 0.5)  # lengths differ a little, as real logs do
        n_msgs = sum(int((args.seconds + i * 0.5) * 15) for i in range(args.logs))
        for k in range(2):
            warm = work / "warm" / f"w{k}" / "run.bag"
            warm.parent.mkdir(parents=True)
            write_jpeg_log(warm, 1280, 2 + k)
        modes = [("one after another", 1, "local"), (f"--jobs {args.jobs}", args.jobs, "local")]
        if not args.no_dask:
            modes.append((f"--executor dask ({args.jobs} workers)", args.jobs, "dask"))
        print(f"{args.logs} logs, {n_msgs} JPEG messages at 1280x720, {size / 1e6:.0f} MB, on {cores()} cores")
        for k, (_name, jobs, executor) in enumerate(modes):
            if executor == "local":  # warm the imports and the workers' forkserver
                run_mode(work / "warm", work / f"warm_ds{k}", jobs, executor)
        best = [float("inf")] * len(modes)
        for _rep in range(args.repeat):  # the modes in turn, so that a busy moment of the machine hits them alike
            for k, (_name, jobs, executor) in enumerate(modes):
                shutil.rmtree(work / f"ds{k}", ignore_errors=True)
                best[k] = min(best[k], run_mode(work / "logs", work / f"ds{k}", jobs, executor))
        print(f"best of {args.repeat} runs per mode:")
        timings = best
        for (name, _jobs, _executor), took in zip(modes, timings, strict=True):
            print(f"  {name:<30} {took:6.2f} s  {n_msgs / took:7.1f} messages/s  {size / 1e6 / took:6.1f} MB/s"
                  f"  {timings[0] / took:5.2f}x")
        for k in range(1, len(modes)):
            assert same_dataset(work / "ds0", work / f"ds{k}"), f"{modes[k][0]} gave another dataset"
        if not args.no_dask:
            print(f"  (the dask run includes its LocalCluster's start and stop: {cluster_s(args.jobs):.2f} s alone)")
        print("  the datasets are the same (frames tables and every image)")
        print(f"\nratio --jobs {args.jobs} vs one after another: {timings[0] / timings[1]:.2f}x")
        small, large = commit_ms(work / "ds0", args.logs), commit_ms(work / "ds0", 2000)
        per_source = timings[0] / args.logs * 1000
        print(f"driver commit per source: {small:.1f} ms at {args.logs} recordings, {large:.1f} ms at 2,000 "
              f"(an ingest here takes {per_source:.0f} ms per source)")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
