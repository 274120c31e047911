"""Render rate of the simulator's THETA S camera, against a naive per-pixel ray caster measured in the same run.

Three figures, all at 1280x720 with JPEG encoding (quality 90) of every frame:

1. ``render``: frames/s of the azimuth-ray renderer in one process (render, upscale, JPEG), along a real drive;
2. ``simulate``: frames/s of the whole ``simulate`` (drive, truth, render, JPEG, rosbag1 writing) with
   ``--workers`` render processes, and the time it implies for 10 simulated minutes (9,000 frames; target < 300 s);
3. ``naive``: frames/s of a per-pixel caster (every lens pixel marches its own ray through the grid, same
   shading), on a few frames; the ratio ``render / naive`` is the speed-up.

    .venv/bin/python -m benchmarks.bench_simulator [--frames 300] [--sim-seconds 40] [--workers 2]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from simulator.camera import AE_TARGET, CAMERAS, Renderer
from simulator.floorplan import generate_building
from simulator.robot import drive
from simulator.simulate import SimConfig, simulate
from simulator.world import CAMERA_HEIGHT_M


def naive_render_small(r: Renderer, x: float, y: float, yaw: float, chunk: int = 4096) -> np.ndarray:
    """Per-pixel baseline: each lens pixel casts its own ray (exact azimuth) and finds its first hit by testing
    every sample along it (no shared azimuth rays, no horizon table)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cos_a = (cy * r.pix_cos - sy * r.pix_sin).astype(np.float64)
    sin_a = (sy * r.pix_cos + cy * r.pix_sin).astype(np.float64)
    n = cos_a.shape[0]
    cells = np.empty((n, r.K), np.int32)
    hit = np.empty(n, np.int64)
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        c = r.ray_cells(x, y, cos_a[s:e], sin_a[s:e])
        cells[s:e] = c
        h = r.level_h[r.level_flat[c]]
        z = CAMERA_HEIGHT_M + r.d[None, :] * r.pix_tan[s:e, None].astype(np.float64)
        below = z <= h
        first = below.argmax(axis=1)
        hit[s:e] = np.where(below.any(axis=1), first, r.K)
    col = r.shade(x, y, cells, np.arange(n), cos_a.astype(np.float32), sin_a.astype(np.float32), r.pix_tan, hit)
    col *= np.float32(np.clip(AE_TARGET / max(float(col.mean()), 1.0), 0.5, 2.2))  # the same auto-exposure
    col += r.noise[0]
    small = np.zeros((r.lens_px * 2 * r.lens_px, 3), np.uint8)
    small[r.pix_pos] = np.clip(col, 0, 255).astype(np.uint8)
    return small.reshape(r.lens_px, 2 * r.lens_px, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="frames for the single-process render rate")
    ap.add_argument("--naive-frames", type=int, default=3, help="frames for the per-pixel baseline")
    ap.add_argument("--sim-seconds", type=float, default=40.0, help="simulated seconds for the end-to-end rate")
    ap.add_argument("--workers", type=int, default=2, help="render processes for the end-to-end rate")
    args = ap.parse_args()

    profile = CAMERAS["theta-s-1280"]
    building = generate_building("bench", 1234)
    traj = drive(building, building.start_poses[0], args.frames / 15.0 + 1.0, seed=5)
    t = np.arange(args.frames) / 15.0
    xs, ys, yaws, _ = traj.at(t)
    r = Renderer(building, profile)
    # moving frames only, so the standing-still cache does not flatter the figure
    moving = [(float(a), float(b), float(c) + 1e-9 * i) for i, (a, b, c) in enumerate(zip(xs, ys, yaws, strict=True))]
    params = [cv2.IMWRITE_JPEG_QUALITY, 90]
    t0 = time.perf_counter()
    c0 = time.process_time()
    nbytes = 0
    for i, (x, y, yaw) in enumerate(moving):
        frame = r.render(x, y, yaw, i)
        nbytes += len(cv2.imencode(".jpg", frame, params)[1])
    fast_s = time.perf_counter() - t0
    fast_cpu_ms = (time.process_time() - c0) / len(moving) * 1000
    fast_fps = len(moving) / fast_s

    t0 = time.perf_counter()
    diffs = []
    for i in range(args.naive_frames):
        x, y, yaw = moving[i * 7 % len(moving)]
        slow = r.compose(naive_render_small(r, x, y, yaw))
        cv2.imencode(".jpg", slow, params)
        diffs.append(float(np.abs(slow.astype(int) - r.render(x, y, yaw, 0).astype(int)).mean()))
    naive_s = time.perf_counter() - t0
    naive_fps = args.naive_frames / naive_s

    with tempfile.TemporaryDirectory() as tmp:
        cfg = SimConfig(fmt="rosbag1", buildings=1, minutes=args.sim_seconds / 60.0, workers=args.workers,
                        contact_sheet=False)
        before = os.times()
        rep = simulate(Path(tmp) / "out", cfg, progress=False)
        after = os.times()
        sim_fps = rep.frames / rep.elapsed_s
        cpu = (after.user + after.system + after.children_user + after.children_system
               - before.user - before.system - before.children_user - before.children_system)
        sim_cpu_ms = cpu / rep.frames * 1000

    print(f"machine load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (figures are wall-clock)")
    print(f"render (1 process, 1280x720 + JPEG q90): {fast_fps:.1f} frames/s over {len(moving)} moving frames "
          f"({fast_cpu_ms:.0f} CPU ms/frame, {nbytes / len(moving) / 1024:.0f} KiB/frame)")
    print(f"naive per-pixel caster (same shading):   {naive_fps:.2f} frames/s over {args.naive_frames} frames "
          f"(mean |difference| {np.mean(diffs):.1f} grey levels)")
    print(f"speed-up render / naive: {fast_fps / naive_fps:.1f}x")
    print(f"simulate end to end ({args.workers} workers, rosbag1 JPEG): {sim_fps:.1f} frames/s "
          f"({rep.frames} frames in {rep.elapsed_s:.1f} s) -> 9,000 frames (10 min at 15 fps) in "
          f"{9000 / sim_fps:.0f} s (target < 300 s); {sim_cpu_ms:.0f} CPU ms/frame, i.e. "
          f"{9000 * sim_cpu_ms / 1000 / 2:.0f} s for 9,000 frames on 2 otherwise idle cores")


if __name__ == "__main__":
    main()
