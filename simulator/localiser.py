"""A noisy localiser, as AMCL or a SLAM front end runs on a robot: ``map -> odom`` corrections at a few Hz.

The localiser's estimate of the robot's pose in the map is the true pose plus an error:

- a small, slowly wandering error (an AR(1) process per axis: :data:`NOISE_XY_M` in x and y, :data:`NOISE_YAW_RAD`
  in heading, correlation time :data:`NOISE_TAU_S`), as a converged particle filter gives;
- now and then (on average every :data:`JUMP_EVERY_S`) the filter mis-converges: the estimate *jumps* by 0.12 to
  0.30 m (and up to 2 degrees) and jumps back after 2 to 6 s, as AMCL does when it re-localises.

Its covariance says how sure it is, as AMCL's does (the spread of its particle cloud): while converged, the standard
deviation is the noise's own (:data:`NOISE_XY_M`, :data:`NOISE_YAW_RAD`); while mis-converged the cloud holds
both hypotheses, so the standard deviation grows to cover the offset (``hypot(NOISE_XY_M, offset)``, in yaw
likewise) until the filter jumps back. This simulated filter always knows when it is lost; a real one can be
confidently wrong (a tight cloud at the wrong place), which no covariance shows.

It publishes at :data:`RATE_HZ` (with jitter) the correction ``map -> odom = estimate * odom(t)^-1`` on ``/tf``
(beside the odometry's ``odom -> base_link``) and the estimate itself on ``/amcl_pose``
(``geometry_msgs/PoseWithCovarianceStamped``, frame ``map``, with that covariance). Everything follows from the
seed; the covariance takes no random draw of its own, so the poses are those of a seed without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from schemas.planar import compose, inverse
from simulator.robot import Trajectory

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

RATE_HZ = 5.0
NOISE_XY_M = 0.03
NOISE_YAW_RAD = 0.01
NOISE_TAU_S = 2.0
JUMP_EVERY_S = 60.0
JUMP_M = (0.12, 0.30)
JUMP_YAW_RAD = 0.035
JUMP_HOLD_S = (2.0, 6.0)
LOG_DELAY_NS = (3_000_000, 12_000_000)  # receive time after the header stamp


@dataclass(frozen=True, eq=False)
class Localisation:
    """The localiser's messages: at each update time, the correction ``map -> odom`` and the pose estimate.

    ``t`` is seconds since the start of the recording; ``stamp_ns`` / ``log_ns`` its header stamp and receive time.
    ``jumps`` counts the jumps of the estimate (into and out of a mis-converged episode); ``std_xy_m`` /
    ``std_yaw_rad`` are the standard deviations the localiser reports with each estimate (its covariance).
    """

    t: F64
    stamp_ns: I64
    log_ns: I64
    corr_x: F64
    corr_y: F64
    corr_yaw: F64
    est_x: F64
    est_y: F64
    est_yaw: F64
    err_m: F64
    jumps: int
    std_xy_m: F64
    std_yaw_rad: F64

    def __len__(self) -> int:
        return int(self.t.size)


def _ar1(rng: np.random.Generator, n: int, dt: F64, sigma: float) -> F64:
    out = np.zeros(n)
    if n:
        out[0] = sigma * rng.standard_normal()
    for i in range(1, n):
        a = math.exp(-float(dt[i - 1]) / NOISE_TAU_S)
        out[i] = a * out[i - 1] + sigma * math.sqrt(1 - a * a) * rng.standard_normal()
    return out


def _episodes(rng: np.random.Generator, t: F64) -> tuple[F64, F64, F64, int]:
    """The mis-converged offsets ``(dx, dy, dyaw)`` at each time, and the number of jumps."""
    dx, dy, dyaw = np.zeros(t.size), np.zeros(t.size), np.zeros(t.size)
    jumps = 0
    if t.size == 0:
        return dx, dy, dyaw, 0
    at = float(t[0]) + rng.exponential(JUMP_EVERY_S)
    while at < t[-1]:
        hold = rng.uniform(*JUMP_HOLD_S)
        size, angle = rng.uniform(*JUMP_M), rng.uniform(-math.pi, math.pi)
        inside = (t >= at) & (t < at + hold)
        dx[inside] += size * math.cos(angle)
        dy[inside] += size * math.sin(angle)
        dyaw[inside] += rng.uniform(-JUMP_YAW_RAD, JUMP_YAW_RAD)
        jumps += 2 if inside.any() else 0
        at += hold + rng.exponential(JUMP_EVERY_S)
    return dx, dy, dyaw, jumps


def localise(traj: Trajectory, duration_s: float, t0_ns: int, seed: int) -> Localisation:
    """The localiser's updates over a drive (``t0_ns``: the robot clock at ``t = 0``)."""
    rng = np.random.default_rng(seed)
    period = 1.0 / RATE_HZ
    grid = np.arange(0.0, duration_s, period)
    t = grid + rng.uniform(-0.2, 0.2, grid.size) * period
    t = np.clip(np.sort(t), 0.0, duration_s)
    n = t.size
    dt = np.diff(t) if n > 1 else np.zeros(0)
    ex, ey = _ar1(rng, n, dt, NOISE_XY_M), _ar1(rng, n, dt, NOISE_XY_M)
    eyaw = _ar1(rng, n, dt, NOISE_YAW_RAD)
    jx, jy, jyaw, jumps = _episodes(rng, t)
    tx, ty, tyaw = (np.interp(t, traj.t, v) for v in (traj.x, traj.y, traj.yaw))
    est_x, est_y, est_yaw = tx + ex + jx, ty + ey + jy, tyaw + eyaw + jyaw
    ox, oy, oyaw = (np.interp(t, traj.t, v) for v in (traj.odom_x, traj.odom_y, traj.odom_yaw))
    cx, cy, cyaw = compose(est_x, est_y, est_yaw, *inverse(ox, oy, oyaw))
    stamp = t0_ns + np.round(t * 1e9).astype(np.int64)
    log = stamp + rng.integers(*LOG_DELAY_NS, size=n)
    wrap = np.arctan2(np.sin(cyaw), np.cos(cyaw))
    return Localisation(t=t, stamp_ns=stamp, log_ns=log, corr_x=cx, corr_y=cy, corr_yaw=wrap, est_x=est_x,
                        est_y=est_y, est_yaw=np.arctan2(np.sin(est_yaw), np.cos(est_yaw)),
                        err_m=np.hypot(est_x - tx, est_y - ty), jumps=jumps,
                        std_xy_m=np.hypot(NOISE_XY_M, np.hypot(jx, jy)), std_yaw_rad=np.hypot(NOISE_YAW_RAD, jyaw))
