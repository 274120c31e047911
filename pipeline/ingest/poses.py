"""Map-frame poses of a recording's frames, from the best localisation its log has.

**Which source** (``--pose-source``; ``auto`` takes the first the recording has, in this order):

1. ``trajectory``: a TUM file given with ``--trajectory FILE`` (a SLAM back end's poses after the run; for a video,
   ``<stem>.localisation.tum`` beside it is found alone): the poses someone chose to give, so they come first;
2. ``tf``: the ``map -> odom`` transform on ``/tf`` (``odom`` being the odometry's own frame), chained with
   ``odom -> base_link`` from ``/tf`` (the odometry's pose where ``/tf`` has none): the chain ``map -> base_link``
   a navigation stack looks up, so what the robot itself used;
3. ``amcl``: ``/amcl_pose`` (``geometry_msgs/PoseWithCovarianceStamped`` in the map frame);
4. ``odometry``: no localisation; the map columns stay NaN and the costmap is drawn in the odometry frame.

**How, the way tf2 sees it.** Every source becomes a series of ``map -> odom`` corrections ``C_k`` at the
update times ``t_k``: the tf transform itself, or ``P_k * odom(t_k)^-1`` for a pose ``P_k`` (AMCL's pose or a
trajectory's, with the odometry at that time). A frame at time ``t`` gets ``C(t) * odom(t)``: the odometry carries
the robot between updates. ``C(t)`` is interpolated linearly between the two updates around ``t`` (yaw along the
shorter arc), *except across a jump* (the correction moves by more than :data:`JUMP_M` or :data:`JUMP_RAD`
between two updates, as when AMCL re-localises): then ``C_k`` holds until the update that jumped, so no frame gets
a correction half way between two estimates neither of which the localiser ever gave. A frame before the first
update, or more than ``max_gap_s`` after the last update before it (a localisation gap), has no map-frame pose
(NaN): these frames are counted and said, never filled in.

**How sure.** Where the log has a ``PoseWithCovarianceStamped`` topic (``/amcl_pose``: the same localiser as
``/tf``'s ``map -> odom`` on a robot running AMCL), each frame also gets the localiser's reported position standard
deviation ``std_m`` (:func:`std_at`: the larger of the two updates around the frame, as a frame between them is no
surer than either); NaN where the log reports none (a trajectory file, a zero covariance). The costmap places
frames the localiser was unsure of by odometry from the last sure one (:mod:`costmap.poses`); ingest counts them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.errors import SourceError
from pipeline.ingest.params import POSE_SOURCE_CHOICES, IngestParams
from pipeline.ingest.speed import FrameMotion, MotionTrack, motion_at
from pipeline.ingest.timebase import TimeBase, motion_times
from pipeline.readers.base import MotionSeries, TopicInfo
from pipeline.readers.localisation import PoseSeries, pose_topics, read_pose_topic, read_transforms, read_tum, tf_topics
from schemas.planar import compose, inverse

__all__ = ["POSE_SOURCE_CHOICES", "LocalisationInput", "MapPoses", "map_poses", "read_localisation"]

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

AUTO_ORDER = ("trajectory", "tf", "amcl", "odometry")
JUMP_M = 0.10
JUMP_RAD = 0.05
DEFAULT_MAX_POSE_GAP_S = 1.0
REPORT_STD_M = 0.10  # the std ingest counts frames over (the costmap's default --max-pose-std)
TUM_SIDECAR = ".localisation.tum"
MAP_FRAME = "map"


@dataclass(frozen=True)
class LocalisationInput:
    """The chosen localisation, as read: ``series`` holds corrections (``tf``) or poses (``amcl``, ``trajectory``);
    ``base_tf`` the ``odom -> base_link`` transforms of ``/tf`` (None: use the odometry's pose)."""

    source: str
    topic: str
    series: PoseSeries
    base_tf: PoseSeries | None = None
    notes: tuple[str, ...] = ()
    uncertainty: PoseSeries | None = None  # a pose topic whose covariance says how sure the localiser was


@dataclass(frozen=True)
class MapPoses:
    """Map-frame poses at the frames (NaN where unknown) and what was counted on the way."""

    source: str
    topic: str | None
    x: F64
    y: F64
    yaw: F64
    missing: int
    jumps: int
    warnings: tuple[str, ...] = field(default=())
    std_m: F64 | None = None  # the localiser's position std at each frame (NaN: none reported); None: no source
    std_topic: str | None = None


def trajectory_file(path: Path, params: IngestParams, video: bool) -> Path | None:
    """The TUM file a recording's poses would come from: ``--trajectory``, else a video's sidecar."""
    if params.pose_source not in ("auto", "trajectory"):
        return None
    if params.trajectory is not None:
        return Path(params.trajectory)
    side = Path(path).with_name(Path(path).stem + TUM_SIDECAR)
    return side if video and side.exists() else None


def _tf(reader: Any, topics: list[TopicInfo], motion: MotionSeries) -> LocalisationInput | None:
    odom = motion.frame_id.strip().lstrip("/") or "odom"
    base = motion.child_frame_id.strip().lstrip("/") or "base_link"
    for info in tf_topics(topics):
        got = read_transforms(reader, info.topic, [(MAP_FRAME, odom), (odom, base)])
        corr, chain = got[(MAP_FRAME, odom)], got[(odom, base)]
        if len(corr) >= 1:
            note = () if len(chain) >= 2 else (f"{info.topic} has no {odom} -> {base}: the chain uses the "
                                               f"odometry's pose ({motion.topic})",)
            amcl = _amcl(reader, topics)
            return LocalisationInput("tf", f"{info.topic} {MAP_FRAME}->{odom}", corr,
                                     chain if len(chain) >= 2 else None, note,
                                     amcl.series if amcl is not None else None)
    return None


def _amcl(reader: Any, topics: list[TopicInfo]) -> LocalisationInput | None:
    for info in pose_topics(topics):
        series = read_pose_topic(reader, info.topic)
        if len(series):
            return LocalisationInput("amcl", info.topic, series, uncertainty=series)
    return None


def read_localisation(path: Path, reader: Any, topics: list[TopicInfo], motion: MotionSeries,
                      params: IngestParams, video: bool) -> LocalisationInput | None:
    """The localisation ``--pose-source`` asks for (``auto``: the first of :data:`AUTO_ORDER` the recording has);
    None for odometry.

    Raises:
        SourceError: a source asked for by name that the recording does not have.
    """
    want = params.pose_source
    if want == "odometry":
        return None
    tum = trajectory_file(path, params, video)
    if tum is not None:
        return LocalisationInput("trajectory", tum.name, read_tum(tum))
    if want == "trajectory":
        raise SourceError(path, "--pose-source trajectory without a trajectory file",
                          "pass --trajectory FILE (TUM: t x y z qx qy qz qw)")
    readable = hasattr(reader, "iter_messages")
    if want in ("auto", "tf") and readable:
        found = _tf(reader, topics, motion)
        if found is not None:
            return found
    if want in ("auto", "amcl") and readable:
        found = _amcl(reader, topics)
        if found is not None:
            return found
    if want == "tf":
        raise SourceError(path, f"no {MAP_FRAME} -> odom transform on a tf topic",
                          "record /tf from the localiser, or pick --pose-source amcl|trajectory|odometry")
    if want == "amcl":
        raise SourceError(path, "no geometry_msgs/PoseWithCovarianceStamped topic (e.g. /amcl_pose)",
                          "record /amcl_pose, or pick --pose-source tf|trajectory|odometry")
    return None



def _wrap(a: F64) -> F64:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi, np.float64)


