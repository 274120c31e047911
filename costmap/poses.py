"""Which poses a costmap is drawn at: the recording's map-frame poses when it has them, else its odometry.

A recording ingested from a log with localisation (``recordings.pose_source`` ``tf``, ``amcl`` or ``trajectory``)
has map-frame poses in ``frames.map_x_m``, ``map_y_m``, ``map_yaw_rad``; :func:`load_posed_frames` hands those to
the costmap under the usual ``x_m``, ``y_m``, ``yaw_rad`` names, so everything downstream is the same in either
frame. ``poses`` chooses: ``auto`` (map when the recording has them), ``map`` (an error without them) or
``odometry`` (today's behaviour). The choice is recorded in ``costmap.json`` (``source.pose_frame`` and
``source.pose_source``): ``gonogo-map evaluate`` compares a map-frame costmap with the true map directly, and an
odometry-frame one through ``odom_to_map.yaml``, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds

from costmap.errors import CostmapError
from pipeline.dataset.manifest import read_frames, read_recordings
from schemas.layout import DatasetLayout

POSE_CHOICES = ("auto", "map", "odometry")
MAP, ODOM = "map", "odom"
COLUMNS = ["frame_id", "recording_id", "stamp_ns", "lens", "flipped", "image_path", "x_m", "y_m", "yaw_rad",
           "map_x_m", "map_y_m", "map_yaw_rad"]


@dataclass(frozen=True)
class PoseChoice:
    """The poses a costmap uses: ``frame`` ``map`` or ``odom``, and where they came from."""

    frame: str
    source: str  # tf, amcl, trajectory, or odometry
    topic: str | None = None
    frames_without: int = 0  # frames of the recording without a pose in that frame

    def describe(self) -> str:
        """One line for the terminal."""
        if self.frame == ODOM:
            why = "" if self.source == "odometry-chosen" else " (the recording has no localisation)"
            return f"poses: odometry frame{why}"
        extra = f", {self.frames_without} frames without one left out" if self.frames_without else ""
        return f"poses: map frame from {self.source} ({self.topic}){extra}"


ODOMETRY_POSES = PoseChoice(ODOM, "odometry")


def _recording_pose_source(layout: DatasetLayout, recording_id: str) -> tuple[str, str | None]:
    table = read_recordings(layout)
    rows = table.filter(pc.equal(table["recording_id"], recording_id)).select(
        ["pose_source", "pose_topic"]).to_pylist()
    if not rows:
        return "odometry", None
    return str(rows[0]["pose_source"] or "odometry"), rows[0]["pose_topic"]


def load_posed_frames(layout: DatasetLayout, recording_id: str, poses: str = "auto") -> tuple[pa.Table, PoseChoice]:
    """The recording's frames with ``x_m``, ``y_m``, ``yaw_rad`` in the chosen frame, and the choice.

    Raises:
        CostmapError: unknown ``poses``, no frames, or ``poses="map"`` for a recording without map-frame poses.
    """
    if poses not in POSE_CHOICES:
        raise CostmapError(f"--poses {poses}", "unknown choice", f"use one of {', '.join(POSE_CHOICES)}")
    frames = read_frames(layout, columns=COLUMNS, filter_expr=ds.field("recording_id") == recording_id)
    if frames.num_rows == 0:
        raise CostmapError(f"recording {recording_id}", "has no frames", "re-run `gonogo-data ingest`")
    source, topic = _recording_pose_source(layout, recording_id)
    mx = frames["map_x_m"].to_numpy(zero_copy_only=False).astype(np.float64)
    has_map = source != "odometry" and bool(np.isfinite(mx).any())
    if poses == "map" and not has_map:
        raise CostmapError(f"recording {recording_id}", f"has no map-frame poses (pose source {source})",
                           "re-ingest it from a log with /tf or /amcl_pose, or with --trajectory FILE; or pass "
                           "--poses odometry")
    base = frames.drop_columns(["map_x_m", "map_y_m", "map_yaw_rad"])
    if poses == "odometry" or not has_map:
        return base, PoseChoice(ODOM, "odometry-chosen" if poses == "odometry" and has_map else "odometry")
    table = base.drop_columns(["x_m", "y_m", "yaw_rad"])
    for name in ("x_m", "y_m", "yaw_rad"):
        table = table.append_column(name, pc.fill_null(frames[f"map_{name}"], float("nan")))
    unflipped = ~frames["flipped"].to_numpy(zero_copy_only=False)
    without = int((~np.isfinite(mx) & unflipped).sum())
    return table, PoseChoice(MAP, source, topic, without)
