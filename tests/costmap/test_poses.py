"""Costmaps at map-frame poses: a simulated log with /tf and /amcl_pose, ingested for real, drawn in the map frame
(and evaluated there); an odometry-only log gives today's costmap and says so; a TUM file of the true poses gives
the map the truth gives."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest
from typer.testing import CliRunner

from costmap.build import CostmapParams, Trajectory, build_costmap
from costmap.cli import app as map_app
from costmap.errors import CostmapError
from costmap.evaluate import evaluate_map
from costmap.make import load_posed_trajectory
from costmap.poses import DEFAULT_MAX_POSE_STD_M, dead_reckon, load_posed_frames
from costmap.store import MapSource, save_map
from pipeline.cli import app as data_app
from pipeline.dataset.manifest import read_frames, read_recordings
from schemas.io import read_parquet
from schemas.layout import DatasetLayout, SimLayout
from schemas.tables import TRUTH
from simulator.simulate import SimConfig, simulate

S = 1_000_000_000


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One simulated building, one 20 s rosbag1 recording (small renders), ingested. Seed 23: its 20 s drive meets
    obstacles and holds one mis-converged episode of the localiser, both of which the tests below need."""
    root = tmp_path_factory.mktemp("world")
    simulate(root / "sim", SimConfig(fmt="rosbag1", buildings=1, minutes=20 / 60, seed=23, lens_px=32,
                                     contact_sheet=False), progress=False)
    res = CliRunner().invoke(data_app, ["ingest", str(root / "sim"), "--dataset", str(root / "ds"), "--no-preview",
                                        "--jobs", "1"])
    assert res.exit_code == 0, res.output
    return root / "sim", root / "ds"


def _truth_scores(sim: Path, traj: Trajectory) -> tuple[np.ndarray, Trajectory]:
    table = read_parquet(TRUTH, SimLayout(sim).truth("building_a", "rec_000"))
    t = table["stamp_ns"].to_numpy()
    k = np.searchsorted(t, traj.stamp_ns)
    assert np.array_equal(t[k], traj.stamp_ns)  # frames sit on camera stamps
    p_go = np.where(table["traversable"].to_numpy()[k], 0.95, 0.05)
    true = Trajectory(traj.frame_id, traj.stamp_ns, *(table[c].to_numpy()[k] for c in ("x_m", "y_m", "yaw_rad")))
    return p_go, true


def test_costmap_uses_map_poses_and_evaluate_compares_them_directly(world: tuple[Path, Path], tmp_path: Path) -> None:
    sim, ds = world
    layout = DatasetLayout(ds)
    rid = str(read_recordings(layout)["recording_id"][0].as_py())
    traj, choice = load_posed_trajectory(layout, rid)
    assert choice.frame == "map" and choice.source == "tf" and "map frame from tf" in choice.describe()
    p_go, true = _truth_scores(sim, traj)
    error = np.hypot(traj.x - true.x, traj.y - true.y)
    assert np.median(error) < 0.1  # the localiser's error, not the odometry's drift
    cm = build_costmap(traj, p_go, CostmapParams())
    save_map(tmp_path / "m", cm, traj, p_go, MapSource(recording_id=rid, recording_name="rec_000.bag",
                                                      pose_frame=choice.frame, pose_source=choice.source))
    ev = evaluate_map(tmp_path / "m", sim / "building_a")
    assert ev.poses == "map" and ev.pose_source == "tf"
    assert ev.as_built.recall is not None and ev.as_built.recall >= 0.5 and ev.as_built.seen_cells > 500
    assert ev.drift_max_m is not None and ev.drift_max_m < 0.5  # here: the localisation error
    res = CliRunner().invoke(map_app, ["evaluate", "--map", str(tmp_path / "m"), "--truth", str(sim / "building_a")])
    assert res.exit_code == 0 and "at the poses used (map-frame poses from tf)" in res.output


def test_odometry_choice_gives_todays_costmap(world: tuple[Path, Path]) -> None:
    _sim, ds = world
    layout = DatasetLayout(ds)
    rid = str(read_recordings(layout)["recording_id"][0].as_py())
    frames, choice = load_posed_frames(layout, rid, "odometry")
    assert choice.frame == "odom" and choice.describe() == "poses: odometry frame"
    traj = Trajectory.from_frames(frames)
    assert abs(traj.x[0]) < 0.01 and abs(traj.y[0]) < 0.01  # the odometry frame starts at the robot
    with pytest.raises(CostmapError, match="--poses"):
        load_posed_frames(layout, rid, "sideways")


