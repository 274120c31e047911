from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest

from costmap.build import CostmapParams, Trajectory, build_costmap, geometry_for
from costmap.errors import CostmapError
from costmap.inflation import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION
from pipeline.dataset.manifest import read_frames
from tests.factories import make_dataset


def _approach(n_go: int = 12, n_nogo: int = 5) -> tuple[Trajectory, np.ndarray]:
    """The robot drives along +x at 0.2 m per frame, then stops at x = 2.2 facing a wall (NO GO)."""
    xs = np.concatenate([np.arange(n_go) * 0.2, np.full(n_nogo, 2.2)])
    traj = Trajectory.from_arrays(xs, np.zeros_like(xs), np.zeros_like(xs))
    return traj, np.concatenate([np.full(n_go, 0.95), np.full(n_nogo, 0.05)])


def test_no_go_puts_lethal_cells_at_the_look_ahead_across_the_footprint() -> None:
    traj, p_go = _approach()
    params = CostmapParams(projection="band")
    cm = build_costmap(traj, p_go, params)
    g = cm.geometry
    rows, cols = np.nonzero(cm.lethal)
    x, y = g.cell_to_world(rows, cols)
    assert x.min() >= 2.2 + 0.8 - 1e-9 and x.max() <= 2.2 + 1.0 + 1e-9  # the band 0.8..1.0 m ahead
    half = params.footprint_width_m / 2
    assert half - g.resolution <= np.abs(y).max() <= half + 1e-9  # across the footprint width
    r0, c_robot = g.world_to_cell(1.0, 0.0)
    assert cm.costs[int(r0), int(c_robot)] == 0  # driven through: free
    r_in, c_in = g.world_to_cell(2.2 + 0.8 - 0.1, 0.0)
    assert cm.costs[int(r_in), int(c_in)] == INSCRIBED_INFLATED_OBSTACLE  # 0.1 m from lethal < 0.18 m radius
    r_far, c_far = g.world_to_cell(2.2, 1.5)
    assert cm.costs[int(r_far), int(c_far)] == NO_INFORMATION


def test_one_wrong_no_go_is_outvoted_by_the_go_frames_around_it() -> None:
    xs = np.arange(40) * 0.1
    traj = Trajectory.from_arrays(xs, np.zeros_like(xs), np.zeros_like(xs))
    p_go = np.full(40, 0.9)
    p_go[15] = 0.1  # a false NO GO: the robot drives on through that spot
    cm = build_costmap(traj, p_go, CostmapParams())
    assert not cm.lethal.any()
    single = build_costmap(Trajectory.from_arrays([0.0], [0.0], [0.0]), [0.1], CostmapParams())
    assert single.lethal.any()  # alone, the same evidence is an obstacle


def test_build_from_factory_frames_uses_unflipped_rows_in_time_order(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("alpha",), frames_per_recording=36)
    frames = read_frames(ds.layout)
    traj = Trajectory.from_frames(frames)
    assert len(traj) == 36 and all(not f.endswith(":flip") for f in traj.frame_id)
    assert np.all(np.diff(traj.stamp_ns) > 0) and len(traj.image_path) == 36
    p_go = np.array([0.9 if ds.truth[f] else 0.1 for f in traj.frame_id])  # the factory's truth as predictions
    cm = build_costmap(frames, p_go, CostmapParams())
    assert cm.costs.shape == geometry_for(traj, CostmapParams()).shape
    # the factory robot drives on through every stop, so the GO frames after each NO GO clear its band
    assert (p_go < 0.5).sum() > 0 and not cm.lethal.any()
    ended_blocked = p_go.copy()
    ended_blocked[-4:] = 0.1  # had the log ended facing an obstacle, it would stay in the map
    cm2 = build_costmap(frames, ended_blocked, CostmapParams(projection="band"))
    r, c = cm2.geometry.world_to_cell(traj.x[-1] + 0.9, 0.0)
    assert cm2.costs[int(r), int(c)] == LETHAL_OBSTACLE
    # nearest: where the last GO frame's footprint ended (x[-5] + 1.0 m), the first cells nobody saw free
    cm3 = build_costmap(frames, ended_blocked, CostmapParams(projection="nearest"))
    r, c = cm3.geometry.world_to_cell(traj.x[-5] + 1.0 + 0.05, 0.0)
    assert cm3.costs[int(r), int(c)] == LETHAL_OBSTACLE
    r, c = cm3.geometry.world_to_cell(traj.x[-5] + 1.0 - 0.05, 0.0)
    assert cm3.lethal.sum() > 0 and cm3.costs[int(r), int(c)] != LETHAL_OBSTACLE
    assert (cm.costs[cm.observations == 0] != 0).all()  # never observed cells are never free