def _times(series: PoseSeries, base: TimeBase, exact: bool) -> tuple[I64, npt.NDArray[np.intp]]:
    """The series' times on the recording's clock (sorted, one per time) and their index into the series."""
    if exact:  # a trajectory file's times are on the recording's clock already
        t = series.header_stamp_ns
        order = np.argsort(t, kind="stable")
        keep = np.ones(order.size, bool)
        keep[:-1] = np.diff(t[order]) != 0
        return t[order][keep], order[keep]
    clock = motion_times(series.log_time_ns, series.header_stamp_ns, base)
    return clock.t_ns, clock.order


def _base_at(loc: LocalisationInput, base: TimeBase, fm: FrameMotion, stamps: I64,
             max_gap_ns: int) -> tuple[F64, F64, F64]:
    """``odom -> base_link`` at the frames: from /tf when it has it, else the odometry's pose."""
    if loc.base_tf is None:
        return fm.x, fm.y, fm.yaw
    t, idx = _times(loc.base_tf, base, exact=False)
    s = loc.base_tf
    return _interp_pose(t, s.x[idx], s.y[idx], s.yaw[idx], stamps, max_gap_ns)


def _interp_pose(t: I64, x: F64, y: F64, yaw: F64, tq: I64, max_gap_ns: int) -> tuple[F64, F64, F64]:
    """Linear interpolation of a pose track (NaN outside it or across a gap over ``max_gap_ns``)."""
    k = np.searchsorted(t, tq, side="right") - 1
    ok = (k >= 0) & (k < t.size - 1)
    k0 = np.clip(k, 0, max(t.size - 2, 0))
    k1 = np.clip(k0 + 1, 0, t.size - 1)
    exact = (k >= 0) & (k < t.size) & (t[np.clip(k, 0, t.size - 1)] == tq)
    dt = (t[k1] - t[k0]).astype(np.float64)
    ok &= (t[k1] - t[k0]) <= max_gap_ns
    f = np.where(dt > 0, (tq - t[k0]) / np.where(dt > 0, dt, 1.0), 0.0)
    dyaw = _wrap(yaw[k1] - yaw[k0])
    out = [np.where(ok, a[k0] + f * d, np.nan) for a, d in ((x, x[k1] - x[k0]), (y, y[k1] - y[k0]), (yaw, dyaw))]
    last = np.clip(k, 0, t.size - 1)
    for arr, src in zip(out, (x, y, yaw), strict=True):
        arr[exact] = src[last[exact]]
    return out[0], out[1], out[2]


