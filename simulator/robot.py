"""A Turtlebot-like differential-drive robot, driven the way a person tele-operates one, and its sensors' clocks.

:func:`drive` runs a tele-operator: pick a direction with a long free run (preferring runs that end at an obstacle
or a drop, as someone collecting traversability data does), turn in place towards it, cruise at 0.4 to 0.7 m/s with
a little wobble, slow down and stop 0.2 to 0.85 m before whatever ends the run, stand there, sometimes look left and
right, then usually reverse away and pick a new direction; now and then pause or change direction in open space.
The robot follows the commands with acceleration limits and never enters a non-floor cell.

Odometry integrates the true motion through wheel-like errors: a per-recording scale error on speed and turn rate,
a slowly wandering yaw-rate bias and white noise while moving, so the odometry pose drifts from the truth.
:func:`message_times` places odometry (20 to 50 Hz), cmd_vel (10 Hz) and camera frames (15 fps, jittered, a few
dropped) on the robot's clock, each with a header stamp and a slightly later log (receive) time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from simulator.world import FLOOR, KINDS, ROBOT_RADIUS_M, Building, footprint_clearance

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

SIM_HZ = 100
ACCEL, DECEL, ANG_ACCEL = 0.6, 1.0, 2.5  # m/s^2, m/s^2, rad/s^2
_CIRCLE = np.linspace(0, 2 * math.pi, 16, endpoint=False)
_KIND_WEIGHT = {"wall": 1.0, "door": 3.0, "drop": 4.0, "box": 4.0, "furniture": 3.0, "person": 4.0, "bin": 4.0,
                "fence": 4.0, "cart": 4.0}


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The simulated motion at :data:`SIM_HZ`: truth in the map frame, commands, and odometry in the odom frame.

    The odometry frame starts at the true start pose: ``p_map = R(start_yaw) p_odom + start_xy`` at ``t = 0``.
    """

    t: F64
    x: F64
    y: F64
    yaw: F64  # unwrapped
    v: F64  # true signed forward speed
    w: F64
    cmd_v: F64
    cmd_w: F64
    odom_x: F64
    odom_y: F64
    odom_yaw: F64  # unwrapped
    odom_v: F64
    odom_w: F64
    states: tuple[str, ...]  # driver state at each step (for statistics)

    @property
    def start(self) -> tuple[float, float, float]:
        return float(self.x[0]), float(self.y[0]), float(self.yaw[0])

    def at(self, t: F64) -> tuple[F64, F64, F64, F64]:
        """True ``(x, y, yaw, v)`` interpolated at times ``t`` (s)."""
        return (np.interp(t, self.t, self.x), np.interp(t, self.t, self.y), np.interp(t, self.t, self.yaw),
                np.interp(t, self.t, self.v))


