"""Ground-truth files of a simulation: per-frame truth, true occupancy maps, odometry-to-map transforms, labels.

- ``<recording>.truth.parquet`` (table :data:`schemas.tables.TRUTH`): one row per camera frame written.
- ``map.pgm`` + ``map.yaml``: the building's true occupancy in ROS ``map_server`` format, written by
  :func:`schemas.mapserver.write_map_server` (free 254, occupied 0; drops count as occupied; the image's top row is
  the map's largest ``y``).
- ``odom_to_map.yaml``: ``recordings: {<recording name>: {x, y, yaw}}`` with ``p_map = R(yaw) p_odom + (x, y)``.
- ``truth_labels.csv``: ``recording,stamp_ns,label`` (``go``/``no_go``), one row per camera frame, for
  ``gonogo-data labels import``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import yaml

from schemas.io import atomic_write_text, write_parquet
from schemas.mapserver import OCC_FREE, OCC_OCCUPIED, MapServerMeta, write_map_server
from schemas.tables import TRUTH
from simulator.world import Building


@dataclass(frozen=True, eq=False)
class FrameTruth:
    """Truth per camera frame of one recording (arrays of equal length)."""

    stamp_ns: npt.NDArray[np.int64]
    log_time_ns: npt.NDArray[np.int64]
    traversable: npt.NDArray[np.bool_]
    reason: tuple[str, ...]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    yaw: npt.NDArray[np.float64]
    speed: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


def write_truth(path: Path, truth: FrameTruth) -> None:
    """Write a recording's per-frame truth (table ``truth``) atomically."""
    yaw = np.arctan2(np.sin(truth.yaw), np.cos(truth.yaw))
    table = TRUTH.from_columns(
        {
            "frame_index": np.arange(len(truth), dtype=np.int64),
            "stamp_ns": truth.stamp_ns,
            "log_time_ns": truth.log_time_ns,
            "traversable": truth.traversable,
            "reason": list(truth.reason),
            "x_m": truth.x,
            "y_m": truth.y,
            "yaw_rad": yaw,
            "speed_mps": truth.speed,
        },
        where=path,
    )
    write_parquet(TRUTH, table, path)


def occupancy_grid(building: Building) -> npt.NDArray[np.int8]:
    """A building's true occupancy as ``nav_msgs/OccupancyGrid`` data: occupied 100, free 0, row 0 = smallest ``y``."""
    grid: npt.NDArray[np.int8] = np.where(building.occupied(), OCC_OCCUPIED, OCC_FREE).astype(np.int8)
    return grid


def write_map(building: Building, yaml_path: Path) -> MapServerMeta:
    """Write a building's true occupancy as ``map.yaml`` + ``map.pgm`` (named by the YAML's stem), map_server format.

    Returns:
        The metadata written to the YAML.
    """
    origin = (float(building.origin[0]), float(building.origin[1]), 0.0)
    return write_map_server(yaml_path, occupancy_grid(building), float(building.resolution), origin)


def write_odom_to_map(path: Path, starts: Mapping[str, tuple[float, float, float]]) -> None:
    """Write ``odom_to_map.yaml``: per recording the map pose of its odometry frame's origin."""
    doc = {"recordings": {name: {"x": float(x), "y": float(y), "yaw": float(math.atan2(math.sin(yaw), math.cos(yaw)))}
                          for name, (x, y, yaw) in starts.items()}}
    atomic_write_text(path, yaml.safe_dump(doc, sort_keys=True))


def write_truth_labels(path: Path, rows: Iterable[tuple[str, npt.ArrayLike, npt.ArrayLike]]) -> int:
    """Write ``truth_labels.csv`` from ``(recording, stamps, traversable)`` per recording; returns the row count."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["recording", "stamp_ns", "label"])
    n = 0
    for name, stamps, trav in rows:
        for s, t in zip(np.asarray(stamps).tolist(), np.asarray(trav).tolist(), strict=True):
            writer.writerow([name, int(s), "go" if t else "no_go"])
            n += 1
    atomic_write_text(path, buf.getvalue())
    return n
