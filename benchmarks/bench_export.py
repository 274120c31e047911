"""Speed and memory of `gonogo-data export`, every format, on a demo-size dataset; baseline in the same run.

The dataset is the demo's size (5 buildings x 2 recordings x 2 minutes at 3 fps: 3,600 frames, 7,200 with the
flipped twins), made by the test factory, split, with a few hand labels. Each export runs in its own process
(``--include all --flipped``, every frame and twin, except imagefolder: ``--flipped``; mcap: one recording), which
reports its wall time and peak RSS. The **baseline** is copying the same PNG files with ``shutil.copyfile``: the
ratio says what an export costs over moving the bytes. Memory is bounded if the hf export of a dataset ``--scale``
times larger peaks at about the same RSS.

    python -m benchmarks.bench_export [--frames 360] [--scale 4]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.curation.split import make_split
from pipeline.dataset.manifest import read_frames, read_recordings
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout
from tests.factories import make_dataset

REPO = Path(__file__).resolve().parents[1]
CHILD = """
import json, resource, sys, time
from pathlib import Path
from pipeline.dataset.directory import open_dataset
from pipeline.export.run import FormatOptions, export_dataset
from pipeline.export.select import ExportOptions
root, fmt, out, include, flipped, recording = sys.argv[1:7]
t = time.perf_counter()
r = export_dataset(open_dataset(Path(root)), fmt, Path(out),
                   ExportOptions(include=include, flipped=flipped == "1"), FormatOptions(recording=recording or None))
print(json.dumps({"s": time.perf_counter() - t, "frames": r.frames, "mb": r.bytes / 1e6,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def build(root: Path, frames: int) -> Path:
    ds = make_dataset(root, buildings=("a", "b", "c", "d", "e"), recordings_per_building=2,
                      frames_per_recording=frames)
    make_split(ds.layout, ["e"], val_buildings=["d"], positives=50, negatives=50)
    store = LabelStore(ds.layout.labels_db)
    store.add_many(((f, "no_go") for f in sorted(ds.truth)[: frames // 4]), "bench")
    return ds.layout.root


def run(root: Path, fmt: str, out: Path, include: str, flipped: bool, recording: str = "") -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", CHILD, str(root), fmt, str(out), include, "1" if flipped else "0",
                           recording], env=env, check=True, capture_output=True, text=True)
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def copy_baseline(root: Path, dest: Path) -> float:
    """Seconds to copy every frame's PNG (each twin once more, as the exports write it)."""
    frames = read_frames(DatasetLayout(root), columns=["image_path"])
    paths = [str(p) for p in frames.column("image_path").to_pylist()]
    dest.mkdir()
    t = time.perf_counter()
    for i, rel in enumerate(paths):
        shutil.copyfile(root / rel, dest / f"{i}.png")
    os.sync()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=360, help="frames per recording (360: 2 minutes at 3 fps)")
    ap.add_argument("--scale", type=int, default=4, help="the larger dataset for the memory check, times larger")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        root = build(base / "ds", args.frames)
        rec = str(read_recordings(DatasetLayout(root)).column("recording_id")[0])
        copy_s = copy_baseline(root, base / "copy")
        n_files = len(list((base / "copy").iterdir()))
        print(f"dataset: {n_files} frames incl. flipped twins ({10 * args.frames} unflipped); baseline: copying "
              f"their PNGs {copy_s:.2f} s ({n_files / copy_s:.0f} files/s)")
        print(f"{'format':12s} {'frames':>7s} {'s':>7s} {'frames/s':>9s} {'x copy':>7s} {'MB out':>7s} "
              f"{'peak RSS MB':>11s}")
        jobs = [("hf", "all", True, ""), ("imagefolder", "auto", True, ""), ("labelstudio", "all", True, ""),
                ("cvat", "all", True, ""), ("mcap", "auto", False, rec)]
        for fmt, include, flipped, recording in jobs:
            out = base / ("out.zip" if fmt == "cvat" else "out.mcap" if fmt == "mcap" else f"out-{fmt}")
            r = run(root, fmt, out, include, flipped, recording)
            per_copy = (r["s"] / r["frames"]) / (copy_s / n_files)
            print(f"{fmt:12s} {r['frames']:7.0f} {r['s']:7.2f} {r['frames'] / r['s']:9.0f} {per_copy:7.2f} "
                  f"{r['mb']:7.1f} {r['rss_mb']:11.0f}")
        big = build(base / "big", args.frames * args.scale)
        small_r = run(root, "hf", base / "hf-small", "all", True)
        big_r = run(big, "hf", base / "hf-big", "all", True)
        print(f"memory: hf export of {small_r['frames']:.0f} frames peaks at {small_r['rss_mb']:.0f} MB, of "
              f"{big_r['frames']:.0f} frames ({args.scale}x) at {big_r['rss_mb']:.0f} MB "
              f"(ratio {big_r['rss_mb'] / small_r['rss_mb']:.2f})")


if __name__ == "__main__":
    main()
