"""The ingest engine: one source log -> one recording of a dataset.

Per source: choose the topics by type, decide the time base, stream the camera messages through the grid
sampler (only the chosen frame of each slot is decoded, on ``workers`` threads fed through a bounded queue, with
libjpeg's reduced-size decoding where the crop allows), crop/mask/rotate/resize, write one PNG per sampled frame,
interpolate speed and pose at the frame times, run Algorithm 1, then write the frames part (atomically) and the
recording's row in ``recordings.parquet`` (atomically, under the dataset's lock file).

Idempotent and resumable: a source whose recording id and parameters match its row in ``recordings.parquet``
(and whose part and images are present) is *up to date* and nothing is rewritten. Changed parameters, or a
changed file at the same path (a new recording id), replace that recording: images first, the frames part
next, ``recordings.parquet`` last; files of an older recording id at that path are removed only after the new
part is in place. Frame ids depend only on (recording id, stamp, lens), so hand labels survive.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
from rich.progress import Progress

from clikit import make_progress
from pipeline import __version__
from pipeline.dataset import dataset_lock, open_dataset
from pipeline.errors import IngestError, SourceError
from pipeline.images import encode_png
from pipeline.ingest.algorithm1 import POSITIVE, UNLABELED, auto_labels, gap_broken
from pipeline.ingest.crop import PROFILES, CropSpec, resolve_crop
from pipeline.ingest.reattach import apply_reattach, plan_reattach
from pipeline.ingest.sampling import (
    NATIVE_BELOW,
    REORDER_FRAMES,
    SAMPLING_VERSION,
    RateSampler,
    Sampled,
    SamplingReport,
    estimate_period,
)
from pipeline.ingest.speed import build_track, motion_at
from pipeline.ingest.timebase import PREFIX_FRAMES, CameraClock, TimeBase, decide_time_base, motion_times
from pipeline.ingest.topics import SPEED_SOURCES, TopicChoice, choose_topics
from pipeline.labels import LabelStore
from pipeline.manifest import read_recordings, write_frames_part, write_recordings
from pipeline.readers.base import CSV_ODOMETRY_TYPE, MotionSeries, RawFrame
from pipeline.readers.decode import decode_frame
from pipeline.readers.errors import CorruptImageError
from pipeline.readers.identity import content_digest, recording_identity
from pipeline.readers.motion import parse_columns
from pipeline.readers.sources import discover_sources, open_source
from schemas.errors import GoNoGoError
from schemas.io import read_parquet, temp_path
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES, RECORDINGS

Report = Callable[[str], None]

#: Version of the ingest's output for equal inputs and parameters: recorded in every recording's ``params``, so a
#: code change that alters what an ingest writes (e.g. the sampling) makes existing recordings out of date.
ALGORITHM_VERSION = 2 * 1000 + SAMPLING_VERSION

#: Parameters whose change only relabels a recording (speed, pose and Algorithm 1 on the frames it has).
LABEL_KEYS = frozenset({"v_th", "past", "future", "max_odom_gap_s", "building"})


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
    workers: int = 2
    preview: bool = True
    dry_run: bool = False
    speed_source: str = "odometry"  # or cmd_vel: allowed where a log has no odometry (keyed by motion_topic)
    force: bool = False  # ingest even where hand labels cannot be re-attached (they stay in labels.sqlite)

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
            (1 <= self.workers <= 64, "--workers", f"{self.workers} is out of range", "use 1 to 64"),
            (self.speed_source in SPEED_SOURCES, "--speed-source", f"{self.speed_source!r} is not odometry or cmd_vel",
             "pass --speed-source odometry or --speed-source cmd_vel"),
            (self.rotate in (None, 0, 90, 180, 270), "--rotate", f"{self.rotate} is not 0, 90, 180 or 270",
             "pass a multiple of 90"),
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

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    def summary(self) -> str:
        """One line for the terminal."""
        if not self.ok:
            return f"{self.path}: failed: {self.error}"
        if self.status.startswith("would"):
            return (f"{self.path}: {self.status}: about {self.frames} frames from {self.camera_topic}, motion "
                    f"{self.motion_topic}, time base {self.time_base}, speed {self.speed_source}, camera "
                    f"{self.camera_profile}, building {self.building}, recording {self.recording_id}")
        pct = f" ({100 * self.positives / self.frames:.0f}%)" if self.frames else ""
        return (f"{self.path}: {self.status}: {self.frames} frames, {self.positives} positive{pct}, "
                f"time base {self.time_base}, speed {self.speed_source}, camera {self.camera_profile}, "
                f"building {self.building}, recording {self.recording_id}")


@dataclass
class _Sample:
    slot: int
    stamp_ns: int
    log_time_ns: int
    index: int
    relpath: str
    id_ns: int  # the stamp in the frame id: stamp_ns, or a video frame's own presentation time
    ok: bool = True


def default_building(path: Path) -> str:
    """The default building of a source: its parent folder's name (a bag folder's, for a file inside one)."""
    parent = Path(path).resolve().parent
    if Path(path).is_file() and (parent / "metadata.yaml").exists():  # a .db3/.mcap inside a ROS2 bag folder
        parent = parent.parent
    return parent.name or "default"


def _spec_key(spec: object) -> dict[str, Any]:
    if dataclasses.is_dataclass(spec) and not isinstance(spec, type):
        raw = dataclasses.asdict(spec)
    else:
        raw = dict(getattr(spec, "__dict__", {}))
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k == "path":
            continue
        out[k] = str(v) if isinstance(v, Path) else v
    return out


def _json_default(o: object) -> object:
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def write_image(path: Path, rgb: npt.NDArray[np.uint8]) -> None:
    """Write a frame PNG atomically (hidden temp file + rename) without an fsync per image.

    A killed ingest never leaves half a PNG under its final name; durability against power loss comes from the
    frames part, which is fsynced after its images and is the only thing that makes them count (an image lost
    with the page cache is reported by ``load_frame_image`` and restored by re-running ingest). One fsync per
    128 px PNG would double the cost of an ingest on an ordinary disk.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(encode_png(rgb))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _decode_crop_write(raw: RawFrame, crop: CropSpec, reduce: int, path: Path) -> bool:
    """Decode, crop and write one frame; False if the frame cannot be decoded (counted, not fatal)."""
    try:
        img = decode_frame(raw, reduce)
    except CorruptImageError:
        return False
    if img is None or img.ndim != 3 or abs(img.shape[1] * reduce - crop.width) >= reduce:
        return False
    try:
        write_image(path, crop.apply(img))
    except OSError as err:
        raise IngestError(path.parent, f"cannot write a frame image ({err.strerror or err})",
                          "check the dataset folder's free space and permissions") from err
    return True