def _disc_free(building: Building, x: float, y: float, r: float = ROBOT_RADIUS_M + 0.02) -> bool:
    kinds = building.kind_at(x + r * np.cos(_CIRCLE), y + r * np.sin(_CIRCLE))
    return bool((kinds == FLOOR).all()) and building.kind_at(np.array([x]), np.array([y]))[0] == FLOOR


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Operator:
    """The tele-operator's state machine (commands only; physics happens in :func:`drive`)."""

    def __init__(self, building: Building, rng: np.random.Generator) -> None:
        self.b = building
        self.rng = rng
        self.state = "plan"
        self.timer = 0.0
        self.target_yaw = 0.0
        self.cruise = 0.5
        self.stop_dist = 0.5
        self.ahead = 10.0
        self.ahead_t = -1.0
        self.wobble = 0.0
        self.turn_rate = 0.7
        self.look: list[float] = []
        self.reverse_left = 0.0
        self.last_blocked_yaw: float | None = None
        self.cruise_time = 0.0

    def plan(self, x: float, y: float, yaw: float) -> None:
        rng = self.rng
        headings = yaw + np.linspace(-math.pi, math.pi, 36, endpoint=False) + rng.uniform(-0.08, 0.08)
        scores = np.zeros(len(headings))
        dists = np.zeros(len(headings))
        for i, hd in enumerate(headings):
            dist, kind = footprint_clearance(self.b, x, y, float(hd), max_range=14.0, width=0.5)
            dists[i] = dist
            if dist < 3.5:
                continue
            turn = abs(_wrap(float(hd) - yaw))
            back = 1.0
            if self.last_blocked_yaw is not None and abs(_wrap(float(hd) - self.last_blocked_yaw)) < 0.5:
                back = 0.05
            length = (min(dist, 12.0) / 12.0) ** 1.5
            scores[i] = length * _KIND_WEIGHT.get(KINDS[kind], 1.5) * (1.2 - 0.3 * turn / math.pi) * back
        if scores.sum() <= 0:
            i = int(np.argmax(dists))
        else:
            p = scores**2 / (scores**2).sum()
            i = int(rng.choice(len(headings), p=p))
        self.target_yaw = float(headings[i])
        self.turn_rate = float(rng.uniform(0.9, 1.3))
        self.state = "turn"

    def start_cruise(self) -> None:
        rng = self.rng
        self.cruise = float(rng.uniform(0.45, 0.7))
        self.stop_dist = float(rng.uniform(0.22, 0.32)) if rng.random() < 0.2 else float(rng.uniform(0.32, 0.85))
        self.state = "cruise"

    def command(self, t: float, dt: float, x: float, y: float, yaw: float, v: float) -> tuple[float, float]:
        rng = self.rng
        if self.state == "plan":
            self.plan(x, y, yaw)
        if self.state in ("cruise", "approach") and t - self.ahead_t >= 0.1:
            self.ahead, _ = footprint_clearance(self.b, x, y, yaw, max_range=6.0)
            self.ahead_t = t
        self.wobble += -self.wobble * dt / 1.5 + rng.normal(0, 0.06) * math.sqrt(dt)
        if self.state == "turn":
            err = _wrap(self.target_yaw - yaw)
            if abs(err) < 0.04:
                self.start_cruise()
                return 0.0, 0.0
            return 0.0, math.copysign(min(self.turn_rate, 0.3 + 1.5 * abs(err)), err)
        if self.state == "cruise":
            self.cruise_time += dt
            w = 1.2 * _wrap(self.target_yaw - yaw) + self.wobble
            if self.ahead < self.stop_dist + 0.45 + self.cruise**2 / (2 * 0.5):
                self.state = "approach"
            elif rng.random() < dt / 150.0 and self.cruise_time > 0.44 * t:
                self.state, self.timer = "pause", float(rng.uniform(1.5, 4.0))
            elif rng.random() < dt / 200.0:
                self.state = "plan"
            return self.cruise, w
        if self.state == "approach":
            w = 1.2 * _wrap(self.target_yaw - yaw) + 0.5 * self.wobble
            gap = self.ahead - self.stop_dist
            if gap <= 0.01:
                self.state = "stop"
                # an operator collecting data keeps a balance of driving and looking at obstacles
                frac = self.cruise_time / max(t, 1.0)
                self.timer = float(rng.uniform(2.5, 5.0)) * float(np.clip((frac / 0.42) ** 3, 0.6, 3.0))
                self.look = []
                if rng.random() < 0.35:
                    a = float(rng.uniform(0.2, 0.5))
                    self.look = [yaw + a, yaw - a, yaw] if rng.random() < 0.5 else [yaw - a, yaw + a, yaw]
                self.last_blocked_yaw = yaw
                return 0.0, 0.0
            return float(np.clip(0.8 * gap + 0.08, 0.08, self.cruise)), w
        if self.state == "pause":
            self.timer -= dt
            if self.timer <= 0:
                self.state = "cruise"
            return 0.0, 0.0
        if self.state == "stop":
            self.timer -= dt
            if self.look and self.timer < 4.0:
                err = _wrap(self.look[0] - yaw)
                if abs(err) < 0.04:
                    self.look.pop(0)
                    return 0.0, 0.0
                return 0.0, math.copysign(min(0.5, 0.2 + abs(err)), err)
            if self.timer <= 0:
                behind, _ = footprint_clearance(self.b, x, y, yaw + math.pi, max_range=1.5)
                want = float(rng.uniform(0.25, 0.6))
                if rng.random() < 0.75 and behind > want + 0.3:
                    self.state, self.reverse_left = "reverse", want
                else:
                    self.state = "plan"
            return 0.0, 0.0
        if self.state == "reverse":
            self.reverse_left -= abs(v) * dt
            if self.reverse_left <= 0:
                self.state = "plan"
                return 0.0, 0.0
            return -0.2, 0.0
        return 0.0, 0.0


