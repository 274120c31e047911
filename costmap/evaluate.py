"""Compare a costmap with the simulator's true map: obstacle precision / recall where the robot saw, path safety.

Inputs: ``MAP_DIR`` (its ``costmap.json`` names the recording) and ``SIM_OUT/<building>`` with ``map.yaml`` +
``map.pgm`` (map_server format, read as map_server does), ``odom_to_map.yaml``
(``recordings: {<name>: {x, y, yaw}}``, meaning ``p_map = R(yaw) p_odom + (x, y)``) and, when present,
``<recording>.truth.parquet`` (the true poses).

Two evaluations:

- **as built** (at the poses used): the costmap itself. A costmap drawn at map-frame poses (the recording's
  localisation, :mod:`costmap.poses`) is compared with the true map directly and carries the localisation's
  error; one in the recording's odometry frame is placed in the map with ``odom_to_map`` and carries the odometry's
  drift (the simulated odometry drifts like a real one). Either way it measures what a robot would get from this
  costmap. ``poses`` says which.
- **true poses**: the same predictions re-placed at the simulator's true poses (matched by ``stamp_ns``) and the
  costmap rebuilt with the same parameters in the map frame: the classifier and the sensor model without the
  drift. The drift itself is reported (distance between each odometry pose placed in the map and the true pose).

Figures (both evaluations):

- **Seen area**: the cells inside the camera's look-ahead footprint of some frame (the rectangle
  ``0 <= u <= look_ahead_m``, ``|v| <= footprint_width_m / 2`` ahead of the pose, both GO and NO GO frames) or under
  the robot (a disc of ``robot_radius_m``): what the classifier judged. Cells whose truth is unknown are left out.
- **Truth per costmap cell**: the true map sampled at 3 x 3 points inside the cell (transformed to the map frame):
  an obstacle if any point is occupied, free if all are free, otherwise unknown.
- **Recall**: of the true obstacle cells in the seen area, the share the costmap makes lethal or inscribed (cost
  >= 253: the planner never enters them); ``recall_lethal`` counts lethal (254) only.
- **Precision**: of the lethal cells in the seen area, the share within ``tolerance_m`` (default: the robot radius,
  the margin the recall side grants through inscribed cells) of a true obstacle cell; ``precision_strict`` asks for
  the cell itself to be an obstacle.
- **Free kept**: of the truly free seen cells, the share the costmap leaves passable (cost < 253).
- **Paths**: every waypoint, densified to a quarter cell, placed in the map frame; the clearance is the distance
  from the point's map cell to the nearest occupied cell centre; a path is collision-free when the clearance exceeds
  the robot radius everywhere (costmap_2d's inscribed rule on the true map) and it never leaves the known map. As
  built: ``path.csv`` (or ``--path`` files). True poses: a plan from the first to the last true pose on the rebuilt
  costmap, through observed cells (through unknown space when they hold no route, as `gonogo-map costmap` does).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.csv as pacsv
import yaml

from costmap.build import CostmapParams, Trajectory, build_costmap
from costmap.errors import EvaluateError, MapFormatError
from costmap.grid import GridGeometry
from costmap.inflation import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, distance_to_lethal_cells
from costmap.mapio import OccupancyMap, read_map_server
from costmap.planner import PlannerParams, plan_with_fallback
from costmap.store import StoredMap, load_map
from schemas.errors import SchemaError
from schemas.io import atomic_write_json, read_parquet
from schemas.layout import SimLayout
from schemas.tables import PLAN_PATH, TRUTH

RECORDING_SUFFIXES = (".bag", ".mcap", ".db3", ".mp4", ".avi")

BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Transform2D:
    """``p_map = R(yaw) p_odom + (x, y)``."""

    x: float
    y: float
    yaw: float

    def apply(self, px: npt.ArrayLike, py: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        px, py = np.asarray(px, np.float64), np.asarray(py, np.float64)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return c * px - s * py + self.x, s * px + c * py + self.y


@dataclass(frozen=True)
class PathCheck:
    """Safety of one planned path in the true map."""

    path: str
    waypoints: int
    length_m: float
    collision_free: bool
    min_clearance_m: float | None  # None when no occupied cell exists
    first_collision: tuple[float, float] | None  # in the costmap (odometry) frame
    leaves_known_map: bool


@dataclass(frozen=True)
class ObstacleScores:
    """Obstacle figures of one costmap against the truth (see the module docstring)."""

    seen_cells: int
    true_obstacle_cells: int
    lethal_cells: int
    recall: float | None
    recall_lethal: float | None
    precision: float | None
    precision_strict: float | None
    free_kept: float | None


@dataclass(frozen=True)
class Evaluation:
    """What `gonogo-map evaluate` measured (also written to ``MAP_DIR/evaluation.json``)."""

    recording: str
    truth: str
    tolerance_m: float
    robot_radius_m: float
    as_built: ObstacleScores
    paths: tuple[PathCheck, ...]
    true_poses: ObstacleScores | None = None
    true_pose_path: PathCheck | None = None
    frames_matched: int = 0
    drift_max_m: float | None = None
    drift_final_m: float | None = None
    poses: str = "odom"  # the frame of the poses used: map (localisation) or odom (odometry)
    pose_source: str = "odometry"  # tf, amcl, trajectory or odometry

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def read_odom_to_map(path: Path, recording: str) -> Transform2D:
    """The transform of one recording from ``odom_to_map.yaml`` (exact name, else the same name without suffix).

    Raises:
        EvaluateError: file missing or malformed, or the recording is not in it.
    """
    try:
        raw: Any = yaml.safe_load(path.read_text())
    except FileNotFoundError as err:
        raise EvaluateError(path, "odometry-to-map transforms not found",
                            "pass --truth SIM_OUT/<building> of `gonogo-data simulate`") from err
    except (OSError, yaml.YAMLError) as err:
        raise EvaluateError(path, f"unreadable ({err})", "re-run the simulator") from err
    recs = raw.get("recordings") if isinstance(raw, dict) else None
    if not isinstance(recs, dict):
        raise EvaluateError(path, "no `recordings:` mapping", "expected recordings: {<name>: {x, y, yaw}}")
    entry = recs.get(recording)
    if entry is None:
        stem = recording.split(".")[0]
        matches = [v for k, v in recs.items() if str(k).split(".")[0] == stem]
        entry = matches[0] if len(matches) == 1 else None
    if entry is None:
        raise EvaluateError(path, f"recording {recording!r} not listed (have {sorted(map(str, recs))[:8]})",
                            "pass the truth folder of the building the recording was made in")
    try:
        return Transform2D(float(entry["x"]), float(entry["y"]), float(entry["yaw"]))
    except (KeyError, TypeError, ValueError) as err:
        raise EvaluateError(path, f"bad transform for {recording!r} ({err})", "expected {x, y, yaw}") from err


def seen_mask(trajectory: Trajectory, params: CostmapParams, geometry: GridGeometry) -> BoolArray:
    """Cells inside some frame's look-ahead footprint or under the robot (see the module docstring)."""
    seen = np.zeros(geometry.shape, bool)
    half = params.footprint_width_m / 2
    for x, y, yaw in zip(trajectory.x, trajectory.y, trajectory.yaw, strict=True):
        rows, cols = geometry.rectangle_cells(float(x), float(y), float(yaw), (0.0, params.look_ahead_m), half)
        seen[rows, cols] = True
        if params.robot_radius_m > 0:
            rows, cols = geometry.disc_cells(float(x), float(y), params.robot_radius_m)
            seen[rows, cols] = True
    return seen