class _RecordingIngest:
    """One source's ingest (internal; see :func:`ingest_source`)."""

    def __init__(self, spec: Any, layout: DatasetLayout, params: IngestParams, progress: Progress,
                 warn: Report) -> None:
        self.spec = spec
        self.path = Path(spec.path)
        self.layout = layout
        self.params = params
        self.progress = progress
        self.warn_cb = warn
        self.warnings: list[str] = []

    def warn(self, message: str) -> None:
        text = f"{self.path}: {message}"
        self.warnings.append(text)
        self.warn_cb(text)

    # -- the camera stream ------------------------------------------------------------------------------

    def _stream(self, reader: Any, choice: TopicChoice, rid: str, video: bool) -> tuple[
            list[_Sample], CameraClock, CropSpec | None, int, int, int, SamplingReport]:
        p = self.params
        task = self.progress.add_task(f"{self.path.parent.name}/{self.path.name}", total=choice.camera.count or None,
                                      info="")
        sampler: RateSampler[RawFrame] = RateSampler(p.fps)
        samples: list[_Sample] = []
        inflight: deque[tuple[_Sample, Future[bool]]] = deque()
        crop: CropSpec | None = None
        clock: CameraClock | None = None
        prefix: list[RawFrame] = []
        n_msgs = 0
        first_stamp = last_stamp = 0
        max_inflight = 2 * p.workers

        def drain(limit: int) -> None:
            while len(inflight) > limit:
                s, fut = inflight.popleft()
                s.ok = fut.result()

        def submit(pool: ThreadPoolExecutor, chosen: Sampled[RawFrame]) -> None:
            nonlocal crop
            raw = chosen.item
            id_ns = raw.pts_ns if raw.pts_ns is not None else chosen.stamp_ns
            rel = self.layout.image_relpath(rid, id_ns, "plain" if crop is None else crop.lens)
            s = _Sample(chosen.slot, chosen.stamp_ns, raw.log_time_ns, raw.index, rel, id_ns)
            samples.append(s)
            if crop is None:
                try:
                    full = decode_frame(raw, 1)
                except CorruptImageError:
                    s.ok = False
                    return
                crop = resolve_crop(
                    p.camera, int(full.shape[1]), int(full.shape[0]), lens=p.lens, out_size=p.image_size,
                    lens_center=p.lens_center, lens_radius=p.lens_radius, rotate=p.rotate, first_frame=full,
                )
            s.relpath = self.layout.image_relpath(rid, id_ns, crop.lens, crop.key)
            reduce = crop.reduce_for(raw.encoding)
            inflight.append((s, pool.submit(_decode_crop_write, raw, crop, reduce, self.layout.resolve(s.relpath))))
            drain(max_inflight)

        def feed(pool: ThreadPoolExecutor, raw: RawFrame) -> None:
            nonlocal first_stamp, last_stamp
            assert clock is not None
            stamp = clock.stamp(raw.log_time_ns, raw.header_stamp_ns)
            if sampler.frames == 0:
                first_stamp = stamp
            first_stamp = min(first_stamp, stamp)
            last_stamp = max(last_stamp, stamp)
            for chosen in sampler.push(stamp, raw):
                submit(pool, chosen)

        with ThreadPoolExecutor(max_workers=p.workers, thread_name_prefix="gonogo-decode") as pool:
            try:
                for raw in reader.iter_camera(choice.camera.topic):
                    n_msgs += 1
                    if clock is None:
                        prefix.append(raw)
                        if len(prefix) >= PREFIX_FRAMES:
                            clock = self._clock(prefix, video)
                            for f in prefix:
                                feed(pool, f)
                            prefix = []
                    else:
                        feed(pool, raw)
                    if n_msgs % 8 == 0:
                        self.progress.update(task, completed=n_msgs, info=f"{len(samples)} frames")
                if clock is None:
                    if not prefix:
                        raise SourceError(self.path, f"camera topic {choice.camera.topic} has no messages",
                                          "record a camera topic or choose another with --camera-topic")
                    clock = self._clock(prefix, video)
                    for f in prefix:
                        feed(pool, f)
                for last in sampler.finish():
                    submit(pool, last)
                drain(0)
            finally:
                for _, fut in inflight:
                    fut.cancel()
        self.progress.update(task, completed=n_msgs, total=n_msgs, info=f"{len(samples)} frames")
        report = sampler.report()
        if report.late:
            self.warn(f"{report.late} camera messages arrived more than {REORDER_FRAMES} frames out of order on the "
                      f"{clock.base.kind} clock and were skipped")
        if report.duplicates:
            self.warn(f"{report.duplicates} camera messages fell on the instant of another (the camera runs at "
                      f"{report.camera_hz:.2f} Hz); the one nearer the instant was kept")
        return samples, clock, crop, n_msgs, first_stamp, last_stamp, report

    def _note_sampling(self, r: SamplingReport, n_slots: int, n_samples: int) -> None:
        """Say how the camera was sampled when it is not plain (a slow camera, dropped frames)."""
        p = self.params
        window_s = (p.past + p.future + 1) / r.sample_hz if r.sample_hz > 0 else float("nan")
        if r.mode == "native" and r.camera_hz < p.fps * 0.99:
            self.warn(f"the camera runs at {r.camera_hz:.2f} Hz, below --fps {p.fps:g}: every camera frame is a "
                      f"sample ({r.sample_hz:.2f} Hz), so Algorithm 1's window of {p.past + p.future + 1} samples "
                      f"lasts {window_s:.1f} s")
        gaps = n_slots - n_samples
        if n_slots >= 10 and gaps > 0.02 * n_slots:
            self.warn(f"{gaps} of {n_slots} samples have no camera frame ({r.missing_camera_frames} camera frames "
                      f"missing at {r.camera_hz:.2f} Hz): sampling gaps, never inside a positive window")

    @staticmethod
    def _clock(prefix: Sequence[RawFrame], video: bool) -> CameraClock:
        base = decide_time_base([f.log_time_ns for f in prefix], [f.header_stamp_ns or 0 for f in prefix],
                                video=video)
        return CameraClock(base)

    # -- the whole recording ----------------------------------------------------------------------------

    def run(self) -> SourceResult:
        started = time.monotonic()
        p = self.params
        identity = recording_identity(self.spec)
        rid = identity.recording_id
        building = p.building or default_building(self.path)
        with open_source(self.spec) as reader:
            choice = choose_topics(self.path, reader.topics(), p.camera_topic, p.odom_topic, p.speed_source)
            key = {**p.output_key(), "building": building, "camera_topic": choice.camera.topic,
                   "motion_topic": choice.motion.topic, "source": _spec_key(self.spec),
                   "algorithm": ALGORITHM_VERSION}
            if getattr(self.spec, "odometry", None) is not None:  # a video's id hashes the video alone
                key["odometry_digest"] = content_digest(Path(self.spec.odometry))
            params_json = json.dumps(key, sort_keys=True, default=_json_default)
            self._check_one_building(rid, building)
            current = self._up_to_date(rid, params_json)
            if current is not None:
                return current
            video = reader.format == "video"
            motion = reader.read_motion(choice.motion.topic)
            if len(motion) < 2:
                raise SourceError(self.path, f"motion topic {choice.motion.topic} has {len(motion)} messages",
                                  "record odometry (at least two messages) or choose another with --odom-topic")
            self._note_upgrade(rid)
            relabel_row = self._relabel_candidate(rid, key, video)
            if p.dry_run:
                return self._plan(reader, choice, rid, building, motion, relabel_row is not None, video)
            if relabel_row is not None:
                return self._relabel(rid, relabel_row, motion, choice, building, params_json, video, started)
            samples, clock, crop, n_msgs, t_first, t_last, sampling = self._stream(reader, choice, rid, video)
            for w in getattr(reader, "warnings", []):
                self.warn(str(w).removeprefix(f"{self.path}: "))
        if crop is None:
            raise SourceError(self.path, "no camera frame could be decoded",
                              "check the camera topic's encoding or choose another with --camera-topic")
        bad = [s for s in samples if not s.ok]
        if bad:
            self.warn(f"{len(bad)} of {len(samples)} sampled camera frames could not be decoded and were skipped "
                      "(they count as sampling gaps)")
        if clock.repaired:
            self.warn(f"{clock.repaired} camera header stamps were zero or jumped; those frames use log time "
                      "minus the header offset")
        n_slots = samples[-1].slot + 1 if samples else 0
        self._note_sampling(sampling, n_slots, len(samples))
        good = [s for s in samples if s.ok]
        offset_s = clock.header_log_offset_s()
        base = clock.base
        if base.kind == "header" and np.isfinite(offset_s):
            base = TimeBase("header", round(offset_s * 1e9))
        table, positives, source = self._frames_table(rid, building, good, n_slots, motion, base, crop.lens)
        if good and not np.isfinite(table.column("speed_mps").to_numpy()[0::2]).any():
            self.warn(f"no sampled frame lies within the motion's time span ({choice.motion.topic}); every frame "
                      "is unlabeled: check the clocks (or --time-offset for a video)")
        half_ns = round(0.5e9 / (sampling.sample_hz if sampling.sample_hz > 0 else p.fps))
        self._reattach(rid, table, half_ns, {s.relpath for s in good})
        write_frames_part(self.layout, rid, table)
        row = {
            "recording_id": rid, "path": str(self.spec.path), "name": self.path.name,
            "size_bytes": int(identity.size_bytes), "fingerprint": str(identity.fingerprint),
            "format": reader.format, "camera_topic": choice.camera.topic, "camera_type": choice.camera.msgtype,
            "motion_topic": choice.motion.topic, "motion_type": choice.motion.msgtype,
            "camera_messages": n_msgs, "motion_messages": len(motion), "duration_s": (t_last - t_first) / 1e9,
            "time_base": base.kind, "header_log_offset_s": offset_s, "camera_profile": crop.profile,
            "lens": crop.lens, "image_size": p.image_size, "fps": p.fps, "camera_hz": sampling.camera_hz,
            "sample_hz": sampling.sample_hz, "sampling_mode": sampling.mode, "v_th": p.v_th, "past": p.past,
            "future": p.future, "building": building, "frames": len(good), "auto_positive": positives,
            "ingested_at": datetime.now(UTC).isoformat(timespec="seconds"), "tool_version": __version__,
            "params": params_json,
        }
        self._commit(rid, row, {s.relpath for s in good})
        if p.preview:
            from pipeline.ingest.preview import write_preview

            write_preview(self.layout, rid, table, p.v_th)
        return SourceResult(self.path, "ingested", rid, building, len(good), positives, base.kind, source,
                            crop.profile, time.monotonic() - started, warnings=tuple(self.warnings))

    def _plan(self, reader: Any, choice: TopicChoice, rid: str, building: str, motion: MotionSeries,
              relabel: bool, video: bool) -> SourceResult:
        """What an ingest would do, from the first camera messages only (``--dry-run``: nothing is written)."""
        p = self.params
        prefix: list[RawFrame] = []
        crop: CropSpec | None = None
        for raw in reader.iter_camera(choice.camera.topic):
            prefix.append(raw)
            if crop is None:
                with contextlib.suppress(CorruptImageError):
                    full = decode_frame(raw, 1)
                    crop = resolve_crop(
                        p.camera, int(full.shape[1]), int(full.shape[0]), lens=p.lens, out_size=p.image_size,
                        lens_center=p.lens_center, lens_radius=p.lens_radius, rotate=p.rotate, first_frame=full)
            if len(prefix) >= PREFIX_FRAMES and crop is not None:
                break
        if not prefix or crop is None:
            raise SourceError(self.path, "no camera frame could be decoded",
                              "check the camera topic's encoding or choose another with --camera-topic")
        clock = self._clock(prefix, video)
        stamps = [clock.stamp(f.log_time_ns, f.header_stamp_ns) for f in prefix]
        frames = _expected_samples(stamps, choice.camera.count, p.fps)
        mclock = motion_times(motion.log_time_ns, motion.header_stamp_ns, clock.base)
        track = build_track(motion, mclock.t_ns, mclock.order, csv=motion.msgtype == CSV_ODOMETRY_TYPE,
                            max_gap_s=p.max_odom_gap_s)
        for w in track.warnings:
            self.warn(w)
        return SourceResult(self.path, "would relabel" if relabel else "would ingest", rid, building,
                            min(frames, choice.camera.count), 0, clock.base.kind, track.source, crop.profile,
                            camera_topic=choice.camera.topic, motion_topic=choice.motion.topic)

    def _relabel_candidate(self, rid: str, key: dict[str, Any], video: bool) -> dict[str, Any] | None:
        """The recording's row if only labelling parameters changed (so its images can be kept), else None."""
        row = self._row(rid)
        if row is None or not row.get("params") or not self.layout.frames_part(rid).exists():
            return None
        old = json.loads(str(row["params"]))
        new = json.loads(json.dumps(key, default=_json_default))
        changed = {k for k in old.keys() | new.keys() if old.get(k) != new.get(k)}
        allowed = LABEL_KEYS if video else LABEL_KEYS | {"odom_topic", "motion_topic"}
        if not changed or not changed <= allowed:
            return None
        img_dir = self.layout.images_dir(rid)
        n_png = sum(1 for e in os.scandir(img_dir) if e.name.endswith(".png")) if img_dir.exists() else 0
        return row if n_png == row["frames"] else None

    def _relabel(self, rid: str, row: dict[str, Any], motion: MotionSeries, choice: TopicChoice, building: str,
                 params_json: str, video: bool, started: float) -> SourceResult:
        """Recompute speed, pose and Algorithm 1 on the recording's existing frames (no decoding)."""
        p = self.params
        part = read_parquet(FRAMES, self.layout.frames_part(rid))
        unflipped = part.filter(pa.compute.invert(part.column("flipped"))).to_pylist()
        good = [_Sample(r["sample_index"], r["stamp_ns"], r["log_time_ns"], r["source_index"], r["image_path"],
                        _id_stamp(r["frame_id"]))
                for r in unflipped]
        offset = float(row["header_log_offset_s"])
        base = TimeBase(str(row["time_base"]), round(offset * 1e9) if np.isfinite(offset) else 0)
        n_slots = max((s.slot for s in good), default=-1) + 1
        lens = unflipped[0]["lens"] if unflipped else str(row["lens"])
        table, positives, source = self._frames_table(rid, building, good, n_slots, motion, base, lens)
        write_frames_part(self.layout, rid, table)
        row = {**row, "building": building, "v_th": p.v_th, "past": p.past, "future": p.future,
               "motion_topic": choice.motion.topic, "motion_type": choice.motion.msgtype,
               "motion_messages": len(motion), "auto_positive": positives, "params": params_json,
               "ingested_at": datetime.now(UTC).isoformat(timespec="seconds"), "tool_version": __version__}
        self._commit(rid, row, {s.relpath for s in good})
        if p.preview:
            from pipeline.ingest.preview import write_preview

            write_preview(self.layout, rid, table, p.v_th)
        return SourceResult(self.path, "relabelled", rid, building, len(good), positives, base.kind, source,
                            str(row["camera_profile"]), time.monotonic() - started, warnings=tuple(self.warnings))

    def _frames_table(self, rid: str, building: str, good: list[_Sample], n_slots: int, motion: MotionSeries,
                      base: TimeBase, lens: str) -> tuple[pa.Table, int, str]:
        p = self.params
        stamps = np.array([s.stamp_ns for s in good], np.int64)
        mclock = motion_times(motion.log_time_ns, motion.header_stamp_ns, base)
        if mclock.out_of_order:
            self.warn(f"{mclock.out_of_order} motion messages were out of order on the {base.kind} clock; sorted")
        is_csv = motion.msgtype == CSV_ODOMETRY_TYPE
        track = build_track(motion, mclock.t_ns, mclock.order, csv=is_csv, max_gap_s=p.max_odom_gap_s,
                            reverse=lens == "back")
        for w in track.warnings:
            self.warn(w)
        fm = motion_at(track, stamps)
        slots = np.array([s.slot for s in good], np.int64)
        pos = auto_labels(slots, fm.speed, v_th=p.v_th, past=p.past, future=p.future, n_slots=n_slots)
        broken = gap_broken(slots, fm.speed, v_th=p.v_th, past=p.past, future=p.future, n_slots=n_slots)
        if broken:
            self.warn(f"{broken} frames whose Algorithm 1 window is all fast stay unlabeled because the window "
                      "holds a sampling gap (a sample without a camera frame: dropped or undecodable frames)")
        n = len(good)
        cols: dict[str, list[Any]] = {name: [] for name in FRAMES.names}
        for k, s in enumerate(good):
            speed = float(fm.speed[k])
            base_id = f"{rid}:{s.id_ns}:{lens}"
            for flipped in (False, True):
                cols["frame_id"].append(base_id + (":flip" if flipped else ""))
                cols["recording_id"].append(rid)
                cols["building"].append(building)
                cols["sample_index"].append(s.slot)
                cols["stamp_ns"].append(s.stamp_ns)
                cols["log_time_ns"].append(s.log_time_ns)
                cols["source_index"].append(s.index)
                cols["lens"].append(lens)
                cols["flipped"].append(flipped)
                cols["image_path"].append(s.relpath)
                cols["speed_mps"].append(speed)
                cols["speed_source"].append(track.source if np.isfinite(speed) else None)
                cols["x_m"].append(float(fm.x[k]))
                cols["y_m"].append(float(fm.y[k]))
                cols["yaw_rad"].append(float(fm.yaw[k]))
                cols["auto_label"].append(POSITIVE if pos[k] else UNLABELED)
        table = FRAMES.from_columns(cols, self.layout.frames_part(rid)) if n else FRAMES.empty()
        return table, int(pos.sum()), track.source

    # -- idempotency and commit -------------------------------------------------------------------------

    def _row(self, rid: str) -> dict[str, Any] | None:
        rec = read_recordings(self.layout)
        if rec.num_rows == 0:
            return None
        rows = rec.filter(pa.compute.equal(rec.column("recording_id"), rid)).to_pylist()
        return rows[0] if rows else None

    def _up_to_date(self, rid: str, params_json: str) -> SourceResult | None:
        row = self._row(rid)
        if row is None or row.get("params") != params_json or not self.layout.frames_part(rid).exists():
            return None
        img_dir = self.layout.images_dir(rid)
        n_png = sum(1 for e in os.scandir(img_dir) if e.name.endswith(".png")) if img_dir.exists() else 0
        if n_png != row["frames"]:
            return None
        if row["path"] != str(self.spec.path) and _same_path(row["path"], self.path.resolve()):
            pass  # the same file named from another folder
        elif row["path"] != str(self.spec.path) and Path(row["path"]).exists():
            self.warn(f"same content as {row['path']} (recording {rid}), which stays the recording's path")
        elif row["path"] != str(self.spec.path) and not self.params.dry_run:  # moved: note the new path
            with dataset_lock(self.layout):
                rec = read_recordings(self.layout).to_pylist()
                for r in rec:
                    if r["recording_id"] == rid:
                        r["path"], r["name"] = str(self.spec.path), self.path.name
                write_recordings(self.layout, RECORDINGS.from_rows(rec, self.layout.recordings))
        return SourceResult(self.path, "up to date", rid, row["building"], row["frames"], row["auto_positive"],
                            row["time_base"], _speed_source_of(self.layout, rid), row["camera_profile"])

    def _note_upgrade(self, rid: str) -> None:
        """Say so when a recording is re-ingested because the ingest itself changed (e.g. its sampling)."""
        row = self._row(rid)
        if row is None or not row.get("params"):
            return
        old = json.loads(str(row["params"])).get("algorithm")
        if old != ALGORITHM_VERSION:
            self.warn(f"ingested by an older ingest (algorithm {old or 'before versions'}, now {ALGORITHM_VERSION}: "
                      "sampling at the camera's own rate, video frame ids from presentation times); re-ingesting, "
                      "and hand labels of frames that change are re-attached to the nearest new frame")

    def _check_one_building(self, rid: str, building: str) -> None:
        """The same log content under two buildings is an error, not a silent move between splits."""
        row = self._row(rid)
        if row is None or row["building"] == building or _same_path(str(row["path"]), self.path.resolve()):
            return
        if Path(str(row["path"])).exists():
            raise SourceError(
                self.path, f"same content as {row['path']} (recording {rid}), which is in building "
                f"{row['building']!r}, not {building!r}; one log cannot be in two buildings",
                f"remove one of the copies, or pass --building {row['building']} to keep it where it is")
        self.warn(f"moved from building {row['building']!r} (at {row['path']}, now gone) to {building!r}")

    def _old_frames(self, rid: str) -> tuple[list[tuple[str, int]], set[str]]:
        """The unflipped ``(frame_id, stamp_ns)`` and image paths this recording has now: its own part and the
        parts of the recordings it replaces (an older id of the file at this path)."""
        me = self.path.resolve()
        rids = [rid] + [str(r["recording_id"]) for r in read_recordings(self.layout).to_pylist()
                        if r["recording_id"] != rid and _same_path(str(r["path"]), me)]
        frames: list[tuple[str, int]] = []
        images: set[str] = set()
        for r in rids:
            part = self.layout.frames_part(r)
            if not part.exists():
                continue
            t = read_parquet(FRAMES, part, columns=["frame_id", "stamp_ns", "flipped", "image_path"])
            for fid, stamp, flipped, img in zip(*(t.column(c).to_pylist() for c in
                                                  ("frame_id", "stamp_ns", "flipped", "image_path")), strict=True):
                images.add(str(img))
                if not flipped:
                    frames.append((str(fid), int(stamp)))
        return frames, images

    def _reattach(self, rid: str, table: pa.Table, half_ns: int, written: set[str]) -> None:
        """Move the hand labels of frames this ingest makes vanish (see :mod:`pipeline.ingest.reattach`), or
        refuse (nothing changed: the images just written are removed) when some cannot be placed."""
        if not self.layout.labels_db.exists():
            return
        old, old_images = self._old_frames(rid)
        if not old:
            return
        flipped = table.column("flipped").to_pylist()
        new = [(str(f), int(s)) for f, s, fl in zip(table.column("frame_id").to_pylist(),
                                                    table.column("stamp_ns").to_pylist(), flipped, strict=True)
               if not fl]
        store = LabelStore(self.layout.labels_db)
        plan = plan_reattach(store, old, new, half_ns)
        if not plan.needed:
            return
        if plan.unplaced and not self.params.force:
            for rel in written - old_images:
                with contextlib.suppress(FileNotFoundError):
                    self.layout.resolve(rel).unlink()
            raise SourceError(
                self.path, f"re-ingesting would detach {len(plan.unplaced)} hand label(s) that no new frame can take "
                f"({plan.describe_unplaced()}); {len(plan.moves)} others could be re-attached; nothing was changed",
                "keep the old parameters, or pass --force to ingest anyway (the detached labels stay in "
                "labels.sqlite; `gonogo-data labels export --events` lists them)")
        moved = apply_reattach(store, plan)
        if moved:
            worst = max(abs(m.shift_ns) for m in plan.moves) / 1e6
            self.warn(f"re-attached {moved} hand label(s) to the nearest new frame (source reattach; the largest "
                      f"shift {worst:.0f} ms, within half a sampling period, {half_ns / 1e6:.0f} ms)")
        if plan.unplaced:
            self.warn(f"--force: {len(plan.unplaced)} hand label(s) are detached and stay in labels.sqlite: "
                      f"{plan.describe_unplaced()}")

    def _commit(self, rid: str, row: dict[str, Any], keep: set[str]) -> None:
        """Record the new row (under the lock), then remove what the new part no longer references."""
        me = self.path.resolve()
        with dataset_lock(self.layout):
            rows = read_recordings(self.layout).to_pylist()
            replaced = [r["recording_id"] for r in rows
                        if r["recording_id"] != rid and _same_path(r["path"], me)]
            for old in replaced:  # the new part is in place: the old recording's files can go
                with contextlib.suppress(FileNotFoundError):
                    self.layout.frames_part(old).unlink()
                shutil.rmtree(self.layout.images_dir(old), ignore_errors=True)
            rows = [r for r in rows if r["recording_id"] != rid and r["recording_id"] not in replaced]
            rows.append(row)
            write_recordings(self.layout, RECORDINGS.from_rows(rows, self.layout.recordings))
        if replaced:
            self.warn(f"replaced recording {', '.join(replaced)} (the file at this path changed)")
        img_dir = self.layout.images_dir(rid)
        keep_names = {Path(k).name for k in keep}
        if img_dir.exists():
            for e in os.scandir(img_dir):
                if e.name.endswith(".png") and e.name not in keep_names:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(e.path)


