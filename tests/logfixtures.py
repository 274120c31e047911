"""Small real robot logs for tests, written with :mod:`simulator.writers`, and helpers that damage them.

``write_log`` writes a log of any format with a known truth: per camera frame its log time, header stamp and
true forward speed; per odometry message its times, twist and pose. Frames are textured (so JPEG has work to do)
around a per-frame grey level (:func:`frame_level`), so a test can tell which frame it got after decoding.

Clocks, like a real robot: camera header stamps are ``t0 + i/fps`` (+ optional jitter), camera log times are
stamp + ``camera_lag_ns``; odometry stamps run at ``odom_hz`` from ``odom_lead_s`` before the first frame to
``odom_lead_s`` after the last, with log times = stamp + ``odom_lag_ns``. Video frames cannot carry jitter:
their truth stamps are exactly ``t0 + i/fps``, which is what a reader reconstructs from the sidecar.
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from simulator.writers import CameraSample, LogWriter, OdomSample, PoseSample, TfSample, TwistSample

T0_NS = 1_700_000_000_000_000_000
SpeedProfile = Callable[[float], float] | Sequence[float] | npt.NDArray[np.float64] | None


@dataclass(frozen=True)
class FixtureTruth:
    """What a fixture log holds; arrays are per camera frame (``frame_*``) or per odometry message (``odom_*``)."""

    path: Path
    fmt: str
    camera_topic: str
    odom_topic: str
    cmd_vel_topic: str | None
    width: int
    height: int
    image: str
    fps: float
    frame_log_ns: npt.NDArray[np.int64]
    frame_stamp_ns: npt.NDArray[np.int64]
    frame_speed: npt.NDArray[np.float64]  # true forward speed at each frame's stamp
    frame_levels: npt.NDArray[np.int64]  # frame_level(i) of each written frame
    odom_log_ns: npt.NDArray[np.int64]
    odom_stamp_ns: npt.NDArray[np.int64]
    odom_vx: npt.NDArray[np.float64]
    odom_wz: npt.NDArray[np.float64]
    odom_x: npt.NDArray[np.float64]
    odom_y: npt.NDArray[np.float64]
    odom_yaw: npt.NDArray[np.float64]
    dropped: tuple[int, ...] = field(default=())  # indices on the fps grid that were not written
    # localisation (``localisation=`` of write_log): the map -> odom corrections written, at their stamps
    loc_stamp_ns: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    loc_x: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    loc_y: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    loc_yaw: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def n_frames(self) -> int:
        return int(self.frame_stamp_ns.shape[0])

    @property
    def storage_files(self) -> list[Path]:
        """The files the log consists of (a bag folder's contents, a video with its sidecar)."""
        if self.path.is_dir():
            return sorted(p for p in self.path.iterdir() if p.is_file())
        files = [self.path]
        for suffix in (".odometry.csv", ".odometry.bag", ".localisation.tum"):
            side = self.path.with_name(self.path.stem + suffix)
            if side.exists():
                files.append(side)
        return files


def frame_level(i: int) -> int:
    """The mean grey level of fixture frame ``i`` (cycles through 20 levels 10 apart)."""
    return 30 + 10 * (i % 20)


_TEXTURES: dict[tuple[int, int], npt.NDArray[np.int16]] = {}


def fixture_frame(i: int, width: int, height: int) -> npt.NDArray[np.uint8]:
    """A textured BGR frame whose mean level is :func:`frame_level` ``(i)`` (texture amplitude about 8)."""
    key = (width, height)
    if key not in _TEXTURES:
        yy, xx = np.mgrid[0:height, 0:width]
        tex = 6 * np.sin(xx / 7.0) * np.cos(yy / 5.0) + 2 * np.sin((xx + yy) / 3.0)
        _TEXTURES[key] = np.rint(tex).astype(np.int16)
    base = np.int16(frame_level(i))
    grey = np.clip(_TEXTURES[key] + base, 0, 255).astype(np.uint8)
    img = np.repeat(grey[:, :, None], 3, axis=2)
    img[..., 0] = np.clip(grey.astype(np.int16) + 4, 0, 255)  # slightly bluish, so channel order is testable
    img[..., 2] = np.clip(grey.astype(np.int16) - 4, 0, 255)
    return img


def _speed_fn(profile: SpeedProfile, odom_times_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    if profile is None:
        return 0.5 + 0.2 * np.sin(odom_times_s / 2.0)
    if callable(profile):
        return np.array([float(profile(float(t))) for t in odom_times_s], np.float64)
    arr = np.asarray(profile, np.float64)
    if arr.shape != odom_times_s.shape:
        raise ValueError(
            f"speed_profile has {arr.shape[0]} values, the log has {odom_times_s.shape[0]} odometry messages"
        )
    return arr


def write_log(
    path: Path,
    fmt: str,
    *,
    n_frames: int = 20,
    fps: float = 15.0,
    odom_hz: float = 30.0,
    speed_profile: SpeedProfile = None,
    yaw_rate_profile: Callable[[float], float] | None = None,
    width: int = 1280,
    height: int = 720,
    image: str = "jpeg",
    t0_ns: int = T0_NS,
    camera_lag_ns: int = 30_000_000,
    odom_lag_ns: int = 4_000_000,
    odom_lead_s: float = 0.5,
    jitter_s: float = 0.0,
    first_frame_offset_s: float = 0.0,
    drop: Sequence[int] = (),
    zero_stamps: bool = False,
    with_camera: bool = True,
    with_odom: bool = True,
    with_cmd_vel: bool = True,
    frame_fn: Callable[[int, int, int], npt.NDArray[np.uint8]] = fixture_frame,
    seed: int = 0,
    odom_edit: Callable[[int, OdomSample], OdomSample] | None = None,
    odom_child_frame: str = "base_link",
    localisation: Callable[[float], tuple[float, float, float]] | None = None,
    loc_hz: float = 5.0,
    loc_skip: tuple[float, float] | None = None,
    loc_topics: tuple[str, ...] = ("tf", "amcl"),
    loc_std: Callable[[float], float] | None = None,
    **writer_kwargs: object,
) -> FixtureTruth:
    """Write a small robot log of ``fmt`` at ``path`` and return its truth.

    Args:
        path: Where to write (``.bag``, bag folder, ``.mcap``, ``.mp4``/``.avi``).
        fmt: One of ``simulator.writers.LOG_FORMATS``.
        n_frames: Frames on the fps grid (before ``drop``).
        fps: Camera rate.
        odom_hz: Odometry rate.
        speed_profile: Forward speed: a callable of seconds since the first frame's stamp, or one value per
            odometry message; default ``0.5 + 0.2 sin(t/2)``.
        yaw_rate_profile: Yaw rate as a callable of seconds since the first frame (default 0).
        width: Frame width (1280 or 1920 for the THETA S profiles).
        height: Frame height.
        image: ``jpeg``, ``png``, ``raw`` or a ``sensor_msgs/Image`` encoding.
        t0_ns: Header stamp of the first frame.
        camera_lag_ns: Camera log time minus header stamp.
        odom_lag_ns: Odometry log time minus header stamp.
        odom_lead_s: Odometry starts this long before the first frame and ends this long after the last.
        jitter_s: Uniform jitter (+-) of camera stamps (not for video).
        first_frame_offset_s: Added to the first frame's stamp only (a first frame off its slot; not for video).
        drop: Indices on the fps grid that are not written (dropped frames).
        zero_stamps: Write camera header stamps as 0 (the truth still holds the true times).
        with_camera: Write camera frames.
        with_odom: Write odometry.
        with_cmd_vel: Write cmd_vel (same speed as the odometry).
        frame_fn: ``(i, width, height) -> BGR frame``.
        seed: Seed for the jitter.
        odom_edit: ``(k, sample) -> sample`` applied to odometry message ``k`` before it is written (NaN values, a
            world-frame or inverted twist); the truth keeps the true motion.
        odom_child_frame: The Odometry ``child_frame_id`` (the frame of its twist; not for video).
        localisation: The ``map -> odom`` correction ``(x, y, yaw)`` as a callable of seconds since the first
            frame: written at ``loc_hz`` over the odometry's span as ``/tf`` ``map -> odom`` (with ``odom ->
            base_link`` beside each odometry message) and ``/amcl_pose`` (the correction times the odometry),
            as ``loc_topics`` says (``tf``, ``amcl``); a video gets its TUM sidecar.
        loc_hz: Localisation rate.
        loc_skip: ``(start_s, end_s)``: no localisation update in this span (a gap).
        loc_topics: Which of ``tf`` and ``amcl`` to write.
        loc_std: The position std ``/amcl_pose``'s covariance reports, as a callable of the same seconds
            (default: the writer's 0.05 m).
        **writer_kwargs: Passed to :class:`simulator.writers.LogWriter` (``compression``, ``mcap_profile`` ...).

    Returns:
        The truth of the written log.
    """
    rng = np.random.default_rng(seed)
    grid = np.arange(n_frames)
    keep = np.array([i for i in grid if i not in set(drop)], np.int64)
    offsets = rng.uniform(-jitter_s, jitter_s, n_frames) if (jitter_s > 0 and fmt != "video") else np.zeros(n_frames)
    if fmt != "video":
        offsets[0] += first_frame_offset_s
    frame_t_s = grid / fps + offsets
    frame_stamp = t0_ns + np.rint(frame_t_s * 1e9).astype(np.int64)
    if fmt == "video":
        keep = grid.astype(np.int64)  # a video has no holes: every written frame is on the grid
    frame_stamp = frame_stamp[keep]
    frame_log = frame_stamp + camera_lag_ns

    n_odom = math.floor(((n_frames - 1) / fps + 2 * odom_lead_s) * odom_hz) + 1
    odom_t_s = -odom_lead_s + np.arange(n_odom) / odom_hz
    odom_stamp = t0_ns + np.rint(odom_t_s * 1e9).astype(np.int64)
    vx = _speed_fn(speed_profile, odom_t_s)
    wz = np.array([float(yaw_rate_profile(float(t))) for t in odom_t_s]) if yaw_rate_profile else np.zeros(n_odom)
    x, y, yaw = np.zeros(n_odom), np.zeros(n_odom), np.zeros(n_odom)
    for k in range(1, n_odom):
        dt = odom_t_s[k] - odom_t_s[k - 1]
        yaw[k] = yaw[k - 1] + wz[k - 1] * dt
        x[k] = x[k - 1] + vx[k - 1] * math.cos(yaw[k - 1]) * dt
        y[k] = y[k - 1] + vx[k - 1] * math.sin(yaw[k - 1]) * dt
    odom_log = odom_stamp + odom_lag_ns

    writer = LogWriter(Path(path), fmt, image=image, video_fps=fps, **writer_kwargs)  # type: ignore[arg-type]
    # Merge the streams in log-time order, as a recorder would.
    events: list[tuple[int, int, int]] = []  # (log_ns, kind, index)
    if with_camera:
        events += [(int(frame_log[j]), 0, j) for j in range(len(keep))]
    if with_odom:
        events += [(int(odom_log[k]), 1, k) for k in range(n_odom)]
    if with_cmd_vel:
        events += [(int(odom_stamp[k] + 1_000_000), 2, k) for k in range(0, n_odom, 2)]
    loc_t = np.zeros(0)
    if localisation is not None:
        loc_t = odom_t_s[0] + np.arange(math.floor((odom_t_s[-1] - odom_t_s[0]) * loc_hz) + 1) / loc_hz
        if loc_skip is not None:
            loc_t = loc_t[(loc_t < loc_skip[0]) | (loc_t > loc_skip[1])]
        events += [(int(t0_ns + round(t * 1e9) + 2_000_000), 3, j) for j, t in enumerate(loc_t)]
    loc = np.array([localisation(float(t)) for t in loc_t]).reshape(-1, 3) if localisation else np.zeros((0, 3))
    loc_stamp = t0_ns + np.rint(loc_t * 1e9).astype(np.int64)
    events.sort()
    with writer:
        for log_ns, kind, idx in events:
            if kind == 0:
                i = int(keep[idx])
                stamp = 0 if zero_stamps else int(frame_stamp[idx])
                writer.write_camera(CameraSample(log_ns, stamp, frame_fn(i, width, height)))
            elif kind == 1:
                sample = OdomSample(
                    log_ns,
                    int(odom_stamp[idx]),
                    float(x[idx]),
                    float(y[idx]),
                    float(yaw[idx]),
                    float(vx[idx]),
                    float(wz[idx]),
                )
                if odom_edit is not None:
                    sample = odom_edit(idx, sample)
                if odom_child_frame != "base_link":
                    _write_odometry_in(writer, sample, odom_child_frame)
                else:
                    writer.write_odom(sample)
                if localisation is not None and "tf" in loc_topics:
                    writer.write_tf(TfSample(log_ns, sample.stamp_ns, "odom", "base_link", sample.x, sample.y,
                                             sample.yaw))
            elif kind == 3:
                cx, cy, cyaw = (float(v) for v in loc[idx])
                stamp = int(loc_stamp[idx])
                if "tf" in loc_topics:
                    writer.write_tf(TfSample(log_ns, stamp, "map", "odom", cx, cy, cyaw))
                if "amcl" in loc_topics or fmt == "video":
                    ts = float(loc_t[idx])
                    ox, oy = np.interp(ts, odom_t_s, x), np.interp(ts, odom_t_s, y)
                    oyaw = float(np.interp(ts, odom_t_s, yaw))
                    c, s_ = math.cos(cyaw), math.sin(cyaw)
                    std = {"std_xy_m": float(loc_std(ts))} if loc_std is not None else {}
                    writer.write_pose(PoseSample(log_ns, stamp, cx + c * ox - s_ * oy, cy + s_ * ox + c * oy,
                                                 cyaw + oyaw, **std))
            else:
                writer.write_cmd_vel(TwistSample(log_ns, int(odom_stamp[idx]), float(vx[idx]), float(wz[idx])))

    frame_speed = np.interp(frame_stamp.astype(np.float64), odom_stamp.astype(np.float64), vx)
    return FixtureTruth(
        path=Path(path),
        fmt=fmt,
        camera_topic=writer.camera_topic,
        odom_topic=writer.odom_topic,
        cmd_vel_topic=writer.cmd_vel_topic if with_cmd_vel else None,
        width=width,
        height=height,
        image=writer.image,
        fps=fps,
        frame_log_ns=frame_log if with_camera else np.zeros(0, np.int64),
        frame_stamp_ns=frame_stamp if with_camera else np.zeros(0, np.int64),
        frame_speed=frame_speed if with_camera else np.zeros(0),
        frame_levels=np.array([frame_level(int(i)) for i in keep], np.int64) if with_camera else np.zeros(0, np.int64),
        odom_log_ns=odom_log,
        odom_stamp_ns=odom_stamp,
        odom_vx=vx,
        odom_wz=wz,
        odom_x=x,
        odom_y=y,
        odom_yaw=yaw,
        dropped=tuple(int(i) for i in drop) if fmt != "video" else (),
        loc_stamp_ns=loc_stamp, loc_x=loc[:, 0].copy(), loc_y=loc[:, 1].copy(), loc_yaw=loc[:, 2].copy(),
    )


def _write_odometry_in(writer: LogWriter, s: OdomSample, child_frame_id: str) -> None:
    """Write one Odometry with another ``child_frame_id`` (``LogWriter`` always writes ``base_link``)."""
    from dataclasses import replace

    if writer.fmt == "video":
        raise ValueError("odom_child_frame is for bags and MCAP, not a video's sidecar")
    backend = writer._backend  # a test-only frame name: re-serialise the writer's own message with it
    msgs = backend.msgs  # type: ignore[union-attr]
    odom = "nav_msgs/msg/Odometry"
    data = msgs.odometry(s)
    msg = msgs.ts.deserialize_ros1(data, odom) if msgs.ros1 else msgs.ts.deserialize_cdr(data, odom)
    payload = msgs.serialize(replace(msg, child_frame_id=child_frame_id), odom)
    backend.write(writer.odom_topic, odom, s.log_time_ns, payload)  # type: ignore[union-attr]
    writer.counts["odom"] += 1


# --- damage helpers ---------------------------------------------------------------------------------------


def storage_file(path: Path) -> Path:
    """The main data file of a log: the file itself, or the ``.db3``/``.mcap`` inside a ROS2 bag folder."""
    path = Path(path)
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix in (".db3", ".mcap", ".zstd"))
        if not found:
            raise FileNotFoundError(f"{path}: no storage file inside")
        return found[0]
    return path


def copy_log(src: Path, dst: Path) -> Path:
    """Copy a log (file or bag folder, plus a video's sidecar) to ``dst``; returns ``dst``."""
    src, dst = Path(src), Path(dst)
    if src.is_dir():
        shutil.copytree(src, dst)
        # a ROS2 bag folder names its storage file after the folder; keep the names as they are
    else:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
        for suffix in (".odometry.csv", ".odometry.bag", ".localisation.tum"):
            side = src.with_name(src.stem + suffix)
            if side.exists():
                shutil.copy2(side, dst.with_name(dst.stem + suffix))
    return dst


def truncate(path: Path, fraction: float) -> int:
    """Cut the log's storage file to ``fraction`` of its size in place; returns the new size in bytes."""
    f = storage_file(path)
    size = int(f.stat().st_size * fraction)
    with f.open("r+b") as fh:
        fh.truncate(size)
    return size


def corrupt(path: Path, offset_fraction: float, n_bytes: int = 4096, seed: int = 0) -> None:
    """Overwrite ``n_bytes`` random bytes at ``offset_fraction`` of the storage file, in place."""
    f = storage_file(path)
    size = f.stat().st_size
    off = min(int(size * offset_fraction), max(size - n_bytes, 0))
    data = np.random.default_rng(seed).integers(0, 256, min(n_bytes, size), dtype=np.uint8).tobytes()
    with f.open("r+b") as fh:
        fh.seek(off)
        fh.write(data)


def write_garbage(path: Path, n_bytes: int = 65536, seed: int = 0) -> Path:
    """Write ``n_bytes`` of random bytes at ``path`` (``n_bytes=0`` gives an empty file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(np.random.default_rng(seed).integers(0, 256, n_bytes, dtype=np.uint8).tobytes())
    return path


def unindex_rosbag1(path: Path) -> None:
    """Make a ROS1 bag look like the recorder was killed: ``index_pos=0`` in the bag header record."""
    f = Path(path)
    with f.open("r+b") as fh:
        head = fh.read(4096)
        at = head.find(b"index_pos=")
        if at < 0:
            raise ValueError(f"{f}: no index_pos field in the bag header")
        fh.seek(at + len(b"index_pos="))
        fh.write(b"\x00" * 8)
        fh.flush()
        os.fsync(fh.fileno())
