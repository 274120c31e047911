"""Build a costmap from GO / NO GO predictions along a trajectory.

Sensor model (every frame with a known odometry pose ``(x, y, yaw)``; ``u`` forward, ``v`` left in the robot
frame, distances from the pose, i.e. the robot's centre; ``w = footprint_width_m``, ``L = look_ahead_m``):

- **GO** (``p_go >= decision_threshold``): free-space evidence (``p_miss``) over the robot's swept footprint ahead,
  ``0 <= u <= L``, ``|v| <= w / 2``: the classifier says the robot can drive the next ``L`` metres.
- **NO GO**: something blocks the path within ``L``. With ``projection="nearest"`` (:mod:`costmap.projection`)
  the obstacle evidence (``p_hit``) goes to the nearest cells of the labelling rule's
  rectangle ``0 <= u <= L``, ``|v| <= nogo_width_m / 2`` that are not known free (free: seen by a GO frame or under
  the robot's body), ``hit_depth_m`` deep, and a GO frame's free evidence covers that whole rectangle (what a GO
  view says); ``projection="band"`` (the default: it measured better on the validation buildings, see
  docs/costmap.md) marks the band ``L - hit_depth_m <= u <= L``, ``|v| <= w / 2``, placed at the look-ahead
  distance, where a robot driving forward first sees it. The default
  ``L`` 1.0 m is the look-ahead of the simulator's labelling rule (a view is NO GO when a non-floor cell lies in the
  swept rectangle 1.0 m ahead, 0.40 m wide); set it to your data's rule. A robot that stays in front of an
  obstacle (turning in place) places later bands behind it; the evaluation counts those against precision.
- Every frame: strong free-space evidence (``p_body``, 0.12: one frame takes the cell to the lower clamp) over the
  robot's own body (a disc of ``robot_radius_m``): the robot stood there, so nothing is there. A run of wrong NO GO
  frames while driving on is thus erased where the robot drove; the default footprint width (0.30 m) is the
  robot's width (2 x 0.18 m) less 3 cm a side, so the body still covers a band it drives through when its heading
  changes a little on the way.

A cell is updated at most once per frame and evidence type. Log-odds are clamped (:mod:`costmap.grid`), so a wrong
NO GO in a stretch the robot drove through is outvoted by the GO frames around it. Cells above
``log_odds.occupied`` become lethal (254), observed cells below it free (0), never observed cells
``NO_INFORMATION`` (255); then the costmap_2d inflation layer runs (:mod:`costmap.inflation`).

The library takes predictions, not images: :mod:`costmap.predict` runs a classifier over a recording in chunks.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from costmap.errors import CostmapError
from costmap.grid import FloatArray, GridGeometry, LogOddsGrid, LogOddsParams
from costmap.inflation import (
    FREE_SPACE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    CostArray,
    InflationParams,
    inflate,
)
from costmap.projection import PROJECTIONS, build_nearest, nearest_cells

#: heading of each lens relative to the robot's (the back lens of a dual-fisheye camera looks behind)
LENS_HEADING = {"front": 0.0, "plain": 0.0, "back": math.pi}


@dataclass(frozen=True)
class CostmapParams:
    """Every parameter of a costmap (metres, radians, probabilities); stored in ``costmap.json``."""

    resolution: float = 0.05
    robot_radius_m: float = 0.18  # inscribed radius (TurtleBot 2)
    footprint_width_m: float = 0.30  # the robot's width (0.36 m) less 3 cm a side
    look_ahead_m: float = 1.0
    hit_depth_m: float = 0.2
    decision_threshold: float = 0.5
    free_footprint: bool = True
    inflation_radius_m: float = 0.55
    cost_scaling_factor: float = 10.0
    inflate_unknown: bool = False
    log_odds: LogOddsParams = field(default_factory=LogOddsParams)
    projection: str = "band"  # where a NO GO frame's obstacle goes (costmap.projection; docs/costmap.md)
    nogo_width_m: float = 0.40  # width of the rectangle a NO GO view speaks of (the labelling rule's)

    def __post_init__(self) -> None:
        for name in ("resolution", "footprint_width_m", "look_ahead_m", "hit_depth_m"):
            if not getattr(self, name) > 0:
                raise CostmapError(name, f"must be > 0, got {getattr(self, name)}", "fix the costmap parameters")
        if not 0.0 < self.decision_threshold < 1.0:
            raise CostmapError("decision_threshold", f"must lie in (0, 1), got {self.decision_threshold}",
                               "fix --threshold")
        if self.robot_radius_m < 0:
            raise CostmapError("robot_radius_m", "must be >= 0", "fix --robot-radius")
        if self.projection not in PROJECTIONS:
            raise CostmapError("projection", f"unknown projection {self.projection!r}",
                               f"use one of {', '.join(PROJECTIONS)}")
        if not self.nogo_width_m > 0:
            raise CostmapError("nogo_width_m", f"must be > 0, got {self.nogo_width_m}", "fix --nogo-width")
        if self.hit_depth_m > self.look_ahead_m:
            raise CostmapError("hit_depth_m", f"{self.hit_depth_m} exceeds the look-ahead {self.look_ahead_m}",
                               "use a thinner band or a longer look-ahead")

    @property
    def inflation(self) -> InflationParams:
        return InflationParams(inscribed_radius=self.robot_radius_m, inflation_radius=self.inflation_radius_m,
                               cost_scaling_factor=self.cost_scaling_factor, inflate_unknown=self.inflate_unknown)

    @property
    def hit_band(self) -> tuple[float, float]:
        """Where NO GO evidence goes, ``(near, far)`` metres ahead of the robot centre."""
        return (self.look_ahead_m - self.hit_depth_m, self.look_ahead_m)

    def detection_points(self, x: FloatArray, y: FloatArray, yaw: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Centres of the NO GO bands of poses (for drawing)."""
        d = self.look_ahead_m - self.hit_depth_m / 2
        return x + d * np.cos(yaw), y + d * np.sin(yaw)

    @property
    def margin_m(self) -> float:
        """Room around the trajectory so every evidence cell and its inflation fit in the grid."""
        reach = math.hypot(self.look_ahead_m, max(self.footprint_width_m, self.nogo_width_m) / 2)
        return max(reach, self.robot_radius_m) + self.inflation_radius_m + 2 * self.resolution

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CostmapParams:
        try:
            values = dict(data)
            values.setdefault("projection", "band")  # a costmap.json from before the nearest projection
            values["log_odds"] = LogOddsParams(**values.get("log_odds", {}))
            return cls(**values)
        except TypeError as err:
            raise CostmapError("costmap.json", f"unknown or bad parameters ({err})", "re-create the costmap") from err