def _expected_samples(prefix_stamps: Sequence[int], count: int, fps: float) -> int:
    """Samples a steady camera of ``count`` messages gives, as :class:`RateSampler` takes them (``--dry-run``)."""
    if len(set(prefix_stamps)) < 2:
        return min(1, count)
    period_ns, _ = estimate_period(prefix_stamps)
    ratio = 1e9 / period_ns / fps
    return count if ratio < NATIVE_BELOW else round((count - 1) / ratio) + 1


def _id_stamp(frame_id: str) -> int:
    """The stamp inside a frame id ``<recording_id>:<stamp>:<lens>[:flip]``."""
    return int(frame_id.split(":")[1])


def _same_path(stored: str, resolved: Path) -> bool:
    try:
        return Path(stored).resolve() == resolved
    except OSError:
        return False


def _speed_source_of(layout: DatasetLayout, rid: str) -> str:
    import pyarrow.parquet as pq

    try:
        col = pq.read_table(layout.frames_part(rid), columns=["speed_source"]).column("speed_source")
    except (OSError, pa.ArrowInvalid):
        return ""
    vals = [v for v in col.unique().to_pylist() if v]
    return ",".join(sorted(vals))


def ingest_source(spec: Any, layout: DatasetLayout, params: IngestParams, *, progress: Progress | None = None,
                  warn: Report | None = None) -> SourceResult:
    """Ingest one source (a spec from :func:`pipeline.readers.discover_sources`) into a dataset.

    Raises:
        SourceError: the source cannot be read or lacks a camera or motion topic.
        IngestError: an option does not fit the source (e.g. a camera profile of another size).
    """
    params.validate()
    own = progress is None
    prog = progress or make_progress()
    try:
        if own:
            prog.start()
        return _RecordingIngest(spec, layout, params, prog, warn or (lambda _m: None)).run()
    finally:
        if own:
            prog.stop()


