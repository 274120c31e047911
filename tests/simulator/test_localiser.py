"""The simulated localiser: corrections that put the odometry on its estimate, noise at the stated size, jumps."""

from __future__ import annotations

import numpy as np

from schemas.planar import compose, inverse
from simulator.floorplan import generate_building
from simulator.localiser import JUMP_M, NOISE_XY_M, NOISE_YAW_RAD, RATE_HZ, localise
from simulator.robot import drive


def test_corrections_map_the_odometry_onto_the_estimate_and_jumps_happen() -> None:
    building = generate_building("b", 11)
    traj = drive(building, building.start_poses[0], 240.0, 3)
    loc = localise(traj, 240.0, 10**18, 4)
    assert abs(len(loc) / 240.0 - RATE_HZ) < 0.1 and np.all(np.diff(loc.stamp_ns) > 0)
    assert np.all(loc.log_ns > loc.stamp_ns)
    ox, oy, oyaw = (np.interp(loc.t, traj.t, v) for v in (traj.odom_x, traj.odom_y, traj.odom_yaw))
    ex, ey, _ = compose(loc.corr_x, loc.corr_y, loc.corr_yaw, ox, oy, oyaw)
    assert np.allclose(ex, loc.est_x) and np.allclose(ey, loc.est_y)
    assert loc.jumps >= 2 and loc.jumps % 2 == 0  # into a mis-converged episode and out again
    tx, ty = np.interp(loc.t, traj.t, traj.x), np.interp(loc.t, traj.t, traj.y)
    steps = np.hypot(np.diff(loc.est_x - tx), np.diff(loc.est_y - ty))  # how the estimate's error moves
    assert int((steps > 0.1).sum()) == loc.jumps and loc.jumps < 0.02 * steps.size
    assert JUMP_M[0] - 0.05 <= steps.max() <= JUMP_M[1] + 0.1
    assert np.median(loc.err_m) < 3 * NOISE_XY_M
    again = localise(traj, 240.0, 10**18, 4)
    assert np.array_equal(again.corr_x, loc.corr_x)  # seeded


def test_the_covariance_grows_while_the_filter_is_mis_converged() -> None:
    building = generate_building("b", 11)
    traj = drive(building, building.start_poses[0], 240.0, 3)
    loc = localise(traj, 240.0, 10**18, 4)
    tx, ty = np.interp(loc.t, traj.t, traj.x), np.interp(loc.t, traj.t, traj.y)
    # the mis-converged offset: the error's jump part, seen as the steps > 0.1 m of the error (see the test above)
    err = np.hypot(loc.est_x - tx, loc.est_y - ty)
    lost = loc.std_xy_m > NOISE_XY_M + 1e-9
    assert lost.any() and not lost.all()
    assert np.allclose(loc.std_xy_m[~lost], NOISE_XY_M) and np.all(loc.std_yaw_rad >= NOISE_YAW_RAD - 1e-12)
    assert np.all(loc.std_xy_m[lost] >= np.hypot(NOISE_XY_M, JUMP_M[0]) - 1e-9)  # as large as the smallest jump
    assert np.median(err[lost]) > 3 * np.median(err[~lost])  # unsure exactly where it is wrong
    edges = int(np.abs(np.diff(lost.astype(int))).sum()) + int(lost[0]) + int(lost[-1])
    assert edges == loc.jumps  # into and out of each episode


def test_inverse_undoes_compose() -> None:
    x, y, yaw = np.array([1.0, -2.0]), np.array([0.5, 3.0]), np.array([0.3, -2.0])
    ix, iy, iyaw = inverse(x, y, yaw)
    zx, zy, zyaw = compose(x, y, yaw, ix, iy, iyaw)
    assert np.allclose(zx, 0) and np.allclose(zy, 0) and np.allclose(zyaw, 0)