def test_trajectory_from_frames_drops_unknown_poses(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("alpha",), frames_per_recording=12)
    frames = read_frames(ds.layout)
    x = frames["x_m"].to_numpy().copy()
    x[:4] = np.nan
    frames = frames.set_column(frames.schema.get_field_index("x_m"), "x_m", pc.cast(x, "double"))
    traj = Trajectory.from_frames(frames)
    assert len(traj) == 10 and traj.dropped_unknown_pose == 2
    all_nan = frames.set_column(frames.schema.get_field_index("x_m"), "x_m",
                                pc.cast(np.full(frames.num_rows, np.nan), "double"))
    with pytest.raises(CostmapError, match="none of 12 frames has a known odometry pose"):
        Trajectory.from_frames(all_nan)


def test_build_rejects_scores_of_wrong_length_or_range() -> None:
    traj = Trajectory.from_arrays([0.0, 0.1], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(CostmapError, match="1 scores for 2 frames"):
        build_costmap(traj, [0.5], CostmapParams())
    with pytest.raises(CostmapError, match=r"must lie in \[0, 1\]"):
        build_costmap(traj, [0.5, np.nan], CostmapParams())
    with pytest.raises(CostmapError, match="exceeds the look-ahead"):
        CostmapParams(look_ahead_m=0.5, hit_depth_m=0.6)


def test_params_round_trip_through_a_dict() -> None:
    params = CostmapParams(look_ahead_m=0.8, robot_radius_m=0.2)
    assert CostmapParams.from_dict(params.to_dict()) == params


def test_nearest_projection_marks_the_face_a_robot_drove_up_to() -> None:
    """GO frames free the floor up to a wall 0.6 m past the last GO frame's footprint; the robot stops 0.5 m before
    the wall with NO GO frames: the mark is the wall's face, not the band 0.8..1.0 m ahead (on the wall's far side
    or on floor); cells seen free are never marked."""
    wall = 3.0
    go_x = np.arange(0.0, wall - 1.0 - 0.01, 0.1)  # GO while the wall is over 1 m ahead
    stop = wall - 0.5
    xs = np.concatenate([go_x, np.arange(go_x[-1] + 0.1, stop + 1e-9, 0.1), np.full(4, stop)])
    n_go = len(go_x)
    traj = Trajectory.from_arrays(xs, np.zeros_like(xs), np.zeros_like(xs))
    p_go = np.where(np.arange(len(xs)) < n_go, 0.95, 0.05)
    near = build_costmap(traj, p_go, CostmapParams(projection="nearest"))
    band = build_costmap(traj, p_go, CostmapParams())
    x_near = near.geometry.cell_to_world(*np.nonzero(near.lethal))[0]
    x_band = band.geometry.cell_to_world(*np.nonzero(band.lethal))[0]
    assert x_near.min() >= go_x[-1] + 1.0 - 1e-9  # nothing on the floor the GO frames saw
    assert x_near.max() <= go_x[-1] + 1.0 + 0.2 + 0.05 + 1e-9  # hit_depth (and a cell) beyond the first unseen
    assert x_band.max() > stop + 0.9  # the band lands up to 1.0 m ahead of the stop, past the face
    assert near.lethal.sum() < band.lethal.sum()