def truth_on_grid(truth: OccupancyMap, to_map: Transform2D, geometry: GridGeometry,
                  samples: int = 3) -> tuple[BoolArray, BoolArray]:
    """``(obstacle, free)`` masks of the true map on the costmap grid (unknown where neither)."""
    rows, cols = np.indices(geometry.shape)
    any_occ = np.zeros(geometry.shape, bool)
    all_free = np.ones(geometry.shape, bool)
    offsets = (np.arange(samples) + 0.5) / samples
    for fy in offsets:
        for fx in offsets:
            ox = geometry.origin_x + (cols + fx) * geometry.resolution
            oy = geometry.origin_y + (rows + fy) * geometry.resolution
            mx, my = to_map.apply(ox, oy)
            tr, tc = truth.geometry.world_to_cell(mx, my)
            inside = truth.geometry.contains(tr, tc)
            value = np.full(geometry.shape, -1, np.int16)
            value[inside] = truth.data[tr[inside], tc[inside]]
            any_occ |= value == 100
            all_free &= value == 0
    return any_occ, all_free & ~any_occ


def read_path_csv(path: Path) -> pa.Table:
    """A ``plan_path`` CSV.

    Raises:
        MapFormatError: unreadable or not a plan_path table.
    """
    try:
        table = pacsv.read_csv(path)
        return PLAN_PATH.conform(table, path)
    except (OSError, pa.ArrowInvalid) as err:
        raise MapFormatError(path, f"unreadable path CSV ({err})", "re-run `gonogo-map plan`") from err
    except SchemaError as err:
        raise MapFormatError(path, err.problem, err.hint) from err


