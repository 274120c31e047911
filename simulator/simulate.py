"""`gonogo-data simulate`: buildings, tele-operated drives, rendered logs in any ingest format, and the truth.

:func:`simulate` writes, under ``OUT`` (paths from :class:`schemas.layout.SimLayout`):

- ``<building>/<recording>.<ext>`` (a ROS2 bag is a folder ``<building>/<recording>/``): camera (THETA S
  dual-fisheye, 15 fps, JPEG ``CompressedImage`` or raw ``Image``), ``/odom`` (``nav_msgs/Odometry``, 20-50 Hz)
  and ``/cmd_vel`` (``geometry_msgs/Twist``, 10 Hz), ``/tf`` (``odom -> base_link`` with each odometry message,
  ``map -> odom`` from a noisy localiser at 5 Hz, :mod:`simulator.localiser`) and ``/amcl_pose``
  (``geometry_msgs/PoseWithCovarianceStamped``); video is an ``.mp4`` plus ``<recording>.odometry.csv`` and the
  localiser's poses as a TUM trajectory ``<recording>.localisation.tum``;
- ``<building>/<recording>.truth.parquet``, ``<building>/map.pgm`` + ``map.yaml``, ``<building>/odom_to_map.yaml``;
- ``truth_labels.csv``, ``contact_sheet.png`` and ``world.json`` (config, seed, buildings, recordings, counts).

Everything follows from the seed: the same config writes byte-identical truth files and identical logs.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from schemas.camera import ThetaSProfile
from schemas.io import atomic_write_json
from schemas.layout import SimLayout
from schemas.progress import report_progress
from simulator.camera import FOV_DEG, RENDER_LENS, Renderer, camera_profile, front_crop
from simulator.contact_sheet import SheetTile, pick_frames, write_sheet
from simulator.errors import SimulatorError
from simulator.floorplan import generate_building
from simulator.localiser import Localisation, localise
from simulator.robot import SIM_HZ, Trajectory, drive, message_times
from simulator.truth import FrameTruth, write_map, write_odom_to_map, write_truth, write_truth_labels
from simulator.world import FOOTPRINT_WIDTH_M, KINDS, LOOKAHEAD_M, Building, traversability
from simulator.writers import LOG_FORMATS, CameraSample, LogWriter, OdomSample, PoseSample, TfSample, TwistSample

FORMAT_EXT = {"rosbag1": ".bag", "rosbag2-sqlite3": "", "rosbag2-mcap": "", "mcap": ".mcap", "video": ".mp4"}
IMAGES = ("jpeg", "raw")
T0_S = 1_700_000_000  # the robots' clocks start around here (ROS time, s)
SAMPLE_FPS, V_TH, PAST, FUTURE = 3.0, 0.3, 5, 3  # Algorithm 1 defaults, for the summary's estimates


@dataclass(frozen=True)
class SimConfig:
    """What to simulate.

    Attributes:
        fmt: Log format, one of :data:`simulator.writers.LOG_FORMATS`.
        buildings: Number of buildings (``building_a``, ``building_b``, ...).
        minutes: Simulated minutes per recording.
        recordings_per_building: Recordings per building (each from another start pose).
        seed: Seed of everything.
        camera: Camera profile (``theta-s-1280`` or ``theta-s-1920``).
        image: ``jpeg`` (``CompressedImage``) or ``raw`` (``Image`` ``bgr8``).
        workers: Render processes (1 renders in this process).
        fps: Camera rate.
        jpeg_quality: JPEG quality of compressed frames.
        lens_px: Render resolution of each lens before upscaling.
        contact_sheet: Whether to write ``contact_sheet.png``.
    """

    fmt: str = "rosbag1"
    buildings: int = 4
    minutes: float = 4.0
    recordings_per_building: int = 1
    seed: int = 0
    camera: str = "theta-s-1280"
    image: str = "jpeg"
    workers: int = 1
    fps: float = 15.0
    jpeg_quality: int = 90
    lens_px: int = RENDER_LENS
    contact_sheet: bool = True

    def __post_init__(self) -> None:
        if self.fmt not in LOG_FORMATS:
            raise SimulatorError(self.fmt, "unknown log format", f"use one of {', '.join(LOG_FORMATS)}")
        if self.image not in IMAGES:
            raise SimulatorError(self.image, "unknown image kind", "use jpeg or raw")
        camera_profile(self.camera)
        if self.buildings < 1 or self.recordings_per_building < 1 or self.workers < 1:
            raise SimulatorError("--buildings/--recordings-per-building/--workers", "must be at least 1",
                                 "pass a positive number")
        if not (self.minutes * 60 >= 3.0):
            raise SimulatorError(f"--minutes {self.minutes}", "too short (under 3 s)", "pass at least 0.05")
        if not 32 <= self.lens_px <= 1024:
            raise SimulatorError(f"lens_px {self.lens_px}", "out of range", "use 32..1024")


@dataclass(frozen=True)
class RecordingSummary:
    """What one recording holds (also written to ``world.json``)."""

    building: str
    name: str
    path: str  # relative to OUT
    seed: int
    duration_s: float
    frames: int
    dropped_frames: int
    odom_messages: int
    cmd_vel_messages: int
    odom_hz: float
    go_frames: int
    no_go_frames: int
    reasons: dict[str, int]
    samples_3fps: int
    auto_positive_3fps: int
    no_go_candidates_3fps: int
    start_pose: tuple[float, float, float]
    odom_end_error_m: float
    localiser_updates: int = 0
    localiser_jumps: int = 0
    localiser_error_mean_m: float = 0.0


@dataclass(frozen=True)
class SimReport:
    """The result of :func:`simulate`."""

    out: Path
    config: SimConfig
    recordings: tuple[RecordingSummary, ...]
    elapsed_s: float
    render_s: float = 0.0
    buildings: tuple[str, ...] = field(default=())

    @property
    def frames(self) -> int:
        return sum(r.frames for r in self.recordings)

    def summary(self) -> str:
        """A human-readable table: per building frames, GO / NO GO and the Algorithm 1 estimates at 3 fps."""
        lines = [f"simulated {len(self.recordings)} recording(s), {self.frames} frames in {self.elapsed_s:.1f} s "
                 f"({self.frames / max(self.elapsed_s, 1e-9):.1f} frames/s) -> {self.out}",
                 f"{'building':<14}{'frames':>8}{'GO':>7}{'NO GO':>7}{'3fps':>7}{'auto+':>7}{'NOGO cand':>10}  reasons"]
        for b in self.buildings:
            recs = [r for r in self.recordings if r.building == b]
            reasons: Counter[str] = Counter()
            for r in recs:
                reasons.update(r.reasons)
            lines.append(
                f"{b:<14}{sum(r.frames for r in recs):>8}{sum(r.go_frames for r in recs):>7}"
                f"{sum(r.no_go_frames for r in recs):>7}{sum(r.samples_3fps for r in recs):>7}"
                f"{sum(r.auto_positive_3fps for r in recs):>7}{sum(r.no_go_candidates_3fps for r in recs):>10}  "
                + ", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))
            )
        lines.append("auto+ = Algorithm 1 positives (true speed > 0.3 m/s for samples i-5..i+3 at 3 fps); "
                     "NOGO cand = true NO GO samples among the rest")
        return "\n".join(lines)


def building_names(n: int) -> list[str]:
    """``building_a``, ``building_b``, ... (``building_26`` and on past z); sorted order = creation order."""
    return [f"building_{chr(ord('a') + i)}" if n <= 26 else f"building_{i:02d}" for i in range(n)]


def recording_filename(index: int, fmt: str) -> str:
    """The file (or ROS2 folder) name of a recording: ``rec_000.bag``, ``rec_000`` (ROS2), ``rec_000.mp4``."""
    return f"rec_{index:03d}{FORMAT_EXT[fmt]}"


def _seed(*parts: int) -> int:
    return int(np.random.SeedSequence([abs(p) for p in parts]).generate_state(1)[0])


def algorithm1_estimate(times_s: npt.NDArray[np.float64], speed: npt.NDArray[np.float64],
                        traversable: npt.NDArray[np.bool_]) -> tuple[int, int, int]:
    """``(samples, auto_positive, no_go_candidates)`` at 3 fps from per-frame times, true speeds and labels."""
    if times_s.size == 0:
        return 0, 0, 0
    grid = np.arange(times_s[0], times_s[-1] + 1e-9, 1.0 / SAMPLE_FPS)
    idx = np.clip(np.searchsorted(times_s, grid), 0, times_s.size - 1)
    prev = np.clip(idx - 1, 0, times_s.size - 1)
    idx = np.where(np.abs(times_s[prev] - grid) < np.abs(times_s[idx] - grid), prev, idx)
    v = speed[idx] > V_TH
    n = idx.size
    pos = np.zeros(n, bool)
    for i in range(PAST, n - FUTURE):
        pos[i] = bool(v[i - PAST:i + FUTURE + 1].all())
    cand = ~pos & ~traversable[idx]
    return n, int(pos.sum()), int(cand.sum())


# ------------------------------------------------------------------------------------------------- rendering

_WORKER: Renderer | None = None


def _init_worker(building: Building, profile: ThetaSProfile, lens_px: int, noise_seed: int) -> None:
    global _WORKER
    _WORKER = Renderer(building, profile, lens_px=lens_px, noise_seed=noise_seed)


def _render_task(pose: tuple[float, float, float, int]) -> npt.NDArray[np.uint8]:
    assert _WORKER is not None
    return _WORKER.render_small(pose[0], pose[1], pose[2], pose[3])


def _render_stream(renderer: Renderer, poses: list[tuple[float, float, float, int]], workers: int,
                   ) -> Iterator[npt.NDArray[np.uint8]]:
    if workers <= 1 or len(poses) < 64:
        for p in poses:
            yield renderer.render_small(*p)
        return
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    with ctx.Pool(workers, initializer=_init_worker,
                  initargs=(renderer.building, renderer.profile, renderer.lens_px, renderer.noise_seed)) as pool:
        yield from pool.imap(_render_task, poses, chunksize=16)


# ------------------------------------------------------------------------------------------------ one recording


@dataclass(frozen=True, eq=False)
class _Planned:
    name: str
    seed: int
    traj: Trajectory
    truth: FrameTruth
    cam_t: npt.NDArray[np.float64]
    dropped: int
    odom_t: npt.NDArray[np.float64]
    odom_stamp: npt.NDArray[np.int64]
    odom_log: npt.NDArray[np.int64]
    cmd_t: npt.NDArray[np.float64]
    cmd_log: npt.NDArray[np.int64]
    odom_hz: float
    loc: Localisation


def _plan(building: Building, bi: int, ri: int, config: SimConfig) -> _Planned:
    seed = _seed(config.seed, 2, bi, ri)
    duration = config.minutes * 60.0
    start = building.start_poses[(ri * 5 + 3) % len(building.start_poses)]
    traj = drive(building, start, duration, seed)
    t0_ns = (T0_S + 86_400 * bi + 3_600 * ri + 7 * (config.seed % 1000)) * 1_000_000_000
    mt = message_times(duration, t0_ns, seed + 1, fps=config.fps, video=config.fmt == "video")
    x, y, yaw, v = traj.at(mt.camera_t)
    labels = [traversability(building, float(a), float(b), float(c)) for a, b, c in zip(x, y, yaw, strict=True)]
    truth = FrameTruth(
        stamp_ns=mt.camera_stamp_ns, log_time_ns=mt.camera_log_ns,
        traversable=np.array([t for t, _ in labels], bool), reason=tuple(r for _, r in labels),
        x=x, y=y, yaw=yaw, speed=v,
    )
    n_grid = int(mt.camera_grid[-1]) + 1 if mt.camera_grid.size else 0
    return _Planned(
        name=recording_filename(ri, config.fmt), seed=seed, traj=traj, truth=truth, cam_t=mt.camera_t,
        dropped=n_grid - len(truth), odom_t=mt.odom_t, odom_stamp=mt.odom_stamp_ns, odom_log=mt.odom_log_ns,
        cmd_t=mt.cmd_t, cmd_log=mt.cmd_log_ns, odom_hz=mt.odom_hz,
        loc=localise(traj, duration, t0_ns, seed + 2),
    )


def _write_recording(path: Path, plan: _Planned, renderer: Renderer, config: SimConfig,
                     sheet_frames: set[int], on_frame: object) -> dict[int, npt.NDArray[np.uint8]]:
    traj, truth = plan.traj, plan.truth
    ox = np.interp(plan.odom_t, traj.t, traj.odom_x)
    oy = np.interp(plan.odom_t, traj.t, traj.odom_y)
    oyaw = np.interp(plan.odom_t, traj.t, traj.odom_yaw)
    oyaw = np.arctan2(np.sin(oyaw), np.cos(oyaw))
    ov = np.interp(plan.odom_t, traj.t, traj.odom_v)
    ow = np.interp(plan.odom_t, traj.t, traj.odom_w)
    step = np.clip(np.round(plan.cmd_t * SIM_HZ).astype(np.int64), 0, traj.t.size - 1)
    cv, cw = traj.cmd_v[step], traj.cmd_w[step]
    n_cam, n_odom, n_cmd, n_loc = len(truth), plan.odom_t.size, plan.cmd_t.size, len(plan.loc)
    loc = plan.loc
    logs = np.concatenate([truth.log_time_ns, plan.odom_log, plan.cmd_log, loc.log_ns])
    kinds = np.concatenate([np.zeros(n_cam, np.int64), np.ones(n_odom, np.int64), np.full(n_cmd, 2, np.int64),
                            np.full(n_loc, 3, np.int64)])
    index = np.concatenate([np.arange(n_cam), np.arange(n_odom), np.arange(n_cmd), np.arange(n_loc)])
    order = np.lexsort((index, kinds, logs))
    poses = [(float(truth.x[i]), float(truth.y[i]), float(truth.yaw[i]), (plan.seed + int(i) * 7) % 4)
             for i in range(n_cam)]
    crops: dict[int, npt.NDArray[np.uint8]] = {}
    frames = _render_stream(renderer, poses, config.workers)
    with LogWriter(path, config.fmt, image=config.image, jpeg_quality=config.jpeg_quality,
                   video_fps=config.fps) as writer:
        for o in order:
            k, i = int(kinds[o]), int(index[o])
            if k == 0:
                frame = renderer.compose(next(frames))
                writer.write_camera(CameraSample(int(truth.log_time_ns[i]), int(truth.stamp_ns[i]), frame))
                if i in sheet_frames:
                    crops[i] = front_crop(frame, renderer.profile)
                if callable(on_frame):
                    on_frame()
            elif k == 1:
                writer.write_odom(OdomSample(int(plan.odom_log[i]), int(plan.odom_stamp[i]), float(ox[i]),
                                             float(oy[i]), float(oyaw[i]), float(ov[i]), float(ow[i])))
                writer.write_tf(TfSample(int(plan.odom_log[i]), int(plan.odom_stamp[i]), "odom", "base_link",
                                         float(ox[i]), float(oy[i]), float(oyaw[i])))
            elif k == 3:
                stamp, log = int(loc.stamp_ns[i]), int(loc.log_ns[i])
                writer.write_tf(TfSample(log, stamp, "map", "odom", float(loc.corr_x[i]), float(loc.corr_y[i]),
                                         float(loc.corr_yaw[i])))
                writer.write_pose(PoseSample(log, stamp, float(loc.est_x[i]), float(loc.est_y[i]),
                                             float(loc.est_yaw[i]), std_xy_m=float(loc.std_xy_m[i]),
                                             std_yaw_rad=float(loc.std_yaw_rad[i])))
            else:
                writer.write_cmd_vel(TwistSample(int(plan.cmd_log[i]), int(plan.cmd_log[i]), float(cv[i]),
                                                 float(cw[i])))
    return crops


def _odom_end_error(traj: Trajectory) -> float:
    """Distance between the odometry's end pose (mapped with the start transform) and the true end pose."""
    x0, y0, yaw0 = traj.start
    c, s = math.cos(yaw0), math.sin(yaw0)
    mx = x0 + c * traj.odom_x[-1] - s * traj.odom_y[-1]
    my = y0 + s * traj.odom_x[-1] + c * traj.odom_y[-1]
    return float(math.hypot(mx - traj.x[-1], my - traj.y[-1]))


