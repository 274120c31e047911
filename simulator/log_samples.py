"""The records a :class:`simulator.writers.LogWriter` writes, the formats and message types it knows, and the
conversion of a BGR frame to the pixel bytes of a ``sensor_msgs/Image`` encoding."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from schemas.errors import GoNoGoError

LOG_FORMATS = ("rosbag1", "rosbag2-sqlite3", "rosbag2-mcap", "mcap", "video")

#: ``sensor_msgs/Image`` encodings the writer can produce from a BGR frame (``raw`` means ``bgr8``).
RAW_ENCODINGS = (
    "bgr8",
    "rgb8",
    "bgra8",
    "rgba8",
    "mono8",
    "mono16",
    "yuv422",
    "yuv422_yuy2",
    "bayer_rggb8",
    "bayer_bggr8",
    "bayer_gbrg8",
    "bayer_grbg8",
)
COMPRESSED_FORMATS = ("jpeg", "png")
VIDEO_SUFFIXES = {".mp4": "mp4v", ".avi": "MJPG"}

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TWIST_TYPE = "geometry_msgs/msg/Twist"
TF_TYPE = "tf2_msgs/msg/TFMessage"
POSE_COV_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TUM_SUFFIX = ".localisation.tum"
TF_DEFINITION = "geometry_msgs/TransformStamped[] transforms"  # tf2_msgs/TFMessage (ROS1 md5 94810edd...)

DEFAULT_CSV_HEADER = ("time", "vx", "wz", "x", "y", "yaw")


class WriterError(GoNoGoError):
    """A log cannot be written (existing path, bad option, bad frame)."""


@dataclass(frozen=True)
class CameraSample:
    """One camera frame: ``image_bgr`` is HxWx3 uint8 (BGR, as OpenCV)."""

    log_time_ns: int
    stamp_ns: int
    image_bgr: npt.NDArray[np.uint8]


@dataclass(frozen=True)
class OdomSample:
    """One odometry message: pose (x, y, yaw) in the odometry frame and body twist (vx, wz)."""

    log_time_ns: int
    stamp_ns: int
    x: float
    y: float
    yaw: float
    vx: float
    wz: float


@dataclass(frozen=True)
class TwistSample:
    """One cmd_vel message (``geometry_msgs/Twist``: no header, ``stamp_ns`` is not written)."""

    log_time_ns: int
    stamp_ns: int
    vx: float
    wz: float


@dataclass(frozen=True)
class TfSample:
    """One transform ``parent -> child`` (a ``tf2_msgs/TFMessage`` with one ``TransformStamped``)."""

    log_time_ns: int
    stamp_ns: int
    parent: str
    child: str
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class PoseSample:
    """One localisation pose (``geometry_msgs/PoseWithCovarianceStamped``): pose in ``frame``, std devs."""

    log_time_ns: int
    stamp_ns: int
    x: float
    y: float
    yaw: float
    frame: str = "map"
    std_xy_m: float = 0.05
    std_yaw_rad: float = 0.02


def bgr_to_encoding(image_bgr: npt.NDArray[np.uint8], encoding: str) -> tuple[bytes, int]:
    """Convert a BGR frame to the pixel bytes of a ``sensor_msgs/Image`` encoding.

    Args:
        image_bgr: HxWx3 uint8 BGR image (W even for the yuv422 encodings, H and W even for bayer).
        encoding: One of :data:`RAW_ENCODINGS`.

    Returns:
        ``(data, step)``: the row-major pixel bytes and the row length in bytes.

    Raises:
        WriterError: Unknown encoding or a shape the encoding cannot hold.
    """
    img = np.ascontiguousarray(image_bgr, dtype=np.uint8)
    h, w = img.shape[:2]
    if encoding == "bgr8":
        out: npt.NDArray[Any] = img
    elif encoding == "rgb8":
        out = img[..., ::-1]
    elif encoding == "bgra8":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
    elif encoding == "rgba8":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2RGBA)
    elif encoding == "mono8":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif encoding == "mono16":
        out = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype("<u2") * 257
    elif encoding in ("yuv422", "yuv422_yuy2"):
        if w % 2:
            raise WriterError(encoding, f"width {w} is odd", "use an even width for yuv422")
        # BT.601 limited range (Y 16..235), as cameras send it and OpenCV's YUV2RGB_UYVY/YUY2 decode it
        b, g, r = (img[..., k].astype(np.float32) for k in range(3))
        yuv = np.stack(
            [
                16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255,
                128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255,
                128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255,
            ],
            axis=-1,
        )
        y = yuv[..., 0]
        u = (yuv[:, 0::2, 1] + yuv[:, 1::2, 1]) / 2
        v = (yuv[:, 0::2, 2] + yuv[:, 1::2, 2]) / 2
        packed = np.empty((h, w // 2, 4), np.float32)
        if encoding == "yuv422":  # UYVY
            packed[..., 0], packed[..., 1], packed[..., 2], packed[..., 3] = u, y[:, 0::2], v, y[:, 1::2]
        else:  # YUYV
            packed[..., 0], packed[..., 1], packed[..., 2], packed[..., 3] = y[:, 0::2], u, y[:, 1::2], v
        out = np.clip(np.rint(packed), 0, 255).astype(np.uint8).reshape(h, w * 2)
    elif encoding.startswith("bayer_") and encoding in RAW_ENCODINGS:
        if w % 2 or h % 2:
            raise WriterError(encoding, f"size {w}x{h} is odd", "use an even width and height for bayer")
        pattern = encoding[len("bayer_") :]  # e.g. "rggb": top-left, top-right, bottom-left, bottom-right
        channel = {"b": 0, "g": 1, "r": 2}
        out = np.empty((h, w), np.uint8)
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            out[dy::2, dx::2] = img[dy::2, dx::2, channel[pattern[k]]]
    else:
        raise WriterError(encoding, "unknown image encoding", f"use one of {', '.join(RAW_ENCODINGS)}")
    out = np.ascontiguousarray(out)
    return out.tobytes(), int(out.strides[0])
