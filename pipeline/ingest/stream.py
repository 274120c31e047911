"""The camera stream of one recording: camera messages -> sampled frames, each written as one PNG.

:func:`stream_camera` reads the camera topic once, decides the clock on its first :data:`PREFIX_FRAMES` messages,
and pushes every message through the :class:`RateSampler`. Only the chosen frame of each sample is decoded, on
``workers`` threads fed through a bounded queue (``2 * workers`` frames in flight), with libjpeg's reduced-size
decoding where the crop allows; the crop is resolved on the first sampled frame. A frame that cannot be decoded is
counted (its :class:`Sample` has ``ok=False``), not fatal.
"""

from __future__ import annotations

import contextlib
import os
from collections import deque
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.dataset.images import encode_png
from pipeline.errors import IngestError, SourceError
from pipeline.ingest.crop import CropSpec, fisheye_fit_problem, resolve_crop
from pipeline.ingest.params import IngestParams, ProgressBoard, Report
from pipeline.ingest.sampling import NATIVE_BELOW, REORDER_FRAMES, RateSampler, Sampled, SamplingReport, estimate_period
from pipeline.ingest.timebase import PREFIX_FRAMES, CameraClock, decide_time_base
from pipeline.ingest.topics import TopicChoice
from pipeline.readers.base import RawFrame
from pipeline.readers.decode import decode_frame
from pipeline.readers.errors import CorruptImageError
from schemas.io import temp_path
from schemas.layout import DatasetLayout
from schemas.safe_text import rich_safe


@dataclass
class Sample:
    """One sampled camera frame (``ok`` is set once its image is written, or found undecodable)."""

    slot: int
    stamp_ns: int
    log_time_ns: int
    index: int
    relpath: str
    id_ns: int  # the stamp in the frame id: stamp_ns, or a video frame's own presentation time
    ok: bool = True


@dataclass(frozen=True)
class CameraStream:
    """What streaming the camera gave: the samples (in slot order), the clock, the crop and the counts."""

    samples: list[Sample]
    clock: CameraClock
    crop: CropSpec | None  # None: no frame could be decoded
    messages: int
    first_stamp_ns: int
    last_stamp_ns: int
    sampling: SamplingReport


def slot_count(samples: Sequence[Sample]) -> int:
    """The samples of the sampled sequence these frames span (the gaps included): the last slot + 1."""
    return max((s.slot for s in samples), default=-1) + 1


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


def first_crop(p: IngestParams, full: npt.NDArray[np.uint8]) -> CropSpec:
    """The crop of a recording, resolved on its first decoded frame (full size)."""
    return resolve_crop(
        p.camera, int(full.shape[1]), int(full.shape[0]), lens=p.lens, out_size=p.image_size,
        lens_center=p.lens_center, lens_radius=p.lens_radius, rotate=p.rotate, first_frame=full,
    )


def camera_clock(prefix: Sequence[RawFrame], video: bool) -> CameraClock:
    """The camera's clock, decided on the first camera messages."""
    base = decide_time_base([f.log_time_ns for f in prefix], [f.header_stamp_ns or 0 for f in prefix], video=video)
    return CameraClock(base)


def stream_camera(reader: Any, choice: TopicChoice, rid: str, video: bool, *, path: Path, layout: DatasetLayout,
                  params: IngestParams, progress: ProgressBoard, warn: Report) -> CameraStream:
    """Sample the camera topic of ``reader`` and write one PNG per sampled frame (see the module docstring).

    Raises:
        SourceError: the camera topic has no messages.
        IngestError: a frame image cannot be written.

    Long (about 100 lines) for a reason: its three closures (drain, submit, feed) share the sampler, the queue of
    frames in flight and the crop chosen from the first frame; apart, they would pass that state around.
    """
    p = params
    task = progress.add_task(rich_safe(f"{path.parent.name}/{path.name}"), total=choice.camera.count or None,
                             info="")
    sampler: RateSampler[RawFrame] = RateSampler(p.fps)
    samples: list[Sample] = []
    inflight: deque[tuple[Sample, Future[bool]]] = deque()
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
        rel = layout.image_relpath(rid, id_ns, "plain" if crop is None else crop.lens)
        s = Sample(chosen.slot, chosen.stamp_ns, raw.log_time_ns, raw.index, rel, id_ns)
        samples.append(s)
        if crop is None:
            try:
                full = decode_frame(raw, 1)
            except CorruptImageError:
                s.ok = False
                return
            crop = first_crop(p, full)
            misfit = fisheye_fit_problem(crop, full)
            if misfit is not None:
                warn(misfit)
        s.relpath = layout.image_relpath(rid, id_ns, crop.lens, crop.key)
        reduce = crop.reduce_for(raw.encoding)
        inflight.append((s, pool.submit(_decode_crop_write, raw, crop, reduce, layout.resolve(s.relpath))))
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
                        clock = camera_clock(prefix, video)
                        for f in prefix:
                            feed(pool, f)
                        prefix = []
                else:
                    feed(pool, raw)
                if n_msgs % 8 == 0:
                    progress.update(task, completed=n_msgs, info=f"{len(samples)} frames")
            if clock is None:
                if not prefix:
                    raise SourceError(path, f"camera topic {choice.camera.topic} has no messages",
                                      "record a camera topic or choose another with --camera-topic")
                clock = camera_clock(prefix, video)
                for f in prefix:
                    feed(pool, f)
            for last in sampler.finish():
                submit(pool, last)
            drain(0)
        finally:
            for _, fut in inflight:
                fut.cancel()
    progress.update(task, completed=n_msgs, total=n_msgs, info=f"{len(samples)} frames")
    report = sampler.report()
    if report.late:
        warn(f"{report.late} camera messages arrived more than {REORDER_FRAMES} frames out of order on the "
             f"{clock.base.kind} clock and were skipped")
    if report.duplicates:
        warn(f"{report.duplicates} camera messages fell on the instant of another (the camera runs at "
             f"{report.camera_hz:.2f} Hz); the one nearer the instant was kept")
    return CameraStream(samples, clock, crop, n_msgs, first_stamp, last_stamp, report)


def note_sampling(r: SamplingReport, n_slots: int, n_samples: int, p: IngestParams, warn: Report) -> None:
    """Say how the camera was sampled when it is not plain (a slow camera, dropped frames)."""
    window_s = (p.past + p.future + 1) / r.sample_hz if r.sample_hz > 0 else float("nan")
    if r.mode == "native" and r.camera_hz < p.fps * 0.99:
        warn(f"the camera runs at {r.camera_hz:.2f} Hz, below --fps {p.fps:g}: every camera frame is a "
             f"sample ({r.sample_hz:.2f} Hz), so Algorithm 1's window of {p.past + p.future + 1} samples "
             f"lasts {window_s:.1f} s")
    gaps = n_slots - n_samples
    if n_slots >= 10 and gaps > 0.02 * n_slots:
        warn(f"{gaps} of {n_slots} samples have no camera frame ({r.missing_camera_frames} camera frames "
             f"missing at {r.camera_hz:.2f} Hz): sampling gaps, never inside a positive window")


def expected_samples(prefix_stamps: Sequence[int], count: int, fps: float) -> int:
    """Samples a steady camera of ``count`` messages gives, as :class:`RateSampler` takes them (``--dry-run``)."""
    if len(set(prefix_stamps)) < 2:
        return min(1, count)
    period_ns, _ = estimate_period(prefix_stamps)
    ratio = 1e9 / period_ns / fps
    return count if ratio < NATIVE_BELOW else round((count - 1) / ratio) + 1
