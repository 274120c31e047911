"""Signed forward speed and pose at each frame's time.

Speed sources, in order of preference (``frames.speed_source``):

- ``odometry_twist``: ``nav_msgs/Odometry`` ``twist.twist.linear.x`` (body frame, so reversing is negative);
- ``odometry_pose``: pose differences projected on the heading, ``(dx cos(yaw) + dy sin(yaw)) / dt`` over at least
  :data:`POSE_DIFF_MIN_DT_S`, used when the odometry's twist is empty (all zero or missing while the pose moves),
  or when the twist is not the robot's forward speed (below);
- ``cmd_vel``: ``geometry_msgs/Twist(Stamped)`` ``linear.x``, used only when the log has no odometry;
- ``csv``: a video's odometry CSV (its ``vx`` column, else its pose differences, by the same rules).

**Non-finite values.** NaN and inf are dropped per field (``vx``; ``x``/``y`` as a pair; ``yaw``) before
anything else, with a warning that counts them; each field is then interpolated over its own finite samples, so a
bad value costs nothing but its own sample, while a gap longer than ``max_gap_s`` between a field's finite samples
stays unknown. A field that is absent altogether (all NaN: cmd_vel has no pose) is not warned about.

**Pose without yaw.** When the speed comes from the pose and there is no yaw (a CSV with only ``x``, ``y``; an
Odometry with an all-zero quaternion), the heading is the direction of travel: speed is the distance travelled per
time, so the robot is assumed to drive forward (a warning says so; reversing would read as forward).

**Twist in another frame.** A twist whose ``child_frame_id`` names a world frame (last path segment ``odom``,
``map``, ``world``, ``earth`` or ``utm``, optionally with a ``_suffix``: :func:`is_world_frame`) is not the
robot's forward speed; nor is one that disagrees in sign with the pose differences in more than half of the moving
samples (pose speed of at least :data:`SIGN_CHECK_MIN_SPEED`, twist of at least :data:`SIGN_CHECK_MIN_TWIST`, at
least :data:`SIGN_CHECK_MIN_SAMPLES` of them) over the first :data:`SIGN_CHECK_S` seconds of motion (only checked
when the pose has a yaw). Either gives a warning, and the pose-difference speed is used when the pose moves.

**Back lens.** ``reverse=True`` (``--lens back``) negates the forward speed: the back lens looks where the robot
has been, so driving forward is reversing for it. Pose and yaw stay the robot's.

Values are interpolated linearly between the two samples around a frame time (yaw on the unwrapped angle). Across a
gap between samples longer than ``max_gap_s`` (default 0.5 s), or outside the field's time span, the value is
unknown (NaN), so Algorithm 1 can never make that frame positive.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.readers.base import CMD_VEL_TYPES, MotionSeries

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

POSE_DIFF_MIN_DT_S = 0.1
POSE_MOVES_M = 0.05
DEFAULT_MAX_GAP_S = 0.5
#: The twist/pose sign check: over this many seconds from the first moving sample ...
SIGN_CHECK_S = 5.0
#: ... samples whose pose-difference speed (m/s) is at least this ...
SIGN_CHECK_MIN_SPEED = 0.1
#: ... and whose twist (m/s) is at least this ...
SIGN_CHECK_MIN_TWIST = 0.05
#: ... at least this many of them, or the check is skipped.
SIGN_CHECK_MIN_SAMPLES = 5

_WORLD_FRAME = re.compile(r"(odom|map|world|earth|utm)([_-]\w*)?", re.IGNORECASE)


def is_world_frame(frame: str) -> bool:
    """Whether a tf frame name is a world frame (``odom``, ``map``, ``world``, ``earth``, ``utm``, ``odom_combined``,
    ``robot1/odom`` ...), i.e. a twist with that ``child_frame_id`` is not expressed in the robot's body frame."""
    last = frame.strip().strip("/").rsplit("/", 1)[-1]
    return bool(last) and _WORLD_FRAME.fullmatch(last) is not None


@dataclass(frozen=True)
class MotionTrack:
    """Motion on the recording's time base, each field over its own finite samples, sorted by time.

    ``t_ns`` are the pose samples (``x``, ``y``), ``yaw_t_ns`` the heading samples, ``vx_t_ns`` the speed samples
    (the twist's times, or the midpoints of pose differences). ``warnings`` are one line each (values dropped,
    inferred units, the twist's frame), for the ingest to print.
    """

    t_ns: I64
    x: F64
    y: F64
    yaw_t_ns: I64
    yaw: F64
    vx_t_ns: I64
    vx: F64
    source: str
    max_gap_ns: int
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class FrameMotion:
    """Speed and pose at each queried time (NaN where unknown)."""

    speed: F64
    x: F64
    y: F64
    yaw: F64