@dataclass(frozen=True)
class Trajectory:
    """The frames a costmap is built from, in time order (unflipped, with a known pose)."""

    frame_id: tuple[str, ...]
    stamp_ns: npt.NDArray[np.int64]
    x: FloatArray
    y: FloatArray
    yaw: FloatArray  # heading of the view: robot yaw plus the lens offset
    dropped_unknown_pose: int = 0
    image_path: tuple[str, ...] = ()  # per frame, relative to the dataset (empty when built from arrays)

    def __post_init__(self) -> None:
        n = len(self.frame_id)
        if not (len(self.stamp_ns) == len(self.x) == len(self.y) == len(self.yaw) == n) or (
                self.image_path and len(self.image_path) != n):
            raise CostmapError("trajectory", "columns of different lengths", "fix the caller")

    def __len__(self) -> int:
        return len(self.frame_id)

    @classmethod
    def from_arrays(cls, x: Iterable[float], y: Iterable[float], yaw: Iterable[float],
                    stamp_ns: Iterable[int] | None = None) -> Trajectory:
        """A trajectory from plain pose arrays (frame ids ``0, 1, ...``)."""
        xs, ys, yaws = (np.asarray(list(v), np.float64) for v in (x, y, yaw))
        stamps = np.arange(len(xs), dtype=np.int64) if stamp_ns is None else np.asarray(list(stamp_ns), np.int64)
        return cls(tuple(str(i) for i in range(len(xs))), stamps, xs, ys, yaws)

    @classmethod
    def from_frames(cls, frames: pa.Table) -> Trajectory:
        """The costmap's frames from a ``frames`` table: unflipped rows with a pose, sorted by time.

        Raises:
            CostmapError: no row with a known pose, or a lens whose heading is unknown.
        """
        table = frames.filter(pc.invert(frames["flipped"])) if "flipped" in frames.column_names else frames
        table = table.sort_by([("stamp_ns", "ascending"), ("frame_id", "ascending")])
        x = table["x_m"].to_numpy(zero_copy_only=False).astype(np.float64)
        y = table["y_m"].to_numpy(zero_copy_only=False).astype(np.float64)
        yaw = table["yaw_rad"].to_numpy(zero_copy_only=False).astype(np.float64)
        lenses = table["lens"].to_pylist() if "lens" in table.column_names else ["front"] * table.num_rows
        unknown_lens = sorted({lens for lens in lenses if lens not in LENS_HEADING})
        if unknown_lens:
            raise CostmapError("frames", f"lens {unknown_lens} has no known heading", "use front/back/plain lenses")
        yaw = yaw + np.array([LENS_HEADING[lens] for lens in lenses], np.float64)
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
        if not ok.any():
            raise CostmapError("frames", f"none of {table.num_rows} frames has a known odometry pose",
                               "ingest the recording with an odometry topic")
        ids = [fid for fid, keep in zip(table["frame_id"].to_pylist(), ok, strict=True) if keep]
        stamps = table["stamp_ns"].to_numpy(zero_copy_only=False).astype(np.int64)[ok]
        paths: tuple[str, ...] = ()
        if "image_path" in table.column_names:
            paths = tuple(p for p, keep in zip(table["image_path"].to_pylist(), ok, strict=True) if keep)
        return cls(tuple(ids), stamps, x[ok], y[ok], yaw[ok], dropped_unknown_pose=int((~ok).sum()),
                   image_path=paths)


