"""The live runner's small interface: what a source gives it and what a sink gets from it.

A **source** is anything with ``name``, ``warnings`` and ``messages()``, an iterator of :class:`CameraMessage` and
:class:`MotionMessage` in the order they arrive (a log's receive order; a robot's callback order). Camera messages
stay undecoded (:class:`~pipeline.readers.base.RawFrame`), so only sampled frames are decoded; motion messages carry
the values the ingest's motion readers extract (:func:`pipeline.readers.motion.motion_record`).

A **sink** gets each :class:`LivePrediction` as it is made, the costmap whenever it is rendered (at the chosen
interval and at the end), and a :class:`LiveSummary` when the run ends. Files (:mod:`costmap.live.sinks`) are
sinks; a ROS 2 node would be a source and a sink over rclpy (README, "Live").
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from costmap.build import Costmap
from costmap.live.localisation import LocalisationMessage
from pipeline.readers.base import RawFrame


@dataclass(frozen=True)
class CameraMessage:
    """One camera message, undecoded; ``read_s`` is the time its parsing took."""

    topic: str
    msgtype: str
    frame: RawFrame
    read_s: float = 0.0


@dataclass(frozen=True)
class MotionMessage:
    """One odometry (or, when asked for, cmd_vel) message: times and values, NaN where absent."""

    topic: str
    msgtype: str
    log_time_ns: int
    header_stamp_ns: int
    vx: float
    x: float
    y: float
    yaw: float
    frame_id: str = ""
    child_frame_id: str = ""


Message = CameraMessage | MotionMessage | LocalisationMessage  # localisation: /tf map -> odom, /amcl_pose

__all__ = ["CameraMessage", "LiveSink", "LiveSource", "LiveSummary", "LocalisationMessage", "Message",
           "MotionMessage"]


class LiveSource(Protocol):
    """Where the live runner's messages come from."""

    name: str  # shown in messages and frame ids (a log's file name, a robot's name)
    warnings: list[str]  # problems read past, one line each

    def messages(self) -> Iterator[Message]:
        """Camera and motion messages in arrival order; ends when the stream does."""
        ...


@dataclass(frozen=True)
class LivePrediction:
    """One classified frame, with the time each step took (seconds)."""

    frame_id: str
    sample_index: int
    stamp_ns: int
    log_time_ns: int
    x: float
    y: float
    yaw: float  # heading of the view (robot yaw + lens offset)
    speed_mps: float
    p_go: float
    go: bool
    calibrated: bool
    read_s: float
    crop_s: float
    classify_s: float
    map_s: float
    crop: npt.NDArray[np.uint8] | None = field(default=None, repr=False, compare=False)  # the model's view

    @property
    def latency_s(self) -> float:
        return self.read_s + self.crop_s + self.classify_s + self.map_s


@dataclass(frozen=True)
class LiveSummary:
    """What a live run read, did and measured."""

    source: str
    camera_topic: str
    motion_topic: str
    camera_messages: int
    motion_messages: int
    frames: int  # classified
    go: int
    without_pose: int  # classified, but no pose at their time: not on the costmap
    undecodable: int
    ended: str  # how the stream ended
    calibration: str  # what the model's calibration did
    sampling: dict[str, Any]
    latency_ms: dict[str, float]  # p50 / p95 / max of the whole per-frame latency
    map_writes: int
    warnings: tuple[str, ...]
    pose_frame: str = "odom"  # the costmap's frame: map (the stream's /tf map -> odom or /amcl_pose) or odom
    pose_source: str = "odometry"  # tf, amcl or odometry
    poses: str = ""  # the line that says which poses (costmap.live.localisation.LiveLocalisation.describe)

    def to_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


class LiveSink(Protocol):
    """Where the live runner's results go."""

    def prediction(self, p: LivePrediction) -> None:
        """One classified frame, as soon as it is classified."""
        ...

    def costmap(self, costmap: Costmap, stamp_ns: int, final: bool) -> None:
        """The costmap so far (``final``: the run ended)."""
        ...

    def close(self, summary: LiveSummary) -> None:
        """The run ended (cleanly, or cut short by a truncated stream or an interrupt)."""
        ...