def check_points(name: str, xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64], truth: OccupancyMap,
                 to_map: Transform2D, robot_radius: float) -> PathCheck:
    """Clearance of a path (waypoints in the costmap's frame) in the true map (see the module docstring)."""
    step = truth.geometry.resolution / 4
    px, py = [xs[:1]], [ys[:1]]
    for i in range(1, len(xs)):
        k = max(1, math.ceil(math.hypot(xs[i] - xs[i - 1], ys[i] - ys[i - 1]) / step))
        t = np.arange(1, k + 1) / k
        px.append(xs[i - 1] + t * (xs[i] - xs[i - 1]))
        py.append(ys[i - 1] + t * (ys[i] - ys[i - 1]))
    ox, oy = np.concatenate(px), np.concatenate(py)
    length = float(np.hypot(np.diff(xs), np.diff(ys)).sum()) if len(xs) > 1 else 0.0
    if ox.size == 0:
        return PathCheck(name, 0, 0.0, True, None, None, False)
    mx, my = to_map.apply(ox, oy)
    tr, tc = truth.geometry.world_to_cell(mx, my)
    inside = truth.geometry.contains(tr, tc)
    dist = distance_to_lethal_cells(truth.occupied) * truth.geometry.resolution
    clearance = np.zeros(ox.shape)
    clearance[inside] = dist[tr[inside], tc[inside]]
    known = np.zeros(ox.shape, bool)
    known[inside] = ~truth.unknown[tr[inside], tc[inside]]
    bad = (clearance <= robot_radius) & inside
    first = (float(ox[bad][0]), float(oy[bad][0])) if bad.any() else None
    min_clear: float | None = float(clearance[inside].min()) if inside.any() else 0.0
    if min_clear is not None and not math.isfinite(min_clear):
        min_clear = None
    return PathCheck(path=name, waypoints=len(xs), length_m=length,
                     collision_free=bool(not bad.any() and known.all()), min_clearance_m=min_clear,
                     first_collision=first, leaves_known_map=bool(not known.all()))