def corrections(loc: LocalisationInput, track: MotionTrack, base: TimeBase) -> tuple[I64, F64, F64, F64, int]:
    """The ``map -> odom`` corrections ``(t, x, y, yaw)`` on the recording's clock, and the updates left out
    (a pose at a time without odometry)."""
    s = loc.series
    t, idx = _times(s, base, exact=loc.source == "trajectory")
    x, y, yaw = s.x[idx], s.y[idx], s.yaw[idx]
    if loc.source == "tf":
        return t, x, y, yaw, 0
    om = motion_at(track, t)
    cx, cy, cyaw = compose(x, y, yaw, *inverse(om.x, om.y, om.yaw))
    ok = np.isfinite(cx) & np.isfinite(cy) & np.isfinite(cyaw)
    return t[ok], cx[ok], cy[ok], _wrap(cyaw[ok]), int((~ok).sum())


def _moved(dx: F64, dy: F64, ya: F64, yb: F64, lx: F64 | None, ly: F64 | None) -> F64:
    """How far a pose at odometry position ``(lx, ly)`` moves when the correction changes by ``(dx, dy)`` and its
    yaw from ``ya`` to ``yb``: the jump a frame would see (a small turn of the correction moves a pose far from the
    odometry origin a lot)."""
    if lx is None or ly is None:
        return np.asarray(np.hypot(dx, dy), np.float64)
    mx = dx + (np.cos(yb) - np.cos(ya)) * lx - (np.sin(yb) - np.sin(ya)) * ly
    my = dy + (np.sin(yb) - np.sin(ya)) * lx + (np.cos(yb) - np.cos(ya)) * ly
    return np.asarray(np.hypot(mx, my), np.float64)


def correction_at(t: I64, x: F64, y: F64, yaw: F64, tq: I64, max_gap_ns: int, *, frame_xy: tuple[F64, F64] | None
                  = None, update_xy: tuple[F64, F64] | None = None) -> tuple[F64, F64, F64, I64, int]:
    """``C(tq)`` as the module docstring says; returns ``(x, y, yaw, why, jumps)`` with ``why`` per frame: 0 has a
    correction, 1 before the first update, 2 in a gap or after the last update.

    A jump is measured where it acts: ``frame_xy`` (the frames' odometry positions) for the frames, ``update_xy``
    (the odometry at each update) for the count of jumps; without them, at the odometry origin.
    """
    n = t.size
    k = np.searchsorted(t, tq, side="right") - 1
    kk = np.clip(k, 0, n - 1)
    k1 = np.clip(kk + 1, 0, n - 1)
    dx, dy, dyaw = x[k1] - x[kk], y[k1] - y[kk], _wrap(yaw[k1] - yaw[kk])
    fx, fy = frame_xy if frame_xy is not None else (None, None)
    jumped = (_moved(dx, dy, yaw[kk], yaw[k1], fx, fy) > JUMP_M) | (np.abs(dyaw) > JUMP_RAD)
    ux, uy = (update_xy[0][1:], update_xy[1][1:]) if update_xy is not None else (None, None)
    moved = _moved(np.diff(x), np.diff(y), yaw[:-1], yaw[1:], ux, uy)
    jump_pair = (moved > JUMP_M) | (np.abs(_wrap(np.diff(yaw))) > JUMP_RAD)
    span = (t[k1] - t[kk]).astype(np.float64)
    inner = (k >= 0) & (k < n - 1) & (span <= max_gap_ns)
    f = np.where(inner & ~jumped & (span > 0), (tq - t[kk]) / np.where(span > 0, span, 1.0), 0.0)
    why = np.zeros(tq.size, np.int64)
    why[k < 0] = 1
    held = (k >= 0) & ~inner  # after the last update, or inside a long gap: hold up to max_gap
    why[held & ((tq - t[kk]) > max_gap_ns)] = 2
    cx, cy, cyaw = x[kk] + f * dx, y[kk] + f * dy, yaw[kk] + f * dyaw
    bad = why > 0
    cx[bad], cy[bad], cyaw[bad] = np.nan, np.nan, np.nan
    return cx, cy, cyaw, why, int(np.nansum(jump_pair))