def _pose_speed(t_ns: I64, x: F64, y: F64, heading_at: F64 | None, max_gap_ns: int) -> tuple[I64, F64]:
    """Pose-difference speed at the midpoints of windows of at least :data:`POSE_DIFF_MIN_DT_S` (finite ones only).

    ``heading_at`` is the yaw at each pose sample (NaN where unknown); None takes the direction of travel (speed
    is the distance per time, never negative).
    """
    n = t_ns.size
    if n < 2:
        return np.zeros(0, np.int64), np.zeros(0)
    j = np.searchsorted(t_ns, t_ns + int(POSE_DIFF_MIN_DT_S * 1e9), side="left")
    i = np.arange(n)
    ok = j < n
    i, j = i[ok], j[ok]
    dt = (t_ns[j] - t_ns[i]) / 1e9
    # a window of consecutive samples is gap-free iff every step in it is <= max_gap
    steps = np.diff(t_ns)
    big = np.concatenate(([0], np.cumsum(steps > max_gap_ns)))
    gap_free = big[j] - big[i] == 0
    dx, dy = x[j] - x[i], y[j] - y[i]
    with np.errstate(invalid="ignore", divide="ignore"):
        if heading_at is None:
            v = np.hypot(dx, dy) / dt
        else:
            hi, hj = heading_at[i], heading_at[j]
            heading = np.arctan2(np.sin(hi) + np.sin(hj), np.cos(hi) + np.cos(hj))
            v = (dx * np.cos(heading) + dy * np.sin(heading)) / dt
    v = np.where(gap_free & (dt > 0), v, np.nan)
    mid = t_ns[i] + (t_ns[j] - t_ns[i]) // 2
    keep = np.isfinite(v)
    return mid[keep].astype(np.int64), v[keep].astype(np.float64)


def _dropped(topic: str, label: str, max_gap_s: float, fin: npt.NDArray[np.bool_], *values: F64) -> list[str]:
    """The warning for the non-finite samples of one field (none when there are none, or the field is absent)."""
    n = int(fin.size)
    bad = n - int(fin.sum())
    n_inf = int(np.logical_or.reduce([np.isinf(v) for v in values]).sum()) if n else 0
    if bad == 0 or not (fin.any() or n_inf):
        return []
    return [f"{bad} of {n} {label} values of {topic} were NaN/inf ({bad - n_inf} NaN, {n_inf} inf) and were "
            f"dropped before interpolation ({label} is interpolated over its finite samples; a gap over "
            f"{max_gap_s:g} s between them stays unknown)"]


def _sign_check(tv: I64, v: F64, pt: I64, pv: F64, max_gap_ns: int) -> tuple[int, int] | None:
    """``(disagreeing, compared)`` samples of twist vs pose-difference speed over the first seconds of motion."""
    moving = np.abs(pv) >= SIGN_CHECK_MIN_SPEED
    if not moving.any():
        return None
    start = int(pt[moving][0])
    win = moving & (pt <= start + int(SIGN_CHECK_S * 1e9))
    tw = _interp(pt[win], tv, v, max_gap_ns)
    pw = pv[win]
    ok = np.isfinite(tw) & (np.abs(tw) >= SIGN_CHECK_MIN_TWIST)
    m = int(ok.sum())
    if m < SIGN_CHECK_MIN_SAMPLES:
        return None
    return int(np.sum(np.sign(tw[ok]) != np.sign(pw[ok]))), m


def _unwrap(yaw: F64) -> F64:
    return np.unwrap(yaw) if yaw.size else yaw


