"""Which poses a costmap is drawn at: the recording's map-frame poses when it has them, else its odometry.

A recording ingested from a log with localisation (``recordings.pose_source`` ``tf``, ``amcl`` or ``trajectory``)
has map-frame poses in ``frames.map_x_m``, ``map_y_m``, ``map_yaw_rad``; :func:`load_posed_frames` hands those to
the costmap under the usual ``x_m``, ``y_m``, ``yaw_rad`` names, so everything downstream is the same in either
frame. ``poses`` chooses: ``auto`` (map when the recording has them), ``map`` (an error without them) or
``odometry`` (today's behaviour). The choice is recorded in ``costmap.json`` (``source.pose_frame`` and
``source.pose_source``): ``gonogo-map evaluate`` compares a map-frame costmap with the true map directly, and an
odometry-frame one through ``odom_to_map.yaml``, as before.

**Frames the localiser was unsure of** (``frames.map_std_m``, from the covariance of ``/amcl_pose``) above
``max_pose_std`` (default :data:`DEFAULT_MAX_POSE_STD_M`) do not take the localiser's pose: AMCL reports such a
spread when it is mis-converged or re-localising, and a pose that far off would paint its marks, and clear the floor
under the robot's body, that far from where they belong. They are placed as a filter fusing odometry with the
localiser would place them when the localiser's covariance is large: by *dead reckoning*, the correction
``map -> odom`` of the last frame the localiser was sure of, held, applied to the frame's odometry (which drifts
little over seconds). A frame more than :data:`MAX_DEAD_RECKONING_S` after the last sure one, or with none before
it, is left out. Both are counted and said. The default 0.10 m is the ingest's jump threshold, two cells of the
costmap and about half the 0.18 m tolerance of its evaluation; 10 s of odometry at the simulated odometry's worst
drift (about 2 cm/s) stays within that tolerance. Both were set before any measurement. Frames without a reported
std (a TF-only or trajectory log, a dataset ingested before ``map_std_m``) keep their pose: nothing says they are
unsure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds

from costmap.errors import CostmapError
from pipeline.dataset.manifest import read_frames, read_recordings
from schemas.layout import DatasetLayout

POSE_CHOICES = ("auto", "map", "odometry")
MAP, ODOM = "map", "odom"
DEFAULT_MAX_POSE_STD_M = 0.10
MAX_DEAD_RECKONING_S = 10.0
COLUMNS = ["frame_id", "recording_id", "stamp_ns", "lens", "flipped", "image_path", "x_m", "y_m", "yaw_rad",
           "map_x_m", "map_y_m", "map_yaw_rad", "map_std_m"]


def unsure_phrase(unsure: int, left_out: int, max_pose_std: float, hint: str = "") -> str:
    """What became of the frames the localiser was unsure of (the costmap's and the live run's poses line)."""
    out = (f"{unsure} frames localised with a std over {max_pose_std:g} m{hint}: {unsure - left_out} placed by "
           "odometry from the last sure pose")
    if left_out:
        out += f", {left_out} left out (no sure pose within {MAX_DEAD_RECKONING_S:g} s before them)"
    return out


@dataclass(frozen=True)
class PoseChoice:
    """The poses a costmap uses: ``frame`` ``map`` or ``odom``, and where they came from."""

    frame: str
    source: str  # tf, amcl, trajectory, or odometry
    topic: str | None = None
    frames_without: int = 0  # frames of the recording without a pose in that frame
    frames_unsure: int = 0  # frames whose localiser std exceeded max_pose_std
    max_pose_std_m: float | None = None  # the threshold used (None: odometry frame, or no gate)
    frames_no_std: int = 0  # map-frame frames without a reported std (kept)
    frames_unsure_left_out: int = 0  # unsure frames with no sure frame within MAX_DEAD_RECKONING_S before them

    def describe(self) -> str:
        """One line for the terminal."""
        if self.frame == ODOM:
            why = "" if self.source == "odometry-chosen" else " (the recording has no localisation)"
            return f"poses: odometry frame{why}"
        extra = f", {self.frames_without} frames without one left out" if self.frames_without else ""
        if self.frames_unsure and self.max_pose_std_m is not None:
            extra += ", " + unsure_phrase(self.frames_unsure, self.frames_unsure_left_out, self.max_pose_std_m,
                                          " (--max-pose-std)")
        if self.frames_no_std:
            extra += f", {self.frames_no_std} frames without a reported std kept"
        return f"poses: map frame from {self.source} ({self.topic}){extra}"


ODOMETRY_POSES = PoseChoice(ODOM, "odometry")


def _recording_pose_source(layout: DatasetLayout, recording_id: str) -> tuple[str, str | None]:
    table = read_recordings(layout)
    rows = table.filter(pc.equal(table["recording_id"], recording_id)).select(
        ["pose_source", "pose_topic"]).to_pylist()
    if not rows:
        return "odometry", None
    return str(rows[0]["pose_source"] or "odometry"), rows[0]["pose_topic"]


def load_posed_frames(layout: DatasetLayout, recording_id: str, poses: str = "auto",
                      max_pose_std: float | None = DEFAULT_MAX_POSE_STD_M) -> tuple[pa.Table, PoseChoice]:
    """The recording's frames with ``x_m``, ``y_m``, ``yaw_rad`` in the chosen frame, and the choice.

    In the map frame, frames whose ``map_std_m`` exceeds ``max_pose_std`` are placed by dead reckoning from the last
    sure frame, or get NaN poses (so the costmap leaves them out) when none is recent enough; both are counted.
    None keeps every localiser pose.

    Raises:
        CostmapError: unknown ``poses``, a negative ``max_pose_std``, no frames, or ``poses="map"`` for a recording
            without map-frame poses.
    """
    if poses not in POSE_CHOICES:
        raise CostmapError(f"--poses {poses}", "unknown choice", f"use one of {', '.join(POSE_CHOICES)}")
    if max_pose_std is not None and not max_pose_std >= 0:
        raise CostmapError(f"--max-pose-std {max_pose_std}", "must be >= 0 metres",
                           "pass a standard deviation in metres (e.g. 0.10), or a large one to keep every frame")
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
    base = frames.drop_columns(["map_x_m", "map_y_m", "map_yaw_rad", "map_std_m"])
    if poses == "odometry" or not has_map:
        return base, PoseChoice(ODOM, "odometry-chosen" if poses == "odometry" and has_map else "odometry")
    def col(name: str) -> npt.NDArray[np.float64]:
        return np.asarray(pc.fill_null(frames[name], float("nan")).to_numpy(zero_copy_only=False), np.float64)

    std = col("map_std_m")
    unsure = np.isfinite(mx) & (std > max_pose_std) if max_pose_std is not None else np.zeros(mx.size, bool)

    placed = dead_reckon(frames["stamp_ns"].to_numpy(zero_copy_only=False).astype(np.int64),
                         (col("map_x_m"), col("map_y_m"), col("map_yaw_rad")), (col("x_m"), col("y_m"), col("yaw_rad")),
                         unsure, round(MAX_DEAD_RECKONING_S * 1e9))
    table = base.drop_columns(["x_m", "y_m", "yaw_rad"])
    for name, values in zip(("x_m", "y_m", "yaw_rad"), placed, strict=True):
        table = table.append_column(name, pa.array(values, pa.float64()))
    unflipped = ~frames["flipped"].to_numpy(zero_copy_only=False)
    without = int((~np.isfinite(mx) & unflipped).sum())
    no_std = int((np.isfinite(mx) & ~np.isfinite(std) & unflipped).sum())
    left_out = int((unsure & ~np.isfinite(placed[0]) & unflipped).sum())
    return table, PoseChoice(MAP, source, topic, without, int((unsure & unflipped).sum()), max_pose_std, no_std,
                             left_out)


F64 = npt.NDArray[np.float64]


def dead_reckon(stamps: npt.NDArray[np.int64], pose: tuple[F64, F64, F64], odom: tuple[F64, F64, F64],
                unsure: npt.NDArray[np.bool_], max_hold_ns: int) -> tuple[F64, F64, F64]:
    """Map poses with each ``unsure`` one replaced by the last sure frame's correction ``map -> odom`` (at most
    ``max_hold_ns`` before it) applied to its odometry; NaN where there is none."""
    mx, my, myaw = (np.asarray(a, np.float64) for a in pose)
    ox, oy, oyaw = (np.asarray(a, np.float64) for a in odom)
    cyaw = myaw - oyaw
    c, s = np.cos(cyaw), np.sin(cyaw)
    cx, cy = mx - (c * ox - s * oy), my - (s * ox + c * oy)
    sure = np.isfinite(cx) & np.isfinite(cy) & np.isfinite(cyaw) & ~unsure
    order = np.argsort(stamps, kind="stable")
    ranks = np.arange(order.size)
    last_sorted = np.maximum.accumulate(np.where(sure[order], ranks, -1))
    last = np.full(order.size, -1)
    last[order] = np.where(last_sorted >= 0, order[np.clip(last_sorted, 0, None)], -1)
    j = np.clip(last, 0, None)
    ok = unsure & (last >= 0) & (stamps - stamps[j] <= max_hold_ns)
    hc, hs = np.cos(cyaw[j]), np.sin(cyaw[j])
    out_x = np.where(unsure, np.where(ok, cx[j] + hc * ox - hs * oy, np.nan), mx)
    out_y = np.where(unsure, np.where(ok, cy[j] + hs * ox + hc * oy, np.nan), my)
    out_yaw = np.where(unsure, np.where(ok, np.remainder(cyaw[j] + oyaw + np.pi, 2 * np.pi) - np.pi, np.nan), myaw)
    return out_x, out_y, out_yaw