def ingest_paths(
    sources: Sequence[Path], dataset: Path, params: IngestParams, *, odometry: Path | None = None,
    odometry_columns: str | None = None, time_offset_s: float | None = None,
    on_error: Report | None = None, on_warning: Report | None = None,
) -> list[SourceResult]:
    """Ingest every log found in ``sources`` into the dataset at ``dataset`` (created if missing).

    A source that fails is reported through ``on_error`` (one line ``<file>: <problem>; <what to do>``) and
    every other source is still ingested.

    Raises:
        IngestError: bad options (before any source is read).
    """
    params.validate()
    report_error = on_error or (lambda _m: None)
    columns = parse_columns(odometry_columns) if odometry_columns else None
    specs, errors = discover_sources(list(sources), odometry=odometry, odometry_columns=columns,
                                     time_offset_s=time_offset_s)
    results: list[SourceResult] = []
    for err in errors:
        report_error(str(err))
        results.append(SourceResult(Path(getattr(err, "thing", "?")), "failed", error=str(err)))
    if not specs and not errors:
        msg = f"{', '.join(map(str, sources))}: no logs found; pass .bag, .mcap, .db3, ROS2 bag folders or videos"
        report_error(msg)
        return [SourceResult(Path(str(sources[0]) if sources else "."), "failed", error=msg)]
    if not specs:
        return results
    layout = DatasetLayout(Path(dataset)) if params.dry_run else open_dataset(dataset, create=True, warn=on_warning)
    with make_progress() as progress:
        for spec in specs:
            try:
                results.append(ingest_source(spec, layout, params, progress=progress, warn=on_warning))
            except GoNoGoError as err:
                report_error(str(err))
                results.append(SourceResult(Path(spec.path), "failed", error=str(err)))
            except Exception as err:  # a reader bug or an unforeseen library error: isolate it to this source
                if os.environ.get("GONOGO_DEBUG", "") not in ("", "0"):
                    raise
                msg = (f"{spec.path}: unreadable ({type(err).__name__}: {err}); check the file, or re-run with "
                       "--debug and report the traceback")
                report_error(msg)
                results.append(SourceResult(Path(spec.path), "failed", error=msg))
    return results