@dataclass(frozen=True)
class Costmap:
    """A built costmap: geometry, log-odds layer, observation counts and the inflated uint8 costs."""

    geometry: GridGeometry
    params: CostmapParams
    log_odds: npt.NDArray[np.float32]
    observations: npt.NDArray[np.int32]
    costs: CostArray

    @property
    def lethal(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.costs == LETHAL_OBSTACLE)


class CostmapBuilder:
    """Accumulates frames one at a time (for streaming and the replay) and renders the costmap on demand."""

    def __init__(self, geometry: GridGeometry, params: CostmapParams) -> None:
        self.geometry = geometry
        self.params = params
        self.grid = LogOddsGrid(geometry, params.log_odds)
        self.frames = 0
        self.no_go = 0

    def update(self, x: float, y: float, yaw: float, p_go: float) -> bool:
        """Add one frame's evidence; returns whether the frame counts as GO. NaN poses or scores are skipped."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw) and math.isfinite(p_go)):
            return bool(p_go >= self.params.decision_threshold)
        p = self.params
        half = p.footprint_width_m / 2
        go = bool(p_go >= p.decision_threshold)
        if go:
            if p.projection == "nearest":  # a GO view says the labelling rule's whole rectangle is free
                half = p.nogo_width_m / 2
            rows, cols = self.geometry.rectangle_cells(x, y, yaw, (0.0, p.look_ahead_m), half)
            self.grid.miss(rows, cols)
        elif p.projection == "nearest":  # against the evidence so far: the body first, then the obstacle
            if p.free_footprint and p.robot_radius_m > 0:
                self.grid.add(*self.geometry.disc_cells(x, y, p.robot_radius_m), p.log_odds.l_body)
            self.grid.hit(*nearest_cells(self.geometry, self.grid.log_odds, x, y, yaw, p.look_ahead_m,
                                         p.nogo_width_m / 2, p.hit_depth_m))
            self.no_go += 1
            self.frames += 1
            return go
        else:
            rows, cols = self.geometry.rectangle_cells(x, y, yaw, p.hit_band, half)
            self.grid.hit(rows, cols)
            self.no_go += 1
        if p.free_footprint and p.robot_radius_m > 0:
            self.grid.add(*self.geometry.disc_cells(x, y, p.robot_radius_m), p.log_odds.l_body)
        self.frames += 1
        return go

    def costmap(self) -> Costmap:
        """Threshold the log-odds and inflate (cheap enough to call after every frame of a replay)."""
        base = np.full(self.geometry.shape, NO_INFORMATION, np.uint8)
        base[self.grid.observed] = FREE_SPACE
        base[self.grid.occupied] = LETHAL_OBSTACLE
        costs = inflate(base, self.geometry.resolution, self.params.inflation)
        return Costmap(self.geometry, self.params, self.grid.log_odds.copy(), self.grid.observations.copy(), costs)


def geometry_for(trajectory: Trajectory, params: CostmapParams) -> GridGeometry:
    """The grid that holds every frame's evidence (and its inflation) for a trajectory."""
    return GridGeometry.around(trajectory.x, trajectory.y, params.margin_m, params.resolution)


