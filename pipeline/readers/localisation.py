"""Localisation as arrays: ``/tf`` transforms, ``/amcl_pose`` poses and TUM trajectory files.

A localised robot's log says where it was in the map in one of three ways, each read here into a
:class:`PoseSeries` (planar: ``x``, ``y``, ``yaw`` from the quaternion; sorted by log time):

- ``tf2_msgs/TFMessage`` on ``/tf``: the transforms of one ``parent -> child`` pair (e.g. ``map -> odom``, the
  localiser's correction, or ``odom -> base_link``), each ``TransformStamped`` its own row with its header stamp;
- ``geometry_msgs/PoseWithCovarianceStamped`` (``/amcl_pose``): the robot's pose in the map frame, and how sure
  the localiser is: ``std_xy`` is the larger standard deviation of x and y, ``sqrt(max(cov[0], cov[7]))`` (NaN
  where the covariance is all zero, as a publisher that fills none leaves it);
- a TUM trajectory file (``t x y z qx qy qz qw`` per line, ``#`` comments, space- or comma-separated; ``t`` in
  seconds on the recording's clock: ROS header time for a log, the odometry clock for a video): a SLAM back end's
  ``map -> base_link`` after the run. A bad line is an error naming the line.

Every series is small (tens of bytes per update, a few Hz): read whole, like the odometry.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from itertools import repeat
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.errors import SourceError
from pipeline.readers.base import TopicInfo
from pipeline.readers.motion import yaw_from_quaternion

TF_TYPE = "tf2_msgs/msg/TFMessage"
POSE_COV_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF_TOPICS = ("/tf",)


@dataclass(frozen=True)
class PoseSeries:
    """Planar poses (or transforms ``parent -> child``) over time, sorted by ``log_time_ns``.

    ``header_stamp_ns`` is 0 where a message had none; ``skipped`` counts rows left out (a non-finite value or a
    quaternion of zero length). ``std_xy`` (metres, a pose topic only; None otherwise) is the localiser's reported
    position standard deviation per row, NaN where it reported none.
    """

    source: str  # the topic, or the file name
    parent: str
    child: str
    log_time_ns: npt.NDArray[np.int64]
    header_stamp_ns: npt.NDArray[np.int64]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    yaw: npt.NDArray[np.float64]
    skipped: int = 0
    std_xy: npt.NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])


Row = tuple[int, int, float, float, float]


def _series(source: str, parent: str, child: str, rows: Iterable[Row | None],
            stds: Iterable[float] | None = None) -> PoseSeries:
    kept: list[tuple[Row, float]] = []
    skipped = 0
    for r, sd in zip(rows, stds if stds is not None else repeat(math.nan), strict=False):
        if r is None or not all(math.isfinite(v) for v in r[2:]):
            skipped += 1
            continue
        kept.append((r, sd))
    kept.sort(key=lambda r: r[0][0])
    a = np.array([r for r, _ in kept], dtype=np.float64).reshape(-1, 5)
    std = np.array([sd for _, sd in kept], np.float64) if stds is not None else None
    return PoseSeries(source, parent, child, np.array([r[0] for r, _ in kept], np.int64),
                      np.array([r[1] for r, _ in kept], np.int64), a[:, 2].copy(), a[:, 3].copy(), a[:, 4].copy(),
                      skipped, std)


def _stamp(header: Any) -> int:
    v = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return v if v > 0 else 0


def _yaw(q: Any) -> float:
    qx, qy, qz, qw = float(q.x), float(q.y), float(q.z), float(q.w)
    if qx == qy == qz == qw == 0.0:
        return math.nan
    return yaw_from_quaternion(qx, qy, qz, qw)


def _norm(frame: str) -> str:
    return frame.strip().lstrip("/")


def tf_topics(topics: list[TopicInfo]) -> list[TopicInfo]:
    """The ``TFMessage`` topics of a log (``/tf`` first; ``/tf_static`` never)."""
    found = [t for t in topics if t.msgtype == TF_TYPE and t.topic != "/tf_static" and t.count > 0]
    return sorted(found, key=lambda t: (t.topic not in TF_TOPICS, t.topic))


def pose_topics(topics: list[TopicInfo]) -> list[TopicInfo]:
    """The ``PoseWithCovarianceStamped`` topics of a log (``/amcl_pose`` first)."""
    found = [t for t in topics if t.msgtype == POSE_COV_TYPE and t.count > 0]
    return sorted(found, key=lambda t: (t.topic != "/amcl_pose", t.topic))


def read_transforms(reader: Any, topic: str, pairs: Iterable[tuple[str, str]]) -> dict[tuple[str, str], PoseSeries]:
    """Every transform of the given ``(parent, child)`` pairs on a tf topic, one pass over the topic."""
    wanted = {(_norm(p), _norm(c)) for p, c in pairs}
    rows: dict[tuple[str, str], list[Row | None]] = {k: [] for k in wanted}
    messages: Iterator[tuple[int, str, Any]] = reader.iter_messages(topic, (TF_TYPE,))
    for log_ns, _type, msg in messages:
        for tr in msg.transforms:
            key = (_norm(str(tr.header.frame_id)), _norm(str(tr.child_frame_id)))
            if key in rows:
                t = tr.transform.translation
                rows[key].append((log_ns, _stamp(tr.header), float(t.x), float(t.y), _yaw(tr.transform.rotation)))
    return {k: _series(f"{topic} {k[0]}->{k[1]}", k[0], k[1], v) for k, v in rows.items()}


def read_pose_topic(reader: Any, topic: str) -> PoseSeries:
    """A ``PoseWithCovarianceStamped`` topic; the parent frame is the first message's ``header.frame_id``."""
    rows: list[Row | None] = []
    stds: list[float] = []
    frame = ""
    for log_ns, _type, msg in reader.iter_messages(topic, (POSE_COV_TYPE,)):
        frame = frame or _norm(str(msg.header.frame_id))
        p = msg.pose.pose
        rows.append((log_ns, _stamp(msg.header), float(p.position.x), float(p.position.y), _yaw(p.orientation)))
        stds.append(position_std(msg.pose.covariance))
    return _series(topic, frame or "map", "base_link", rows, stds)