# ------------------------------------------------------------------------------------------------------ simulate


def simulate(out: Path, config: SimConfig, *, progress: bool = True) -> SimReport:
    """Simulate every building and recording of ``config`` into ``out``.

    Args:
        out: Output folder; created, and must be absent or empty.
        config: What to simulate.
        progress: Show a progress bar (only on a terminal).

    Returns:
        The report (also summarised in ``world.json``).

    Raises:
        SimulatorError: ``out`` is a non-empty folder or a file.
    """
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise SimulatorError(out, "exists and is not an empty folder", "choose a new output folder or remove it")
    out.mkdir(parents=True, exist_ok=True)
    layout = SimLayout(out)
    profile = camera_profile(config.camera)
    started = time.perf_counter()
    names = building_names(config.buildings)
    summaries: list[RecordingSummary] = []
    label_rows: list[tuple[str, npt.NDArray[np.int64], npt.NDArray[np.bool_]]] = []
    tiles: list[SheetTile] = []
    buildings_meta = []
    render_s = 0.0
    with report_progress() as bar:
        for bi, bname in enumerate(names):
            bseed = _seed(config.seed, 1, bi)
            building = generate_building(bname, bseed)
            write_map(building, layout.map_yaml(bname))  # the image is layout.map_pgm(bname), its stem
            renderer = Renderer(building, profile, lens_px=config.lens_px, noise_seed=bseed)
            starts: dict[str, tuple[float, float, float]] = {}
            kinds = Counter(KINDS[int(k)] for k in building.kind.ravel())
            buildings_meta.append({"name": bname, "seed": bseed, "size_m": list(building.size_m),
                                   "resolution_m": building.resolution, "ceiling_m": building.ceiling_height,
                                   "cells": dict(sorted(kinds.items())),
                                   "materials": [asdict(m) for m in building.materials]})
            for ri in range(config.recordings_per_building):
                plan = _plan(building, bi, ri, config)
                truth = plan.truth
                stem = plan.name[: -len(FORMAT_EXT[config.fmt])] if FORMAT_EXT[config.fmt] else plan.name
                path = layout.recording(bname, stem, FORMAT_EXT[config.fmt])
                picks = pick_frames(truth.traversable, truth.reason, truth.speed, seed=plan.seed) \
                    if config.contact_sheet and ri == 0 else []
                sheet = set(picks)
                task = bar.add_task(f"{bname}/{plan.name}", total=len(truth), info="") if progress else None
                t_render = time.perf_counter()
                crops = _write_recording(path, plan, renderer, config, sheet,
                                         (lambda t=task: bar.advance(t)) if task is not None else None)
                render_s += time.perf_counter() - t_render
                write_truth(layout.truth(bname, stem), truth)
                starts[plan.name] = plan.traj.start
                label_rows.append((plan.name, truth.stamp_ns, truth.traversable))
                for i in picks:
                    tiles.append(SheetTile(bname, bool(truth.traversable[i]), truth.reason[i], crops[i],
                                           float(truth.speed[i])))
                times = (truth.stamp_ns - truth.stamp_ns[0]) / 1e9 if len(truth) else np.zeros(0)
                n3, pos3, cand3 = algorithm1_estimate(times, truth.speed, truth.traversable)
                summaries.append(RecordingSummary(
                    building=bname, name=plan.name, path=str(path.relative_to(out)), seed=plan.seed,
                    duration_s=config.minutes * 60.0, frames=len(truth), dropped_frames=plan.dropped,
                    odom_messages=int(plan.odom_t.size), cmd_vel_messages=int(plan.cmd_t.size),
                    odom_hz=plan.odom_hz, go_frames=int(truth.traversable.sum()),
                    no_go_frames=int((~truth.traversable).sum()),
                    reasons=dict(sorted(Counter(r for r in truth.reason if r != "clear").items())),
                    samples_3fps=n3, auto_positive_3fps=pos3, no_go_candidates_3fps=cand3,
                    start_pose=plan.traj.start, odom_end_error_m=_odom_end_error(plan.traj),
                    localiser_updates=len(plan.loc), localiser_jumps=plan.loc.jumps,
                    localiser_error_mean_m=float(plan.loc.err_m.mean()) if len(plan.loc) else 0.0,
                ))
            write_odom_to_map(layout.odom_to_map(bname), starts)
    write_truth_labels(layout.truth_labels_csv, label_rows)
    if config.contact_sheet and tiles:
        write_sheet(layout.contact_sheet, tiles)
    elapsed = time.perf_counter() - started
    atomic_write_json(layout.world_json, {
        "config": asdict(config),
        "seed": config.seed,
        "camera": {"profile": profile.name, "width": profile.width, "height": profile.height, "fov_deg": FOV_DEG,
                   "model": "equidistant", "lens_centers": {"front": profile.lens_center("front"),
                                                            "back": profile.lens_center("back")},
                   "lens_radius_px": profile.lens_radius, "crop_half_px": profile.crop_half,
                   "stored_rotation": {"front": "90 ccw", "back": "90 cw"}},
        "rule": {"lookahead_m": LOOKAHEAD_M, "footprint_width_m": FOOTPRINT_WIDTH_M,
                 "no_go": "any non-floor cell (obstacle, wall, door or drop) in the footprint strip ahead"},
        "buildings": buildings_meta,
        "recordings": [asdict(s) for s in summaries],
    })
    return SimReport(out=out, config=config, recordings=tuple(summaries), elapsed_s=elapsed, render_s=render_s,
                     buildings=tuple(names))