def build_track(
    series: MotionSeries,
    t_ns: I64,
    order: npt.NDArray[np.intp],
    *,
    csv: bool = False,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    reverse: bool = False,
) -> MotionTrack:
    """Build the motion track from a motion series whose times were mapped to the recording's base.

    Args:
        series: The motion topic as read (its ``warnings`` are carried into the track's).
        t_ns: Sorted times of the kept messages (see :func:`pipeline.ingest.timebase.motion_times`).
        order: Index into ``series`` of each kept message.
        csv: The series comes from an odometry CSV.
        max_gap_s: Longest gap interpolated across (between a field's finite samples).
        reverse: Negate the forward speed (the back lens of a dual fisheye, ``--lens back``).
    """
    max_gap_ns = int(max_gap_s * 1e9)
    notes = list(series.warnings)
    topic = series.topic
    vx = np.asarray(series.vx, np.float64)[order]
    x = np.asarray(series.x, np.float64)[order]
    y = np.asarray(series.y, np.float64)[order]
    yaw = np.asarray(series.yaw, np.float64)[order]
    fin_v, fin_p, fin_yaw = np.isfinite(vx), np.isfinite(x) & np.isfinite(y), np.isfinite(yaw)
    notes += _dropped(topic, "vx", max_gap_s, fin_v, vx)
    notes += _dropped(topic, "x/y", max_gap_s, fin_p, x, y)
    notes += _dropped(topic, "yaw", max_gap_s, fin_yaw, yaw)
    tv, v = t_ns[fin_v], vx[fin_v]
    tp, xp, yp = t_ns[fin_p], x[fin_p], y[fin_p]
    ty, yw = t_ns[fin_yaw], yaw[fin_yaw]

    def track(vt: I64, speed: F64, source: str) -> MotionTrack:
        return MotionTrack(tp, xp, yp, ty, yw, vt, -speed if reverse else speed, source, max_gap_ns, tuple(notes))

    if series.msgtype in CMD_VEL_TYPES:
        return track(tv, v, "cmd_vel")
    twist_source = "csv" if csv else "odometry_twist"
    pose_source = "csv" if csv else "odometry_pose"
    twist_empty = v.size == 0 or not np.any(v != 0)
    moves = tp.size >= 2 and float(np.hypot(np.ptp(xp), np.ptp(yp))) > POSE_MOVES_M
    world = is_world_frame(series.child_frame_id)
    if not moves:
        if world and not twist_empty:
            notes.append(f"the twist of {topic} is expressed in the {series.child_frame_id!r} frame "
                         "(child_frame_id), not the robot's, and the pose does not move: the speed is the twist's x "
                         "as recorded, which is the forward speed only while the robot faces along x")
        return track(tv, v, twist_source)
    has_yaw = ty.size >= 2
    heading = _interp(tp, ty, _unwrap(yw), max_gap_ns) if has_yaw else None
    pt, pv = _pose_speed(tp, xp, yp, heading, max_gap_ns)

    def from_pose() -> MotionTrack:
        if not has_yaw:
            notes.append(f"{topic} has x/y but no yaw: the heading is taken from the direction of travel, so the "
                         "robot is assumed to drive forward (speed >= 0; reversing reads as forward)")
        return track(pt, pv, pose_source)

    if twist_empty:
        return from_pose()
    if world:
        notes.append(f"the twist of {topic} is expressed in the {series.child_frame_id!r} frame (child_frame_id), "
                     f"not the robot's: forward speed from the pose differences instead ({pose_source})")
        return from_pose()
    if has_yaw:
        check = _sign_check(tv, v, pt, pv, max_gap_ns)
        if check is not None and check[0] * 2 > check[1]:
            notes.append(f"the twist of {topic} disagrees in sign with the pose differences in {check[0]} of "
                         f"{check[1]} moving samples over the first {SIGN_CHECK_S:g} s of motion (a twist in "
                         f"another frame, or an inverted sign): forward speed from the pose differences instead "
                         f"({pose_source})")
            return from_pose()
    return track(tv, v, twist_source)


def _interp(tq: I64, t: I64, values: F64, max_gap_ns: int) -> F64:
    out = np.full(tq.shape, np.nan)
    n = t.size
    if n == 0:
        return out
    idx = np.searchsorted(t, tq, side="right")
    exact_last = tq == t[-1]
    i0 = np.where(exact_last, n - 2, idx - 1)
    i1 = i0 + 1
    if n == 1:
        hit = tq == t[0]
        out[hit] = values[0]
        return out
    ok = (i0 >= 0) & (i1 < n)
    i0c, i1c = np.clip(i0, 0, n - 1), np.clip(i1, 0, n - 1)
    span = (t[i1c] - t[i0c]).astype(np.float64)
    ok &= span <= max_gap_ns
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(span > 0, (tq - t[i0c]) / np.where(span > 0, span, 1.0), 0.0)
        val = values[i0c] * (1 - w) + values[i1c] * w
    out[ok] = val[ok]
    return out


def motion_at(track: MotionTrack, t_query: npt.ArrayLike) -> FrameMotion:
    """Speed and pose at each time in ``t_query`` (ns on the recording's base)."""
    tq = np.asarray(t_query, dtype=np.int64)
    yq = _interp(tq, track.yaw_t_ns, _unwrap(track.yaw), track.max_gap_ns)
    yq = np.where(np.isfinite(yq), (yq + np.pi) % (2 * np.pi) - np.pi, np.nan)
    return FrameMotion(
        speed=_interp(tq, track.vx_t_ns, track.vx, track.max_gap_ns),
        x=_interp(tq, track.t_ns, track.x, track.max_gap_ns),
        y=_interp(tq, track.t_ns, track.y, track.max_gap_ns),
        yaw=yq,
    )