def drive(building: Building, start: tuple[float, float, float], duration_s: float, seed: int) -> Trajectory:
    """Tele-operate the robot in ``building`` from ``start`` for ``duration_s`` seconds.

    Args:
        building: The world.
        start: True start pose ``(x, y, yaw)`` in the map frame.
        duration_s: Length of the drive (s).
        seed: Everything random (operator, odometry errors) follows from it.

    Returns:
        The trajectory at :data:`SIM_HZ`.
    """
    rng = np.random.default_rng(seed)
    op = _Operator(building, rng)
    dt = 1.0 / SIM_HZ
    n = round(duration_s * SIM_HZ) + 1
    out = {k: np.zeros(n) for k in ("x", "y", "yaw", "v", "w", "cv", "cw", "ox", "oy", "oyaw", "ov", "ow")}
    states: list[str] = []
    x, y, yaw = start
    v = w = 0.0
    ox = oy = oyaw = 0.0
    scale_v, scale_w = 1.0 + rng.normal(0, 0.015), 1.0 + rng.normal(0, 0.01)
    bias = rng.normal(0, 0.0015)
    for i in range(n):
        t = i * dt
        cv, cw = op.command(t, dt, x, y, yaw, v)
        # robot dynamics: acceleration limits
        lim = (ACCEL if abs(cv) > abs(v) else DECEL) * dt
        v += float(np.clip(cv - v, -lim, lim))
        w += float(np.clip(cw - w, -ANG_ACCEL * dt, ANG_ACCEL * dt))
        nx, ny = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt
        if (v != 0.0) and not _disc_free(building, nx, ny):
            v, nx, ny = 0.0, x, y
            if op.state in ("cruise", "approach", "reverse"):
                op.state, op.timer, op.look = "stop", float(rng.uniform(1.0, 3.0)), []
                op.last_blocked_yaw = yaw
        x, y, yaw = nx, ny, yaw + w * dt
        # odometry: wheel scale errors, a wandering yaw-rate bias and noise while moving
        moving = abs(v) > 1e-4 or abs(w) > 1e-4
        bias += rng.normal(0, 0.0002) * math.sqrt(dt)
        ov = v * scale_v + (rng.normal(0, 0.004 + 0.01 * abs(v)) if moving else 0.0)
        ow = w * scale_w + ((bias + rng.normal(0, 0.01 + 0.02 * abs(w))) if moving else 0.0)
        ox += ov * math.cos(oyaw) * dt
        oy += ov * math.sin(oyaw) * dt
        oyaw += ow * dt
        for k, val in (("x", x), ("y", y), ("yaw", yaw), ("v", v), ("w", w), ("cv", cv), ("cw", cw),
                       ("ox", ox), ("oy", oy), ("oyaw", oyaw), ("ov", ov), ("ow", ow)):
            out[k][i] = val
        states.append(op.state)
    return Trajectory(
        t=np.arange(n, dtype=np.float64) * dt, x=out["x"], y=out["y"], yaw=out["yaw"], v=out["v"], w=out["w"],
        cmd_v=out["cv"], cmd_w=out["cw"], odom_x=out["ox"], odom_y=out["oy"], odom_yaw=out["oyaw"], odom_v=out["ov"],
        odom_w=out["ow"], states=tuple(states),
    )


@dataclass(frozen=True, eq=False)
class MessageTimes:
    """Header stamps and log times (ns since the recording's clock start), per stream.

    ``camera_t`` is each written camera frame's capture time on the simulation clock (s), ``camera_grid`` its
    index on the nominal 15 fps grid (dropped frames leave gaps).
    """

    camera_t: F64
    camera_grid: I64
    camera_stamp_ns: I64
    camera_log_ns: I64
    odom_t: F64
    odom_stamp_ns: I64
    odom_log_ns: I64
    cmd_t: F64
    cmd_log_ns: I64
    odom_hz: float


def message_times(duration_s: float, t0_ns: int, seed: int, fps: float = 15.0, video: bool = False) -> MessageTimes:
    """Place camera frames, odometry and cmd_vel messages on the robot's clock.

    Args:
        duration_s: Recording length (s); streams start a little after 0 and end before it.
        t0_ns: Clock time of the simulation's ``t = 0`` (ns, e.g. a ROS time).
        seed: Seeds the jitter, latencies, drops and odometry rate.
        fps: Camera rate.
        video: A video holds frames exactly ``1/fps`` apart, none dropped.

    Returns:
        The times.
    """
    rng = np.random.default_rng(seed)
    odom_hz = float(rng.choice([20.0, 25.0, 30.0, 40.0, 50.0]))
    t_end = duration_s - 0.05
    # odometry: from t=0.02, a steady rate with a little jitter on the stamps
    odom_t = np.arange(0.02, t_end, 1.0 / odom_hz)
    odom_t = odom_t + rng.normal(0, 0.0003, odom_t.shape)
    odom_lat = rng.uniform(0.0005, 0.004, odom_t.shape)
    # cmd_vel from the joystick at 10 Hz (no header)
    cmd_t = np.arange(0.0, t_end, 0.1) + rng.uniform(0, 0.01)
    cmd_lat = rng.uniform(0.001, 0.003, cmd_t.shape)
    # camera
    start = 0.25
    grid = np.arange(int((t_end - start) * fps))
    cam_t = start + grid / fps
    if video:
        keep = np.ones(grid.shape, bool)
        cam_lat = np.full(grid.shape, 0.0)
    else:
        cam_t = cam_t + rng.normal(0, 0.0015, cam_t.shape)
        keep = rng.random(grid.shape) > 0.008
        for b in np.flatnonzero(rng.random(grid.shape) < 0.0015):  # occasional bursts of drops
            keep[b:b + int(rng.integers(2, 5))] = False
        keep[0] = True
        cam_lat = 0.028 + rng.gamma(2.0, 0.004, grid.shape)
    cam_t, grid, cam_lat = cam_t[keep], grid[keep], cam_lat[keep]

    def ns(t: F64) -> I64:
        out: I64 = t0_ns + np.round(t * 1e9).astype(np.int64)
        return out

    cam_log = np.maximum.accumulate(ns(cam_t + cam_lat))
    cam_log[1:] = np.maximum(cam_log[1:], cam_log[:-1] + 1)
    return MessageTimes(
        camera_t=cam_t, camera_grid=grid.astype(np.int64), camera_stamp_ns=ns(cam_t), camera_log_ns=cam_log,
        odom_t=odom_t, odom_stamp_ns=ns(odom_t), odom_log_ns=ns(odom_t + odom_lat), cmd_t=cmd_t,
        cmd_log_ns=ns(cmd_t + cmd_lat), odom_hz=odom_hz,
    )