def test_a_tum_file_of_the_true_poses_gives_the_truths_map(world: tuple[Path, Path], tmp_path: Path) -> None:
    sim, _ds = world
    table = read_parquet(TRUTH, SimLayout(sim).truth("building_a", "rec_000"))
    tum = tmp_path / "true.tum"
    lines = [f"{s // S}.{s % S:09d} {x!r} {y!r} 0 0 0 {math.sin(a / 2)!r} {math.cos(a / 2)!r}"
             for s, x, y, a in zip(*(table[c].to_pylist() for c in ("stamp_ns", "x_m", "y_m", "yaw_rad")),
                                   strict=True)]
    tum.write_text("\n".join(lines) + "\n")
    res = CliRunner().invoke(data_app, ["ingest", str(SimLayout(sim).recording("building_a", "rec_000", ".bag")),
                                        "--dataset", str(tmp_path / "ds"), "--no-preview", "--trajectory", str(tum)])
    assert res.exit_code == 0 and "poses trajectory" in res.output, res.output
    layout = DatasetLayout(tmp_path / "ds")
    rid = str(read_recordings(layout)["recording_id"][0].as_py())
    traj, choice = load_posed_trajectory(layout, rid, "map")
    assert choice.source == "trajectory" and traj.dropped_unknown_pose == 0
    p_go, true = _truth_scores(sim, traj)
    assert np.allclose(traj.x, true.x, atol=1e-9) and np.allclose(traj.y, true.y, atol=1e-9)
    built, truth_map = build_costmap(traj, p_go), build_costmap(true, p_go)
    assert built.geometry == truth_map.geometry and np.array_equal(built.costs, truth_map.costs)


def test_frames_the_localiser_was_unsure_of_are_dead_reckoned_and_said(world: tuple[Path, Path]) -> None:
    sim, ds = world
    layout = DatasetLayout(ds)
    rid = str(read_recordings(layout)["recording_id"][0].as_py())
    every, kept_all = load_posed_trajectory(layout, rid, max_pose_std=None)
    traj, choice = load_posed_trajectory(layout, rid)  # the default gate, 0.10 m
    assert kept_all.frames_unsure == 0 and choice.max_pose_std_m == DEFAULT_MAX_POSE_STD_M == 0.10
    frames = read_frames(layout, ["flipped", "stamp_ns", "map_std_m"])
    std = frames.filter(pc.invert(frames["flipped"])).sort_by("stamp_ns")["map_std_m"].to_numpy()
    assert np.isfinite(std).all()  # the simulator's /amcl_pose covariance reaches every frame
    unsure = std > 0.10
    assert unsure.any() and choice.frames_unsure == int(unsure.sum())
    assert choice.frames_unsure_left_out == 0 and len(traj) == len(every)  # none over 10 s after a sure frame
    assert (f"{int(unsure.sum())} frames localised with a std over 0.1 m (--max-pose-std): {int(unsure.sum())} "
            "placed by odometry from the last sure pose") in choice.describe()
    # where the simulated filter was mis-converged, odometry from the last sure pose is far nearer the truth
    _p, true = _truth_scores(sim, every)
    err_loc = np.hypot(every.x - true.x, every.y - true.y)
    err_dr = np.hypot(traj.x - true.x, traj.y - true.y)
    assert np.array_equal(err_dr[~unsure], err_loc[~unsure])  # sure frames keep the localiser's pose
    assert np.median(err_dr[unsure]) < 0.5 * np.median(err_loc[unsure]) and err_dr[unsure].max() < 0.1
    with pytest.raises(CostmapError, match="--max-pose-std"):
        load_posed_frames(layout, rid, max_pose_std=-1.0)


def test_dead_reckoning_holds_the_last_sure_correction_and_gives_up_after_its_limit() -> None:
    stamps = np.array([0, 1, 2, 3, 15], np.int64) * S
    odom = (np.array([0.0, 1.0, 2.0, 3.0, 4.0]), np.zeros(5), np.zeros(5))
    corr_yaw = 0.5  # the localiser's map -> odom: a turn of 0.5 rad and a shift of (10, 0)
    mx = 10 + np.cos(corr_yaw) * odom[0]
    my = np.sin(corr_yaw) * odom[0]
    mx[2] += 0.3  # frame 2: the mis-converged estimate
    unsure = np.array([False, False, True, True, True])
    x, y, yaw = dead_reckon(stamps, (mx, my, np.full(5, corr_yaw)), odom, unsure, 10 * S)
    assert np.allclose(x[:4], 10 + np.cos(corr_yaw) * odom[0][:4]) and np.allclose(y[:4], my[:4])
    assert np.allclose(yaw[:4], corr_yaw)
    assert np.isnan(x[4]) and np.isnan(y[4])  # 14 s after the last sure frame: left out
