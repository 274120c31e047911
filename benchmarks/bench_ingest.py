"""Ingest speed: our engine against a naive baseline, on generated JPEG logs, in the same process.

Generates ROS1 bags of THETA S-like dual-fisheye JPEG frames (1280x720 and 1920x1080, 15 fps, textured content,
odometry at 30 Hz), then times

- **ours**: ``gonogo-data ingest`` (library call): grid sampling at 3 fps, only sampled frames decoded, libjpeg
  reduced decoding, ``--workers`` threads, PNGs + manifests written;
- **naive**: one thread decodes *every* message at full size, crops, masks, rotates and resizes it, and writes
  the PNG of every fifth one (what "take every 5th message" tools do, minus their other shortcuts).

Prints input messages/s for both and the speed-up ratio (target: at least 5x).

    python -m benchmarks.bench_ingest [--seconds 180] [--workers 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from pipeline.dataset.images import write_png
from pipeline.ingest.crop import resolve_crop, theta_geometry
from pipeline.ingest.engine import IngestParams, ingest_paths
from pipeline.readers.decode import decode_frame
from pipeline.readers.sources import discover_sources, open_source
from simulator.writers import LogWriter, OdomSample

T0 = 1_700_000_000_000_000_000
S = 1_000_000_000


def textured_theta_frames(width: int, n: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` distinct BGR dual-fisheye frames with natural-image-like texture inside both circles."""
    rng = np.random.default_rng(seed)
    height = width * 9 // 16
    big = cv2.GaussianBlur(rng.integers(0, 256, (height * 2, width * 2, 3), dtype=np.uint8), (0, 0), 3)
    yy, xx = np.mgrid[0:height, 0:width]
    mask = np.zeros((height, width), bool)
    for lens in ("front", "back"):
        cx, cy, r, _ = theta_geometry(width, lens)
        mask |= (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
    frames = []
    for i in range(n):
        dx, dy = (i * 37) % width, (i * 23) % height
        img = big[dy:dy + height, dx:dx + width].copy()
        grad = (np.linspace(40, 200, width)[None, :, None] * np.ones((height, 1, 1))).astype(np.int16)
        img = np.clip(img.astype(np.int16) // 2 + grad // 2, 0, 255).astype(np.uint8)
        cv2.circle(img, (width // 4 + (i * 5) % 100, width // 4), width // 20, (20, 200, 240), -1)
        img[~mask] = 0
        frames.append(img)
    return frames


def write_jpeg_log(path: Path, width: int, seconds: float, *, fps: float = 15.0, quality: int = 90,
                   distinct: int = 45) -> int:
    """A ROS1 bag with ``seconds`` of JPEG frames at ``fps`` and odometry at 30 Hz; returns its size in bytes."""
    jpegs = [cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes()
             for f in textured_theta_frames(width, distinct)]
    n_frames, n_odom = int(seconds * fps), int(seconds * 30) + 30
    events: list[tuple[int, int, int]] = [(T0 + round(i * S / fps) + 20_000_000, 0, i) for i in range(n_frames)]
    events += [(T0 + round((k / 30 - 0.5) * S) + 2_000_000, 1, k) for k in range(n_odom)]
    events.sort()
    with LogWriter(path, "rosbag1") as w:
        for log_ns, kind, i in events:
            if kind == 0:
                w.write_camera_message(log_ns, log_ns - 20_000_000, jpegs[i % distinct], "jpeg")
            else:
                t = i / 30 - 0.5
                v = 0.5 + 0.3 * np.sin(t / 5)
                w.write_odom(OdomSample(log_ns, log_ns - 2_000_000, 0.5 * t, 0.0, 0.0, float(v), 0.0))
    return path.stat().st_size


def naive_ingest(log: Path, out: Path, width: int, every: int = 5) -> int:
    """Decode every message at full size, crop, resize; write every ``every``-th one. Returns messages read."""
    (spec,), _ = discover_sources([log])
    crop = resolve_crop(f"theta-s-{width}", width, width * 9 // 16)
    n = 0
    with open_source(spec) as reader:
        topic = next(t.topic for t in reader.topics() if t.msgtype.endswith("CompressedImage"))
        for raw in reader.iter_camera(topic):
            img = crop.apply(decode_frame(raw, 1))
            if n % every == 0:
                write_png(out / f"{raw.index}.png", img)
            n += 1
    return n


def bench(width: int, seconds: float, workers: int, work: Path) -> tuple[float, float, int]:
    log = work / f"theta_{width}" / "run.bag"
    log.parent.mkdir(parents=True)
    size = write_jpeg_log(log, width, seconds)
    n_msgs = int(seconds * 15)
    print(f"\n{width}x{width * 9 // 16}: {n_msgs} JPEG messages ({seconds:.0f} s at 15 fps), {size / 1e6:.0f} MB")
    t = time.perf_counter()
    results = ingest_paths([log], work / f"ds_{width}", IngestParams(camera=f"theta-s-{width}", workers=workers,
                                                                      preview=False))
    ours = time.perf_counter() - t
    assert results[0].ok, results[0].error
    t = time.perf_counter()
    (work / f"naive_{width}").mkdir()
    naive_n = naive_ingest(log, work / f"naive_{width}", width)
    naive = time.perf_counter() - t
    assert naive_n == n_msgs
    frames = results[0].frames
    print(f"  ours : {ours:6.2f} s  {n_msgs / ours:7.1f} messages/s  {frames / ours:6.1f} sampled frames/s")
    print(f"  naive: {naive:6.2f} s  {n_msgs / naive:7.1f} messages/s  {frames / naive:6.1f} sampled frames/s")
    print(f"  speed-up: {naive / ours:.1f}x (target >= 5x)")
    return ours, naive, n_msgs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=180.0, help="log length per size (s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="work folder to keep (default: a temp folder)")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="gonogo-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        warm = work / "warmup" / "run.bag"  # one-time costs (imports, thread start-up) out of both timings
        warm.parent.mkdir(parents=True)
        write_jpeg_log(warm, 1280, 2)
        ingest_paths([warm], work / "ds_warmup", IngestParams(camera="theta-s-1280", preview=False))
        naive_ingest(warm, warm.parent, 1280)
        rows = [(w, *bench(w, args.seconds, args.workers, work)) for w in (1280, 1920)]
        print("\nsize       ours msg/s  naive msg/s  ratio")
        for w, ours, naive, n in rows:
            print(f"{w:<10} {n / ours:10.1f} {n / naive:12.1f} {naive / ours:6.1f}x")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