def map_poses(loc: LocalisationInput | None, track: MotionTrack, base: TimeBase, stamps: I64, fm: FrameMotion,
              max_gap_s: float) -> MapPoses:
    """Map-frame poses of frames at ``stamps`` (ns, recording clock) whose odometry poses are ``fm``."""
    n = stamps.size
    nan = np.full(n, np.nan)
    if loc is None:
        return MapPoses("odometry", None, nan, nan.copy(), nan.copy(), n, 0)
    max_gap_ns = round(max_gap_s * 1e9)
    t, cx, cy, cyaw, dropped = corrections(loc, track, base)
    notes = list(loc.notes)
    if loc.series.skipped:
        notes.append(f"{loc.series.skipped} localisation updates of {loc.topic} had non-finite values; left out")
    if dropped:
        notes.append(f"{dropped} localisation poses of {loc.topic} fell where the odometry has no pose; left out")
    if t.size == 0:
        notes.append(f"{loc.topic} has no usable update: no frame has a map-frame pose")
        return MapPoses(loc.source, loc.topic, nan, nan.copy(), nan.copy(), n, 0, tuple(notes))
    ox, oy, oyaw = _base_at(loc, base, fm, stamps, max_gap_ns)
    at_updates = motion_at(track, t)
    c = correction_at(t, cx, cy, cyaw, stamps, max_gap_ns, frame_xy=(ox, oy), update_xy=(at_updates.x, at_updates.y))
    px, py, pyaw = compose(c[0], c[1], c[2], ox, oy, oyaw)
    pyaw = _wrap(pyaw)
    known = np.isfinite(px) & np.isfinite(py) & np.isfinite(pyaw)
    missing = int((~known).sum())
    if missing:
        before, gap = int((c[3] == 1).sum()), int((c[3] == 2).sum())
        rest = missing - before - gap
        notes.append(f"{missing} of {n} frames have no map-frame pose from {loc.topic} ({before} before its first "
                     f"update, {gap} in a gap of over {max_gap_s:g} s or after its last, {rest} without odometry "
                     "at their time); they keep their odometry pose and are left out of map-frame costmaps")
    std, std_topic = _frame_std(loc, base, stamps, max_gap_ns, known, notes)
    return MapPoses(loc.source, loc.topic, np.where(known, px, np.nan), np.where(known, py, np.nan),
                    np.where(known, pyaw, np.nan), missing, c[4], tuple(notes), std, std_topic)


def std_at(t: I64, std: F64, tq: I64, max_gap_ns: int) -> F64:
    """The localiser's std at times ``tq``: the larger of the two updates around each (that update's own at an
    update's time; the last one's after the last update, up to ``max_gap_ns``); NaN before the first update, in a
    longer gap, or where none was reported."""
    n = t.size
    out = np.full(tq.size, np.nan)
    if n == 0:
        return out
    k = np.searchsorted(t, tq, side="right") - 1
    kk = np.clip(k, 0, n - 1)
    k1 = np.clip(kk + 1, 0, n - 1)
    inner = (k >= 0) & (k < n - 1) & ((t[k1] - t[kk]) <= max_gap_ns)
    last = (k == n - 1) & ((tq - t[kk]) <= max_gap_ns)
    exact = (k >= 0) & (t[kk] == tq)  # a frame at an update has that update's std
    out[inner] = np.fmax(std[kk[inner]], std[k1[inner]])
    out[last | exact] = std[kk[last | exact]]
    return out


def _frame_std(loc: LocalisationInput, base: TimeBase, stamps: I64, max_gap_ns: int, known: npt.NDArray[np.bool_],
               notes: list[str]) -> tuple[F64 | None, str | None]:
    """The std at each frame with a map pose, from ``loc.uncertainty``'s covariance; counts what it found."""
    u = loc.uncertainty
    if u is None or u.std_xy is None:
        return None, None
    t, idx = _times(u, base, exact=False)
    std = std_at(t, u.std_xy[idx], stamps, max_gap_ns)
    std[~known] = np.nan
    unsure = int((std > REPORT_STD_M).sum())
    unknown = int((known & ~np.isfinite(std)).sum())
    if unsure:
        notes.append(f"{unsure} of {stamps.size} frames were localised with a position std over {REPORT_STD_M:g} m "
                     f"({u.source} covariance): map-frame costmaps place them by odometry from the last sure pose "
                     "(gonogo-map costmap --max-pose-std)")
    if unknown:
        notes.append(f"{unknown} of {stamps.size} frames with a map pose have no std from {u.source} (no covariance "
                     "reported near their time): the costmap cannot tell how sure their pose is")
    return std, u.source


def describe(poses: MapPoses) -> str:
    """One line: which poses the frames got."""
    if poses.source == "odometry":
        return "poses: odometry only (no localisation in the log): costmaps are drawn in the odometry frame"
    return (f"poses: {poses.source} ({poses.topic}), {poses.jumps} jumps of the correction, "
            f"{poses.missing} frames without a map pose")

