"""The ingest of one recording, start to end: the steps of :func:`pipeline.ingest.engine.ingest_source` in order.

:class:`RecordingIngest` opens the source, chooses its topics, records the parameters that shape the output, and
then takes one of four ways: *up to date* (nothing is written), a *plan* (``--dry-run``: the first camera messages
only), a *relabel* (only labelling parameters changed: speed, pose and Algorithm 1 on the frames the recording
has, no decoding), or a full *ingest*: the camera stream writes the images, hand labels are re-attached, the
frames part is written, and the row for ``recordings.parquet`` is handed back as a
:class:`~pipeline.ingest.store.RowCommit`, which the ingest's driver commits last (see
:mod:`pipeline.ingest.store`): the same steps whether the recording is ingested in the driver's process, in a
worker process (``--jobs``) or on a cluster (``--executor dask``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa

from pipeline import __version__
from pipeline.dataset.manifest import write_frames_part
from pipeline.errors import SourceError
from pipeline.ingest.crop import CropSpec
from pipeline.ingest.frames import frames_table, id_stamp
from pipeline.ingest.params import (
    ALGORITHM_VERSION,
    IngestParams,
    ProgressBoard,
    Report,
    SourceResult,
    default_building,
    json_default,
)
from pipeline.ingest.poses import LocalisationInput, MapPoses, read_localisation, trajectory_file
from pipeline.ingest.speed import build_track
from pipeline.ingest.store import RecordingStore, RowCommit
from pipeline.ingest.stream import (
    Sample,
    camera_clock,
    expected_samples,
    first_crop,
    note_sampling,
    slot_count,
    stream_camera,
)
from pipeline.ingest.timebase import PREFIX_FRAMES, TimeBase, motion_times
from pipeline.ingest.topics import TopicChoice, choose_topics
from pipeline.readers.base import CSV_ODOMETRY_TYPE, MotionSeries, RawFrame
from pipeline.readers.decode import decode_frame
from pipeline.readers.errors import CorruptImageError
from pipeline.readers.identity import content_digest, recording_identity
from pipeline.readers.sources import open_source
from schemas.io import read_parquet
from schemas.layout import DatasetLayout
from schemas.safe_text import name_problem
from schemas.tables import FRAMES


class Ingested(NamedTuple):
    """What one source's ingest gives: its result, and the row its driver commits (None: nothing to commit)."""

    result: SourceResult
    commit: RowCommit | None