def position_std(covariance: Any) -> float:
    """The larger standard deviation of x and y of a 6 x 6 row-major pose covariance (NaN when it is all zero or
    not finite: no covariance reported)."""
    cov = np.asarray(covariance, np.float64).reshape(-1)
    if cov.size < 8 or not np.isfinite(cov[[0, 7]]).all() or not cov.any():
        return math.nan
    return math.sqrt(max(float(cov[0]), float(cov[7]), 0.0))


def read_tum(path: Path) -> PoseSeries:
    """A TUM trajectory file (see the module docstring); ``log_time_ns`` = ``header_stamp_ns`` = its times.

    Raises:
        SourceError: the file is missing or unreadable, or a line is not ``t x y z qx qy qz qw``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise SourceError(path, "trajectory file not found", "check the --trajectory path") from err
    except (OSError, UnicodeDecodeError) as err:
        raise SourceError(path, f"unreadable trajectory file ({err})", "pass a TUM text file") from err
    rows: list[Row | None] = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            if len(parts) != 8:
                raise ValueError(f"{len(parts)} fields")
            t, x, y, _z, qx, qy, qz, qw = (float(v) for v in parts)
            sec, _, frac = parts[0].partition(".")
            stamp = int(sec) * 1_000_000_000 + int((frac + "000000000")[:9]) if "e" not in parts[0].lower() \
                else round(t * 1e9)
        except ValueError as err:
            raise SourceError(path, f"line {number} is not `t x y z qx qy qz qw` ({err}): {line[:60]!r}",
                              "write one pose per line in TUM format, time in seconds") from err
        yaw = math.nan if qx == qy == qz == qw == 0.0 else yaw_from_quaternion(qx, qy, qz, qw)
        rows.append((stamp, stamp, x, y, yaw))
    if not rows:
        raise SourceError(path, "the trajectory file holds no pose", "write one `t x y z qx qy qz qw` per line")
    return _series(path.name, "map", "base_link", rows)