def check_path(path: Path, truth: OccupancyMap, to_map: Transform2D, robot_radius: float) -> PathCheck:
    """Clearance of a ``plan_path`` CSV in the true map."""
    table = read_path_csv(path)
    return check_points(str(path), table["x_m"].to_numpy().astype(np.float64),
                        table["y_m"].to_numpy().astype(np.float64), truth, to_map, robot_radius)


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def score_costmap(costs: npt.NDArray[np.uint8], geometry: GridGeometry, seen: BoolArray, obstacle: BoolArray,
                  free: BoolArray, tolerance_m: float) -> ObstacleScores:
    """Obstacle figures of a costmap given the truth on its grid and its seen area."""
    known_seen = seen & (obstacle | free)
    blocked = costs >= INSCRIBED_INFLATED_OBSTACLE
    lethal = costs == LETHAL_OBSTACLE
    true_obs = known_seen & obstacle
    pred = known_seen & lethal
    near = distance_to_lethal_cells(obstacle) * geometry.resolution <= tolerance_m + 1e-9
    true_free = known_seen & free
    return ObstacleScores(
        seen_cells=int(known_seen.sum()), true_obstacle_cells=int(true_obs.sum()), lethal_cells=int(pred.sum()),
        recall=_ratio(int((true_obs & blocked).sum()), int(true_obs.sum())),
        recall_lethal=_ratio(int((true_obs & lethal).sum()), int(true_obs.sum())),
        precision=_ratio(int((pred & near).sum()), int(pred.sum())),
        precision_strict=_ratio(int((pred & obstacle).sum()), int(pred.sum())),
        free_kept=_ratio(int((true_free & ~blocked).sum()), int(true_free.sum())))


def _recording_stem(name: str) -> str:
    suffix = Path(name).suffix
    return name[: -len(suffix)] if suffix in RECORDING_SUFFIXES else name


def true_pose_trajectory(stored: StoredMap, truth_path: Path, to_map: Transform2D,
                         max_gap_ns: int = 50_000_000) -> tuple[Trajectory, npt.NDArray[np.float64],
                                                                npt.NDArray[np.float64]]:
    """The map's frames at the simulator's true poses: ``(trajectory, p_go, drift per frame in m)``.

    Frames are matched to truth rows by the nearest ``stamp_ns`` within ``max_gap_ns``; unmatched frames are left
    out. The lens offset of each view (0 or pi) is kept.
    """
    table = read_parquet(TRUTH, truth_path)
    order = np.argsort(table["stamp_ns"].to_numpy())
    t_stamp = table["stamp_ns"].to_numpy()[order]
    tx = table["x_m"].to_numpy()[order]
    ty = table["y_m"].to_numpy()[order]
    tyaw = table["yaw_rad"].to_numpy()[order]
    traj = stored.trajectory
    if len(t_stamp) == 0:
        raise EvaluateError(truth_path, "the truth table is empty", "re-run the simulator")
    j = np.searchsorted(t_stamp, traj.stamp_ns)
    lo, hi = np.clip(j - 1, 0, len(t_stamp) - 1), np.clip(j, 0, len(t_stamp) - 1)
    idx = np.where(np.abs(t_stamp[lo] - traj.stamp_ns) <= np.abs(t_stamp[hi] - traj.stamp_ns), lo, hi)
    ok = np.abs(t_stamp[idx] - traj.stamp_ns) <= max_gap_ns
    mx, my = to_map.apply(traj.x, traj.y)
    drift = np.hypot(mx - tx[idx], my - ty[idx])[ok]
    view_yaw_map = traj.yaw + to_map.yaw
    offset = np.round(np.angle(np.exp(1j * (view_yaw_map - tyaw[idx]))) / math.pi) * math.pi
    keep = np.nonzero(ok)[0]
    true_traj = Trajectory(frame_id=tuple(traj.frame_id[i] for i in keep), stamp_ns=traj.stamp_ns[keep],
                           x=tx[idx][keep], y=ty[idx][keep], yaw=(tyaw[idx] + offset)[keep])
    return true_traj, stored.p_go[keep], drift