def check_scores(trajectory: Trajectory, p_go: npt.ArrayLike) -> FloatArray:
    """``p_go`` as float64, one finite probability per frame of the trajectory.

    Raises:
        CostmapError: wrong length, or a value outside [0, 1].
    """
    scores = np.asarray(p_go, np.float64).reshape(-1)
    if scores.shape[0] != len(trajectory):
        raise CostmapError("predictions", f"{scores.shape[0]} scores for {len(trajectory)} frames",
                           "pass one probability of GO per frame")
    if not np.all((scores >= 0) & (scores <= 1)):
        raise CostmapError("predictions", "probabilities of GO must lie in [0, 1] (NaN not allowed)",
                           "check the classifier's output")
    return scores


def build_costmap(frames: Trajectory | pa.Table, p_go: npt.ArrayLike, params: CostmapParams | None = None,
                  geometry: GridGeometry | None = None) -> Costmap:
    """Build a costmap from one probability of GO per frame.

    Args:
        frames: a :class:`Trajectory` or a ``frames`` table (unflipped rows with poses are used, in time order;
            then ``p_go`` must follow that order, see :meth:`Trajectory.from_frames`).
        p_go: probability of GO per frame, in [0, 1].
        params: sensor model, thresholds and inflation; defaults to :class:`CostmapParams`.
        geometry: the grid; by default the trajectory's bounding box plus :attr:`CostmapParams.margin_m`.

    Returns:
        The costmap.

    Raises:
        CostmapError: no usable pose, scores of the wrong length or range, bad parameters.
    """
    params = params or CostmapParams()
    trajectory = frames if isinstance(frames, Trajectory) else Trajectory.from_frames(frames)
    scores = check_scores(trajectory, p_go)
    builder = CostmapBuilder(geometry or geometry_for(trajectory, params), params)
    if params.projection == "nearest":  # two passes: every frame's free evidence, then the NO GO frames
        poses = [(float(x), float(y), float(yaw)) for x, y, yaw in zip(trajectory.x, trajectory.y, trajectory.yaw,
                                                                        strict=True)]
        go = [bool(p >= params.decision_threshold) for p in scores]
        build_nearest(builder.grid, poses, go, params.look_ahead_m, params.nogo_width_m / 2,
                      params.nogo_width_m / 2, params.hit_depth_m, params.robot_radius_m, params.free_footprint)
        return builder.costmap()
    for x, y, yaw, p in zip(trajectory.x, trajectory.y, trajectory.yaw, scores, strict=True):
        builder.update(float(x), float(y), float(yaw), float(p))
    return builder.costmap()
