"""Key-to-next-image latency of the labelling app in a real browser, on a generated 100,000-frame dataset.

Runs the real ``streamlit run labeling_app`` server and headless Debian chromium (Playwright), presses ``g``
(GO: a committed label, then the next frame) and ``Right`` (next without labelling), and times each key press
until the next frame's image is fully shown. The baseline is the same measurement, in the same run, on a
1,000-frame dataset; the ratio shows what the dataset's size costs.

    .venv/bin/python -m benchmarks.bench_app_latency [--frames 100000] [--presses 40]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa

from pipeline import __version__
from pipeline.curation.split import make_split
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.images import write_png
from pipeline.dataset.manifest import write_frames_part, write_recordings
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES, RECORDINGS
from tests.factories import synthetic_view
from tests.labeling_app.browser import chromium_page, press_and_wait, streamlit_server, wait_ready

T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 333_333_333


def generate_dataset(root: Path, n_frames: int, *, recordings: int = 100, buildings: int = 5,
                     distinct_images: int = 24, seed: int = 0) -> DatasetLayout:
    """A dataset of ``n_frames`` sampled frames (plus flipped twins) sharing a few distinct PNGs, and its split."""
    rng = np.random.default_rng(seed)
    layout = open_dataset(root, create=True)
    images = [layout.image_relpath("shared", k, "front") for k in range(distinct_images)]
    for k, rel in enumerate(images):
        write_png(layout.resolve(rel), synthetic_view(k % 3 != 0, rng))
    per = n_frames // recordings
    rec_rows = []
    for r in range(recordings):
        rid, building = f"bench{r:04d}", f"b{r % buildings}"
        i = np.arange(per)
        stamps = T0_NS + r * 10**12 + i * PERIOD_NS
        driving = (i // 12) % 2 == 0
        auto = np.where(driving & (i % 24 >= 5) & (i % 24 <= 8), "positive", "unlabeled")
        ids = np.char.add(np.char.add(f"{rid}:", stamps.astype(str)), ":front")
        n2 = 2 * per
        cols = {
            "frame_id": np.concatenate([ids, np.char.add(ids, ":flip")]).tolist(),
            "recording_id": [rid] * n2, "building": [building] * n2,
            "sample_index": pa.array(np.tile(i, 2), pa.int32()), "stamp_ns": pa.array(np.tile(stamps, 2), pa.int64()),
            "log_time_ns": pa.array(np.tile(stamps + 5_000_000, 2), pa.int64()),
            "source_index": pa.array(np.tile(i * 5, 2), pa.int64()), "lens": ["front"] * n2,
            "flipped": [False] * per + [True] * per,
            "image_path": [images[(r * 7 + k) % distinct_images] for k in range(per)] * 2,
            "speed_mps": np.tile(np.where(driving, rng.uniform(0.4, 0.7, per), 0.0), 2),
            "speed_source": ["odometry_twist"] * n2, "x_m": np.tile(0.1 * i, 2), "y_m": np.zeros(n2),
            "yaw_rad": np.zeros(n2), "auto_label": np.tile(auto, 2).tolist(),
            "map_x_m": np.full(n2, np.nan), "map_y_m": np.full(n2, np.nan), "map_yaw_rad": np.full(n2, np.nan),
            "map_std_m": np.full(n2, np.nan),
            "view_group": pa.array([None] * n2, pa.int32()),
        }
        write_frames_part(layout, rid, FRAMES.from_columns(cols))
        rec_rows.append({
            "recording_id": rid, "path": f"{building}/{rid}.bag", "name": f"{rid}.bag", "size_bytes": 1,
            "fingerprint": rid, "format": "rosbag1", "camera_topic": "/camera",
            "camera_type": "sensor_msgs/msg/CompressedImage", "motion_topic": "/odom",
            "motion_type": "nav_msgs/msg/Odometry", "camera_messages": per * 5, "motion_messages": per * 10,
            "duration_s": per / 3, "time_base": "header", "header_log_offset_s": 0.005,
            "camera_profile": "theta-s-1280", "lens": "front", "image_size": 128, "fps": 3.0, "v_th": 0.3,
            "past": 5, "future": 3, "building": building, "frames": per,
            "auto_positive": int((auto == "positive").sum()),
            "ingested_at": datetime.now(UTC).isoformat(timespec="seconds"), "tool_version": __version__,
        })
    write_recordings(layout, RECORDINGS.from_rows(rec_rows))
    make_split(layout, [f"b{buildings - 1}"], seed=seed)
    return layout


def measure(layout: DatasetLayout, presses: int, workdir: Path) -> dict[str, list[float]]:
    """Seconds from key press to the next frame fully shown, for ``g`` and ``Right``."""
    out: dict[str, list[float]] = {"g": [], "ArrowRight": []}
    with streamlit_server(layout.root, "bench", log=workdir / f"server-{layout.root.name}.log") as url, \
            chromium_page() as page:
        page.goto(url)
        shown = wait_ready(page, timeout_ms=180_000)
        for key in ("g", "ArrowRight"):
            for n in range(presses + 3):
                shown, dt = press_and_wait(page, key, shown)
                if n >= 3:  # the first presses warm caches and the chart renderer
                    out[key].append(dt)
                time.sleep(0.05)
    return out


def _summary(xs: list[float]) -> tuple[float, float]:
    ms = sorted(x * 1000 for x in xs)
    return statistics.median(ms), ms[min(len(ms) - 1, round(0.95 * (len(ms) - 1)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--baseline-frames", type=int, default=1_000)
    ap.add_argument("--presses", type=int, default=40)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="gonogo-bench-app-") as tmp:
        work = Path(tmp)
        t = time.perf_counter()
        big = generate_dataset(work / "big", a.frames)
        gen_s = time.perf_counter() - t
        small = generate_dataset(work / "small", a.baseline_frames, recordings=10)
        print(f"generated {a.frames:,} frames (+ flipped twins) in {gen_s:.1f} s")
        base = measure(small, a.presses, work)
        full = measure(big, a.presses, work)
    for key, name in (("g", "GO label + next"), ("ArrowRight", "next (no label)")):
        bm, bp = _summary(base[key])
        fm, fp = _summary(full[key])
        print(f"{name:18s} {a.frames:>7,} frames: median {fm:6.1f} ms  p95 {fp:6.1f} ms | "
              f"{a.baseline_frames:,} frames: median {bm:6.1f} ms  p95 {bp:6.1f} ms | ratio {fm / bm:4.2f}x")


if __name__ == "__main__":
    main()