def evaluate_map(map_dir: Path, truth_dir: Path, tolerance_m: float | None = None,
                 paths: list[Path] | None = None, write: bool = True) -> Evaluation:
    """Evaluate a costmap folder against a simulated building's truth.

    Args:
        map_dir: the costmap folder.
        truth_dir: ``SIM_OUT/<building>``.
        tolerance_m: how near a true obstacle a lethal cell counts as right (default: the robot radius).
        paths: plan_path CSVs to check (default: ``MAP_DIR/path.csv`` when present).
        write: also write ``MAP_DIR/evaluation.json``.

    Raises:
        EvaluateError: the map does not name its recording, or the truth is missing or does not overlap.
        MapFormatError: a map file is broken.
    """
    stored: StoredMap = load_map(map_dir)
    recording = stored.source.recording_name or stored.source.recording_id
    if not recording:
        raise EvaluateError(stored.layout.meta_json, "the costmap does not name its recording",
                            "build it with `gonogo-map costmap --recording ...`")
    sim = SimLayout(truth_dir.parent)
    building = truth_dir.name
    if not sim.map_yaml(building).exists():
        raise EvaluateError(truth_dir, "no true map (map.yaml) in this folder",
                            "pass --truth SIM_OUT/<building> of `gonogo-data simulate`")
    truth = read_map_server(sim.map_yaml(building))
    in_map = stored.source.pose_frame == "map"
    to_map = Transform2D(0.0, 0.0, 0.0) if in_map else read_odom_to_map(sim.odom_to_map(building), recording)
    cm = stored.costmap
    params = cm.params
    tol = params.robot_radius_m if tolerance_m is None else tolerance_m
    obstacle, free = truth_on_grid(truth, to_map, cm.geometry)
    seen = seen_mask(stored.trajectory, params, cm.geometry)
    if not (seen & (obstacle | free)).any():
        raise EvaluateError(truth_dir, "the robot's seen area does not overlap the true map",
                            "check that the truth folder is the recording's building")
    as_built = score_costmap(cm.costs, cm.geometry, seen, obstacle, free, tol)
    path_files = paths if paths is not None else ([stored.layout.path_csv] if stored.layout.path_csv.exists() else [])
    checks = tuple(check_path(p, truth, to_map, params.robot_radius_m) for p in path_files)
    result = Evaluation(recording=recording, truth=str(truth_dir), tolerance_m=tol,
                        robot_radius_m=params.robot_radius_m, as_built=as_built, paths=checks,
                        poses="map" if in_map else "odom", pose_source=stored.source.pose_source or "odometry")
    truth_file = sim.truth(building, _recording_stem(recording))
    if truth_file.exists():
        result = _with_true_poses(result, stored, truth, truth_file, to_map, tol)
    if write:
        atomic_write_json(stored.layout.evaluation_json, result.to_dict())
    return result


def _with_true_poses(result: Evaluation, stored: StoredMap, truth: OccupancyMap, truth_file: Path,
                     to_map: Transform2D, tol: float) -> Evaluation:
    traj, p_go, drift = true_pose_trajectory(stored, truth_file, to_map)
    if len(traj) == 0:
        return result
    params = stored.costmap.params
    rebuilt = build_costmap(traj, p_go, params)
    identity = Transform2D(0.0, 0.0, 0.0)
    obstacle, free = truth_on_grid(truth, identity, rebuilt.geometry)
    scores = score_costmap(rebuilt.costs, rebuilt.geometry, seen_mask(traj, params, rebuilt.geometry), obstacle,
                           free, tol)
    check: PathCheck | None = None
    plan, note, _ = plan_with_fallback(rebuilt.costs, rebuilt.geometry, (float(traj.x[0]), float(traj.y[0])),
                                       (float(traj.x[-1]), float(traj.y[-1])), PlannerParams(allow_unknown=False))
    if plan is not None:
        name = "first -> last true pose" + (f" ({note})" if note else "")
        check = check_points(name, plan.x, plan.y, truth, identity, params.robot_radius_m)
    return replace(result, true_poses=scores, true_pose_path=check, frames_matched=len(traj),
                   drift_max_m=float(drift.max()) if drift.size else None,
                   drift_final_m=float(drift[-1]) if drift.size else None)