class RecordingIngest:
    """One source's ingest, all but the commit (internal; see :func:`pipeline.ingest.engine.ingest_source`)."""

    def __init__(self, spec: Any, layout: DatasetLayout, params: IngestParams, progress: ProgressBoard,
                 warn: Report) -> None:
        self.spec = spec
        self.path = Path(spec.path)
        self.layout = layout
        self.params = params
        self.progress = progress
        self.warn_cb = warn
        self.warnings: list[str] = []
        self.store = RecordingStore(spec, layout, self.warn)

    def warn(self, message: str) -> None:
        text = f"{self.path}: {message}"
        self.warnings.append(text)
        self.warn_cb(text)

    def run(self) -> Ingested:
        """Ingest the recording: topics, the up-to-date check, motion, the camera stream, frames and its row.

        Long (about 90 lines) for a reason: its steps share the open reader and a dozen values of one recording
        (topic choice, clock, crop, sampling); the heavy steps are already functions of their own.
        """
        started = time.monotonic()
        p = self.params
        identity = recording_identity(self.spec)
        rid = identity.recording_id
        building = p.building or default_building(self.path)
        bad_name = name_problem(building, "building name")
        if bad_name is not None:  # names are stored and shown as given: refuse one a terminal would act on
            raise SourceError(self.path, bad_name + ("" if p.building else " (its folder's name)"),
                              "pass --building NAME with a printable name" + ("" if p.building else
                                                                                " or rename the folder"))
        with open_source(self.spec) as reader:
            choice = choose_topics(self.path, reader.topics(), p.camera_topic, p.odom_topic, p.speed_source)
            key = {**p.output_key(), "building": building, "camera_topic": choice.camera.topic,
                   "motion_topic": choice.motion.topic, "source": _spec_key(self.spec),
                   "algorithm": ALGORITHM_VERSION}
            if getattr(self.spec, "odometry", None) is not None:  # a video's id hashes the video alone
                key["odometry_digest"] = content_digest(Path(self.spec.odometry))
            tum = trajectory_file(self.path, p, reader.format == "video")
            if tum is not None and tum.exists():
                key["trajectory_digest"] = content_digest(tum)
            params_json = json.dumps(key, sort_keys=True, default=json_default)
            self.store.check_one_building(rid, building)
            current = self.store.up_to_date(rid, params_json, dry_run=p.dry_run)
            if current is not None:
                return Ingested(*current)
            video = reader.format == "video"
            motion = reader.read_motion(choice.motion.topic)
            if len(motion) < 2:
                raise SourceError(self.path, f"motion topic {choice.motion.topic} has {len(motion)} messages",
                                  "record odometry (at least two messages) or choose another with --odom-topic")
            loc = read_localisation(self.path, reader, reader.topics(), motion, p, reader.format == "video")
            self.store.note_upgrade(rid)
            relabel_row = self.store.relabel_candidate(rid, key, video)
            if p.dry_run:
                return Ingested(self._plan(reader, choice, rid, building, motion, relabel_row is not None, video), None)
            if relabel_row is not None:
                return self._relabel(rid, relabel_row, motion, choice, building, params_json, started, loc)
            cam = stream_camera(reader, choice, rid, video, path=self.path, layout=self.layout, params=p,
                                progress=self.progress, warn=self.warn)
            for w in getattr(reader, "warnings", []):
                self.warn(str(w).removeprefix(f"{self.path}: "))
        samples, clock, crop, sampling = cam.samples, cam.clock, cam.crop, cam.sampling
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
        n_slots = slot_count(samples)
        note_sampling(sampling, n_slots, len(samples), p, self.warn)
        good = [s for s in samples if s.ok]
        offset_s = clock.header_log_offset_s()
        base = clock.base
        if base.kind == "header" and np.isfinite(offset_s):
            base = TimeBase("header", round(offset_s * 1e9))
        table, positives, source, poses = frames_table(self.layout, p, rid, building, good, n_slots, motion, base,
                                                       crop.lens, self.warn, loc)
        if good and not np.isfinite(table.column("speed_mps").to_numpy()[0::2]).any():
            self.warn(f"no sampled frame lies within the motion's time span ({choice.motion.topic}); every frame "
                      "is unlabeled: check the clocks (or --time-offset for a video)")
        half_ns = round(0.5e9 / (sampling.sample_hz if sampling.sample_hz > 0 else p.fps))
        self.store.reattach(rid, table, half_ns, {s.relpath for s in good}, force=p.force)
        write_frames_part(self.layout, rid, table)
        row = {
            "recording_id": rid, "path": str(self.spec.path), "name": self.path.name,
            "size_bytes": int(identity.size_bytes), "fingerprint": str(identity.fingerprint),
            "format": reader.format, "camera_topic": choice.camera.topic, "camera_type": choice.camera.msgtype,
            "motion_topic": choice.motion.topic, "motion_type": choice.motion.msgtype,
            "camera_messages": cam.messages, "motion_messages": len(motion),
            "duration_s": (cam.last_stamp_ns - cam.first_stamp_ns) / 1e9,
            "time_base": base.kind, "header_log_offset_s": offset_s, "camera_profile": crop.profile,
            "lens": crop.lens, "image_size": p.image_size, "fps": p.fps, "camera_hz": sampling.camera_hz,
            "sample_hz": sampling.sample_hz, "sampling_mode": sampling.mode, "v_th": p.v_th, "past": p.past,
            "future": p.future, "building": building, "frames": len(good), "auto_positive": positives,
            "ingested_at": datetime.now(UTC).isoformat(timespec="seconds"), "tool_version": __version__,
            "params": params_json, **_pose_row(poses),
        }
        self._preview(rid, table)
        return Ingested(SourceResult(self.path, "ingested", rid, building, len(good), positives, base.kind, source,
                                     crop.profile, time.monotonic() - started, warnings=tuple(self.warnings),
                                     pose_source=poses.source),
                        self.store.commit(rid, row, {s.relpath for s in good}))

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
                    crop = first_crop(p, decode_frame(raw, 1))
            if len(prefix) >= PREFIX_FRAMES and crop is not None:
                break
        if not prefix or crop is None:
            raise SourceError(self.path, "no camera frame could be decoded",
                              "check the camera topic's encoding or choose another with --camera-topic")
        clock = camera_clock(prefix, video)
        stamps = [clock.stamp(f.log_time_ns, f.header_stamp_ns) for f in prefix]
        frames = expected_samples(stamps, choice.camera.count, p.fps)
        mclock = motion_times(motion.log_time_ns, motion.header_stamp_ns, clock.base)
        track = build_track(motion, mclock.t_ns, mclock.order, csv=motion.msgtype == CSV_ODOMETRY_TYPE,
                            max_gap_s=p.max_odom_gap_s)
        for w in track.warnings:
            self.warn(w)
        span = motion.log_time_ns[-1] - motion.log_time_ns[0] if len(motion) >= 2 else 0
        return SourceResult(self.path, "would relabel" if relabel else "would ingest", rid, building,
                            min(frames, choice.camera.count), 0, clock.base.kind, track.source, crop.profile,
                            camera_topic=choice.camera.topic, motion_topic=choice.motion.topic,
                            duration_s=float(span) / 1e9,
                            topics=tuple((t.topic, t.msgtype, t.count) for t in reader.topics()))

    def _relabel(self, rid: str, row: dict[str, Any], motion: MotionSeries, choice: TopicChoice, building: str,
                 params_json: str, started: float, loc: LocalisationInput | None) -> Ingested:
        """Recompute speed, pose and Algorithm 1 on the recording's existing frames (no decoding)."""
        p = self.params
        part = read_parquet(FRAMES, self.layout.frames_part(rid))
        unflipped = part.filter(pa.compute.invert(part.column("flipped"))).to_pylist()
        good = [Sample(r["sample_index"], r["stamp_ns"], r["log_time_ns"], r["source_index"], r["image_path"],
                       id_stamp(r["frame_id"]))
                for r in unflipped]
        offset = float(row["header_log_offset_s"])
        base = TimeBase(str(row["time_base"]), round(offset * 1e9) if np.isfinite(offset) else 0)
        n_slots = slot_count(good)
        lens = unflipped[0]["lens"] if unflipped else str(row["lens"])
        table, positives, source, poses = frames_table(self.layout, p, rid, building, good, n_slots, motion, base,
                                                       lens, self.warn, loc)
        write_frames_part(self.layout, rid, table)
        row = {**row, **_pose_row(poses), "building": building, "v_th": p.v_th, "past": p.past, "future": p.future,
               "motion_topic": choice.motion.topic, "motion_type": choice.motion.msgtype,
               "motion_messages": len(motion), "auto_positive": positives, "params": params_json,
               "ingested_at": datetime.now(UTC).isoformat(timespec="seconds"), "tool_version": __version__}
        self._preview(rid, table)
        return Ingested(SourceResult(self.path, "relabelled", rid, building, len(good), positives, base.kind, source,
                                     str(row["camera_profile"]), time.monotonic() - started,
                                     warnings=tuple(self.warnings), pose_source=poses.source),
                        self.store.commit(rid, row, {s.relpath for s in good}))

    def _preview(self, rid: str, table: pa.Table) -> None:
        """The recording's contact sheet and speed trace, unless ``--no-preview``."""
        if self.params.preview:
            from pipeline.ingest.preview import write_preview

            write_preview(self.layout, rid, table, self.params.v_th)


def _pose_row(poses: MapPoses) -> dict[str, Any]:
    """The ``recordings`` columns that say where the map-frame poses came from."""
    return {"pose_source": poses.source, "pose_topic": poses.topic, "pose_frames_missing": poses.missing,
            "pose_jumps": poses.jumps}


def _spec_key(spec: object) -> dict[str, Any]:
    """The source spec as recorded in ``params`` (its fields but the path; paths as text)."""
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
