"""The map folder ``MAP_DIR``: what `gonogo-map costmap` writes and `plan` / `evaluate` read.

| file | what |
|---|---|
| ``costmap.yaml``, ``.pgm`` | map_server: lethal cells occupied (0), observed free (254), unobserved unknown (205) |
| ``costmap.npy`` | the costmap_2d costs, uint8 ``[height, width]``, row 0 at the bottom (y = origin_y) |
| ``log_odds.npy`` | the log-odds layer, float32, same shape |
| ``predictions.parquet`` | table ``map_predictions``: the frames used, their poses and p_go |
| ``costmap.json`` | format version, recording, model, every parameter, the grid, counts |
| ``costmap.png`` | the picture for people |
| ``path.csv`` / ``plan.png`` | the latest plan (table ``plan_path``) and its picture |
| ``replay.gif`` | the Fig. 11 animation (``--replay``) |
| ``evaluation.json`` | what `gonogo-map evaluate` measured |

All coordinates are in the frame ``costmap.json`` names (``frame``, ``source.pose_frame``): the map frame of the
recording's localisation when it has one (the frames' ``map_x_m``, ``map_y_m``, ``map_yaw_rad``), else its odometry
frame (``x_m``, ``y_m``, ``yaw_rad``); see :mod:`costmap.poses`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from costmap.build import Costmap, CostmapParams, Trajectory
from costmap.errors import MapFormatError
from costmap.grid import GridGeometry
from costmap.inflation import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION
from costmap.mapio import OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN, read_map_server, write_map_server
from schemas.errors import SchemaError
from schemas.io import atomic_write_bytes, atomic_write_json, read_parquet, write_parquet
from schemas.layout import MapLayout
from schemas.tables import MAP_PREDICTIONS

FORMAT_VERSION = 1


@dataclass(frozen=True)
class MapSource:
    """Where a costmap came from (stored in ``costmap.json``)."""

    recording_id: str | None = None
    recording_name: str | None = None  # the source file/folder name: the key of odom_to_map.yaml
    building: str | None = None
    dataset: str | None = None
    model_run: str | None = None
    variant: str | None = None
    inputs_fingerprint: str | None = None
    created_at: str | None = None
    tool_version: str | None = None
    pose_frame: str | None = None  # map or odom (None: written before map-frame poses, so odom)
    pose_source: str | None = None  # tf, amcl, trajectory, odometry (costmap.poses)
    pose_topic: str | None = None
    ensemble_runs: tuple[str, ...] | None = None  # a seed ensemble's run folders (model_run is the first)


@dataclass(frozen=True)
class StoredMap:
    """A map folder loaded back."""

    layout: MapLayout
    costmap: Costmap
    trajectory: Trajectory
    p_go: np.ndarray[Any, np.dtype[np.float64]]
    source: MapSource
    meta: dict[str, Any]

    @property
    def go(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        return np.asarray(self.p_go >= self.costmap.params.decision_threshold)


def costmap_counts(costs: np.ndarray[Any, np.dtype[np.uint8]]) -> dict[str, int]:
    """Cells per class: lethal, inscribed, inflated (1..252), free, unknown."""
    return {
        "lethal": int((costs == LETHAL_OBSTACLE).sum()),
        "inscribed": int((costs == INSCRIBED_INFLATED_OBSTACLE).sum()),
        "inflated": int(((costs > 0) & (costs < INSCRIBED_INFLATED_OBSTACLE)).sum()),
        "free": int((costs == 0).sum()),
        "unknown": int((costs == NO_INFORMATION).sum()),
    }


def occupancy_of(costmap: Costmap) -> np.ndarray[Any, np.dtype[np.int8]]:
    """OccupancyGrid values for map_server: lethal 100, observed 0, never observed -1 (before inflation)."""
    occ = np.full(costmap.geometry.shape, OCC_UNKNOWN, np.int8)
    occ[costmap.observations > 0] = OCC_FREE
    occ[costmap.lethal] = OCC_OCCUPIED
    return occ


def _npy_bytes(array: np.ndarray[Any, Any]) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def predictions_table(trajectory: Trajectory, p_go: np.ndarray[Any, np.dtype[np.float64]],
                      params: CostmapParams) -> pa.Table:
    cols: dict[str, Any] = {
        "frame_id": list(trajectory.frame_id), "stamp_ns": trajectory.stamp_ns, "x_m": trajectory.x,
        "y_m": trajectory.y, "yaw_rad": trajectory.yaw, "p_go": p_go, "go": p_go >= params.decision_threshold,
    }
    return MAP_PREDICTIONS.from_columns(cols)


def save_map(root: Path, costmap: Costmap, trajectory: Trajectory, p_go: np.ndarray[Any, np.dtype[np.float64]],
             source: MapSource, extra: dict[str, Any] | None = None) -> MapLayout:
    """Write every costmap file of ``MAP_DIR`` except the pictures (see :mod:`costmap.render`).

    ``costmap.json`` is written last, so a folder with it is complete.
    """
    layout = MapLayout(root)
    root.mkdir(parents=True, exist_ok=True)
    write_map_server(layout.costmap_yaml, occupancy_of(costmap), costmap.geometry)
    atomic_write_bytes(layout.costmap_npy, _npy_bytes(costmap.costs))
    atomic_write_bytes(layout.log_odds_npy, _npy_bytes(costmap.log_odds))
    write_parquet(MAP_PREDICTIONS, predictions_table(trajectory, p_go, costmap.params), layout.detections_parquet)
    go = p_go >= costmap.params.decision_threshold
    meta: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "frame": ("map frame of the recording's localisation (frames.map_x_m, map_y_m, map_yaw_rad)"
                  if source.pose_frame == "map" else "odometry frame of the recording (frames.x_m, y_m, yaw_rad)"),
        "source": asdict(source),
        "params": costmap.params.to_dict(),
        "geometry": costmap.geometry.to_dict(),
        "frames": len(trajectory),
        "go_frames": int(go.sum()),
        "no_go_frames": int((~go).sum()),
        "dropped_unknown_pose": trajectory.dropped_unknown_pose,
        "cells": costmap_counts(costmap.costs),
        "files": {"map_yaml": layout.costmap_yaml.name, "map_pgm": layout.costmap_pgm.name,
                  "costs": layout.costmap_npy.name, "log_odds": layout.log_odds_npy.name,
                  "predictions": layout.detections_parquet.name},
        **(extra or {}),
    }
    atomic_write_json(layout.meta_json, meta)
    return layout


def read_meta(root: Path) -> dict[str, Any]:
    """``costmap.json`` of a map folder.

    Raises:
        MapFormatError: missing, unreadable or of a newer format.
    """
    path = MapLayout(root).meta_json
    try:
        meta: Any = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise MapFormatError(path, "not a costmap folder (costmap.json missing)",
                             "run `gonogo-map costmap ... --out DIR` first") from err
    except (OSError, json.JSONDecodeError) as err:
        raise MapFormatError(path, f"unreadable ({err})", "re-create the costmap") from err
    if not isinstance(meta, dict) or int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise MapFormatError(path, f"unsupported format version {meta.get('format_version')!r}",
                             "upgrade gonogo-data or re-create the costmap")
    return meta


def _load_npy(path: Path, shape: tuple[int, int], dtype: type[np.generic]) -> np.ndarray[Any, Any]:
    try:
        array: np.ndarray[Any, Any] = np.asarray(np.load(path, allow_pickle=False))
    except FileNotFoundError as err:
        raise MapFormatError(path, "missing", "re-create the costmap") from err
    except (OSError, ValueError) as err:
        raise MapFormatError(path, f"unreadable ({err})", "re-create the costmap") from err
    if array.shape != shape or array.dtype != dtype:
        raise MapFormatError(path, f"array {array.shape} {array.dtype} does not match the grid {shape} "
                             f"{np.dtype(dtype)}", "re-create the costmap")
    return array


def load_map(root: Path) -> StoredMap:
    """Load a map folder written by :func:`save_map`.

    Raises:
        MapFormatError: a file is missing or does not match ``costmap.json``.
    """
    layout = MapLayout(root)
    meta = read_meta(root)
    try:
        geometry = GridGeometry.from_dict(meta["geometry"])
        params = CostmapParams.from_dict(meta["params"])
        fields = dict(meta.get("source", {}))
        if isinstance(fields.get("ensemble_runs"), list):  # JSON has no tuple
            fields["ensemble_runs"] = tuple(fields["ensemble_runs"])
        source = MapSource(**fields)
    except (KeyError, TypeError) as err:
        raise MapFormatError(layout.meta_json, f"incomplete ({err})", "re-create the costmap") from err
    costs = _load_npy(layout.costmap_npy, geometry.shape, np.uint8)
    log_odds = _load_npy(layout.log_odds_npy, geometry.shape, np.float32)
    try:
        table = read_parquet(MAP_PREDICTIONS, layout.detections_parquet)
    except SchemaError as err:
        raise MapFormatError(layout.detections_parquet, err.problem, err.hint) from err
    trajectory = Trajectory(
        frame_id=tuple(table["frame_id"].to_pylist()),
        stamp_ns=table["stamp_ns"].to_numpy().astype(np.int64),
        x=table["x_m"].to_numpy().astype(np.float64), y=table["y_m"].to_numpy().astype(np.float64),
        yaw=table["yaw_rad"].to_numpy().astype(np.float64),
        dropped_unknown_pose=int(meta.get("dropped_unknown_pose", 0)),
    )
    p_go = table["p_go"].to_numpy().astype(np.float64)
    occupancy = read_map_server(layout.costmap_yaml)
    if occupancy.data.shape != geometry.shape:
        raise MapFormatError(layout.costmap_pgm, f"image {occupancy.data.shape} does not match the grid "
                             f"{geometry.shape}", "re-create the costmap")
    observations = (occupancy.data != OCC_UNKNOWN).astype(np.int32)  # observed at least once (counts not kept)
    costmap = Costmap(geometry, params, log_odds, observations, costs)
    return StoredMap(layout, costmap, trajectory, p_go, source, meta)
