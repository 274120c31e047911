"""The options of an ingest and what it reports: :class:`IngestParams` in, one :class:`SourceResult` per source out.

Also what is recorded with every recording about those options: the ingest :data:`ALGORITHM_VERSION`, the
parameters that only relabel (:data:`LABEL_KEYS`), the default building, and how the recorded ``params`` JSON
spells values JSON lacks (:func:`json_default`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from pipeline.errors import IngestError
from pipeline.ingest.crop import PROFILES
from pipeline.ingest.sampling import SAMPLING_VERSION
from pipeline.ingest.topics import SPEED_SOURCES
from schemas.progress import TaskID
from schemas.tables import POSE_SOURCES

Report = Callable[[str], None]


class ProgressBoard(Protocol):
    """Where one source's ingest reports its progress: a ``rich`` Progress, or a relay to the driver's display
    (:class:`pipeline.ingest.tasks.EventBoard`) when the source is ingested in another process or on a cluster."""

    def add_task(self, description: str, *, total: float | None = ..., **fields: Any) -> TaskID: ...

    def update(self, task_id: TaskID, *, total: float | None = ..., completed: float | None = ...,
               **fields: Any) -> None: ...

#: Version of the ingest's output for equal inputs and parameters: recorded in every recording's ``params``, so a
#: code change that alters what an ingest writes makes existing recordings out of date. Bump it (the thousands)
#: for any such change outside the sampler: a crop geometry (schemas/camera.py), the frame ids, the speed rules.
#: 2: THETA S geometry at GONet's (310, 321) +-275 px, video frame ids from presentation times; sampler version 2.
ALGORITHM_VERSION = 2 * 1000 + SAMPLING_VERSION

#: Parameters whose change only relabels a recording (speed, pose and Algorithm 1 on the frames it has).
#: The pose options (map-frame poses, :mod:`pipeline.ingest.poses`) count as such: no image changes with them.
LABEL_KEYS = frozenset({"v_th", "past", "future", "max_odom_gap_s", "building", "pose_source", "trajectory",
                        "max_pose_gap_s", "trajectory_digest"})
POSE_SOURCE_CHOICES = ("auto", *POSE_SOURCES)  # auto: the first the log has (trajectory, tf, amcl)


@dataclass(frozen=True)
class IngestParams:
    """Every option of an ingest that shapes its output (``workers``, ``preview`` and ``dry_run`` do not)."""

    camera_topic: str | None = None
    odom_topic: str | None = None
    fps: float = 3.0
    camera: str = "auto"
    lens: str = "front"
    lens_center: tuple[float, float] | None = None
    lens_radius: float | None = None
    rotate: int | None = None
    image_size: int = 128
    v_th: float = 0.3
    past: int = 5
    future: int = 3
    max_odom_gap_s: float = 0.5
    building: str | None = None
    workers: int = 2  # decode threads per source; 0: auto (see pipeline.ingest.jobs.plan_jobs)
    preview: bool = True
    dry_run: bool = False
    speed_source: str = "odometry"  # or cmd_vel: allowed where a log has no odometry (keyed by motion_topic)
    force: bool = False  # ingest even where hand labels cannot be re-attached (they stay in labels.sqlite)
    pose_source: str = "auto"  # map-frame poses from: auto, odometry, tf, amcl, trajectory (pipeline.ingest.poses)
    trajectory: Path | None = None  # a TUM trajectory file (--trajectory)
    max_pose_gap_s: float = 1.0  # longest time a localisation correction is held without an update

    def validate(self) -> None:
        """Raise :class:`IngestError` for an option out of range."""
        checks = [
            (self.fps > 0, "--fps", f"{self.fps:g} is not positive", "use e.g. --fps 3"),
            (self.camera in PROFILES, "--camera", f"unknown profile {self.camera!r}",
             f"use one of {', '.join(PROFILES)}"),
            (self.lens in ("front", "back"), "--lens", f"{self.lens!r} is not front or back", "pass front or back"),
            (self.image_size >= 8, "--image-size", f"{self.image_size} is too small", "use e.g. 128"),
            (self.v_th > 0, "--v-th", f"{self.v_th:g} is not positive", "use a positive speed, e.g. 0.3 m/s"),
            (self.past >= 0 and self.future >= 0, "--past/--future", "must be >= 0", "use e.g. --past 5 --future 3"),
            (self.max_odom_gap_s > 0, "--max-odom-gap", f"{self.max_odom_gap_s:g} is not positive", "use e.g. 0.5"),
            (0 <= self.workers <= 64, "--workers", f"{self.workers} is out of range", "use 1 to 64, or 0 for auto"),
            (self.speed_source in SPEED_SOURCES, "--speed-source", f"{self.speed_source!r} is not odometry or cmd_vel",
             "pass --speed-source odometry or --speed-source cmd_vel"),
            (self.rotate in (None, 0, 90, 180, 270), "--rotate", f"{self.rotate} is not 0, 90, 180 or 270",
             "pass a multiple of 90"),
            (self.pose_source in POSE_SOURCE_CHOICES, "--pose-source", f"unknown source {self.pose_source!r}",
             f"use one of {', '.join(POSE_SOURCE_CHOICES)}"),
            (self.max_pose_gap_s > 0, "--max-pose-gap", f"{self.max_pose_gap_s:g} is not positive", "use e.g. 1.0"),
            (self.lens_radius is None or self.lens_radius > 0, "--lens-radius", f"{self.lens_radius} is not positive",
             "give the image circle's radius in pixels"),
        ]
        for ok, thing, problem, hint in checks:
            if not ok:
                raise IngestError(thing, problem, hint)

    def output_key(self) -> dict[str, Any]:
        """The parameters recorded with a recording (everything but ``workers``/``preview``)."""
        d = dataclasses.asdict(self)
        for k in ("workers", "preview", "dry_run", "speed_source", "force"):
            d.pop(k)
        d["lens_center"] = list(self.lens_center) if self.lens_center else None
        return d


@dataclass(frozen=True)
class SourceResult:
    """What happened to one source."""

    path: Path
    status: str  # "ingested", "relabelled", "up to date", "failed"
    recording_id: str = ""
    building: str = ""
    frames: int = 0
    positives: int = 0
    time_base: str = ""
    speed_source: str = ""
    camera_profile: str = ""
    seconds: float = 0.0
    error: str = ""
    warnings: tuple[str, ...] = field(default=())
    camera_topic: str = ""
    motion_topic: str = ""
    pose_source: str = ""  # where the map-frame poses came from (odometry: none)
    duration_s: float = 0.0  # a dry run: the motion topic's span, as `ros2 bag info` gives a log's duration
    topics: tuple[tuple[str, str, int], ...] = field(default=())  # a dry run: (topic, type, messages) of the log

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    def topic_summary(self) -> str:
        """A dry run's duration and messages per topic with their rates, as ``ros2 bag info`` shows them."""
        if not self.topics:
            return ""
        d = self.duration_s
        rows = [f"{t} ({kind}) {n:,} messages" + (f" {n / d:.1f} Hz" if d > 0 else "") for t, kind, n in self.topics]
        return f"; duration {d:.1f} s; topics: " + ", ".join(rows)

    def summary(self) -> str:
        """One line for the terminal."""
        if not self.ok:
            return f"{self.path}: failed: {self.error}"
        if self.status.startswith("would"):
            return (f"{self.path}: {self.status}: about {self.frames} frames from {self.camera_topic}, motion "
                    f"{self.motion_topic}, time base {self.time_base}, speed {self.speed_source}, camera "
                    f"{self.camera_profile}, building {self.building}, recording {self.recording_id}"
                    + self.topic_summary())
        pct = f" ({100 * self.positives / self.frames:.0f}%)" if self.frames else ""
        return (f"{self.path}: {self.status}: {self.frames} frames, {self.positives} positive{pct}, "
                f"time base {self.time_base}, speed {self.speed_source}, camera {self.camera_profile}, "
                f"building {self.building}, recording {self.recording_id}"
                + (f", poses {self.pose_source}" + (" (no localisation: odometry frame)"
                                                     if self.pose_source == "odometry" else "")
                   if self.pose_source else ""))


def default_building(path: Path) -> str:
    """The default building of a source: its parent folder's name (a bag folder's, for a file inside one)."""
    parent = Path(path).resolve().parent
    if Path(path).is_file() and (parent / "metadata.yaml").exists():  # a .db3/.mcap inside a ROS2 bag folder
        parent = parent.parent
    return parent.name or "default"


def json_default(o: object) -> object:
    """How the recorded ``params`` JSON writes a value JSON has no type for (paths, tuples, the rest as text)."""
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, tuple):
        return list(o)
    return str(o)
