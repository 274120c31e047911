"""Factory for small but real datasets (real Parquet manifests and PNG files), shared by the test suites.

``make_dataset`` writes what `gonogo-data ingest` would write, without going through a log: use it where a
test needs a dataset but is not about ingest. Images are learnable on purpose: a traversable frame shows an
open floor, a blocked frame a wall-like block in the lower middle of the view.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from pipeline import __version__
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.images import write_png
from pipeline.dataset.manifest import write_frames_part, write_recordings
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES, RECORDINGS


@dataclass(frozen=True)
class FactoryDataset:
    layout: DatasetLayout
    truth: dict[str, bool]  # unflipped frame_id -> traversable
    buildings: tuple[str, ...]


def synthetic_view(traversable: bool, rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """An RGB view: open floor (GO) or a block across the robot's path (NO GO)."""
    img = np.empty((size, size, 3), np.uint8)
    wall, floor = rng.integers(90, 200, 3), rng.integers(40, 160, 3)
    horizon = int(size * rng.uniform(0.40, 0.55))
    img[:horizon] = wall
    img[horizon:] = floor
    if not traversable:
        top = int(size * rng.uniform(0.25, 0.45))
        left, right = int(size * rng.uniform(0.15, 0.3)), int(size * rng.uniform(0.7, 0.85))
        img[top:, left:right] = np.clip(wall.astype(int) - 40, 0, 255)
    noise = rng.integers(-12, 13, img.shape)
    return np.clip(img.astype(int) + noise, 0, 255).astype(np.uint8)


def make_dataset(
    root: Path,
    buildings: tuple[str, ...] = ("alpha", "beta", "gamma"),
    recordings_per_building: int = 1,
    frames_per_recording: int = 60,
    seed: int = 0,
    image_size: int = 128,
) -> FactoryDataset:
    """Write a dataset: per recording, alternating stretches of driving (positive) and stopping."""
    rng = np.random.default_rng(seed)
    layout = open_dataset(root, create=True)
    truth: dict[str, bool] = {}
    rec_rows = []
    for b_i, building in enumerate(buildings):
        for r_i in range(recordings_per_building):
            rec_id = f"rec{b_i:02d}{r_i:02d}{seed:04d}"
            t0 = 1_700_000_000_000_000_000 + b_i * 10**12 + r_i * 10**11
            cols: dict[str, list[object]] = {n: [] for n in FRAMES.names}
            positives = 0
            for i in range(frames_per_recording):
                stamp = t0 + i * 333_333_333
                driving = (i // 12) % 2 == 0
                traversable = driving or rng.random() < 0.4
                speed = float(rng.uniform(0.4, 0.7)) if driving else 0.0
                auto = "positive" if driving and 5 <= i % 24 <= 8 else "unlabeled"
                positives += auto == "positive"
                rel = layout.image_relpath(rec_id, stamp, "front")
                write_png(layout.resolve(rel), synthetic_view(traversable, rng, image_size))
                for flipped in (False, True):
                    fid = f"{rec_id}:{stamp}:front" + (":flip" if flipped else "")
                    row = {
                        "frame_id": fid, "recording_id": rec_id, "building": building, "sample_index": i,
                        "stamp_ns": stamp, "log_time_ns": stamp + 5_000_000, "source_index": i * 5,
                        "lens": "front", "flipped": flipped, "image_path": rel, "speed_mps": speed,
                        "speed_source": "odometry_twist", "x_m": 0.1 * i, "y_m": 0.0, "yaw_rad": 0.0,
                        "auto_label": auto, "map_x_m": float("nan"), "map_y_m": float("nan"),
                        "map_yaw_rad": float("nan"), "map_std_m": float("nan"),
                        "view_group": None,  # random images: no near-duplicates
                    }
                    for k, v in row.items():
                        cols[k].append(v)
                truth[f"{rec_id}:{stamp}:front"] = traversable
            write_frames_part(layout, rec_id, FRAMES.from_columns(cols))
            rec_rows.append({
                "recording_id": rec_id, "path": f"{building}/rec{r_i}.bag", "name": f"rec{r_i}.bag",
                "size_bytes": 1, "fingerprint": rec_id, "format": "rosbag1", "camera_topic": "/camera",
                "camera_type": "sensor_msgs/msg/CompressedImage", "motion_topic": "/odom",
                "motion_type": "nav_msgs/msg/Odometry", "camera_messages": frames_per_recording * 5,
                "motion_messages": frames_per_recording * 10, "duration_s": frames_per_recording / 3,
                "time_base": "header", "header_log_offset_s": 0.005, "camera_profile": "theta-s-1280",
                "lens": "front", "image_size": image_size, "fps": 3.0, "v_th": 0.3, "past": 5, "future": 3,
                "building": building, "frames": frames_per_recording, "auto_positive": positives,
                "ingested_at": datetime.now(UTC).isoformat(timespec="seconds"), "tool_version": __version__,
            })
    write_recordings(layout, RECORDINGS.from_rows(rec_rows))
    return FactoryDataset(layout, truth, buildings)
