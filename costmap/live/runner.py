"""The live GO / NO GO runner: a stream of camera and odometry messages in, predictions and a growing costmap out.

Per camera message, as ingest does (:func:`pipeline.ingest.stream.stream_camera`): the clock is decided on the first
:data:`~pipeline.ingest.timebase.PREFIX_FRAMES` messages, and every message goes through the ingest's
:class:`~pipeline.ingest.sampling.RateSampler` at the model's sample rate (its contract), which releases each
sample once later frames have put jittered stamps in order (16 camera frames later). The first camera frame is
checked against the model's input contract (:func:`~costmap.live.model.resolve_source_crop`). Each sample is then,
timed step by step:

1. **read**: its message parsed (by the source) and its image decoded (libjpeg's reduced decoding where the crop
   allows, as ingest);
2. **crop**: cropped, masked and resized with the contract's crop, then to the model's side S;
3. **classify**: the model at batch 1;
4. **map**: speed and pose at the frame's time from the odometry received so far (the ingest's speed rules over
   the last seconds of odometry; a sample waits up to ``max_wait_s`` of stream time for odometry past its
   stamp), and the costmap update (:class:`~costmap.live.grow.GrowingCostmap`).

Every ``map_every_s`` seconds of the stream, and at the end, the costmap is rendered and handed to the sinks. A
calibrated variant loaded from its run folder calibrates online: Algorithm 1 (the contract's ``v_th``, ``past``,
``future``) over the samples gives auto-positives, and once enough were seen the model switches to the building's
statistics (:mod:`training.online`), which the runner reports. The run ends with the stream (its end, a cut-off
file, the follow timeout) or an interrupt, and always closes the sinks with what it has.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from costmap.build import LENS_HEADING, CostmapParams
from costmap.live.grow import GrowingCostmap
from costmap.live.localisation import LiveLocalisation, LocalisationMessage
from costmap.live.messages import CameraMessage, LivePrediction, LiveSink, LiveSource, LiveSummary, MotionMessage
from costmap.live.model import LiveModel, resolve_source_crop
from costmap.live.motion import MotionBuffer
from costmap.live.sanity import ChanceWatch
from pipeline.errors import SourceError
from pipeline.ingest.algorithm1 import auto_labels
from pipeline.ingest.crop import CropSpec
from pipeline.ingest.sampling import RateSampler, Sampled
from pipeline.ingest.stream import camera_clock
from pipeline.ingest.timebase import PREFIX_FRAMES, CameraClock
from pipeline.readers.decode import decode_frame
from pipeline.readers.errors import CorruptImageError


@dataclass(frozen=True)
class LiveOptions:
    """How the runner samples, maps and reports (the source and model are given separately)."""

    params: CostmapParams | None = None  # every costmap parameter; None: the defaults with the fields below
    threshold: float | None = None  # p_go below this is NO GO; None: the model's threshold
    resolution: float = 0.05  # cell size (m)
    map_every_s: float = 10.0  # render the costmap for the sinks every this many seconds of the stream
    max_wait_s: float = 1.0  # how long a sample waits for odometry past its stamp (stream time)
    max_odom_gap_s: float = 0.5  # the ingest's --max-odom-gap
    check_frames: int = 30  # the chance check (costmap.live.sanity) judges the first this many frames; 0 = off
    pose_source: str = "auto"  # map-frame poses from: auto (tf, else amcl), tf, amcl, odometry
    max_pose_std: float | None = 0.10  # frames localised with a larger std (m) are dead-reckoned from the last sure one


def _percentiles(values: Sequence[float]) -> dict[str, float]:
    if not values:
        return {"p50": math.nan, "p95": math.nan, "max": math.nan}
    a = np.asarray(values, np.float64) * 1e3
    return {"p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


class LiveRunner:
    """Run a model over a live source into sinks (see the module docstring).

    Args:
        source: the messages.
        model: the classifier with its contract.
        sinks: where predictions and costmaps go.
        options: sampling, mapping and waiting options.
        on_prediction: called after each classified frame (progress).
        on_event: called with one line for what a user should know as it happens (calibrated, contract notes).
    """

    def __init__(self, source: LiveSource, model: LiveModel, sinks: Sequence[LiveSink],
                 options: LiveOptions | None = None, on_prediction: Callable[[LivePrediction], None] | None = None,
                 on_event: Callable[[str], None] | None = None) -> None:
        self.source, self.model, self.sinks = source, model, list(sinks)
        self.options = options or LiveOptions()
        o = self.options
        params = o.params or CostmapParams(resolution=o.resolution, decision_threshold=model.threshold
                                           if o.threshold is None else o.threshold)
        self.params = params
        self.map = GrowingCostmap(params)
        self.on_prediction = on_prediction or (lambda p: None)
        self.on_event = on_event or (lambda line: None)
        c = model.contract
        self.sampler: RateSampler[CameraMessage] = RateSampler(c.sample_rate_hz)
        self.motion = MotionBuffer(self.options.max_odom_gap_s)
        self.loc = LiveLocalisation(o.pose_source, max_pose_std=o.max_pose_std)
        self.pose_frame: str | None = None  # decided at the first mapped frame (costmap.live.localisation)
        self.clock: CameraClock | None = None
        self.crop: CropSpec | None = None
        self.pending: deque[Sampled[CameraMessage]] = deque()
        self.window: deque[tuple[int, float, npt.NDArray[np.uint8], str]] = deque(maxlen=c.past + c.future + 1)
        self.camera_topic = ""
        self.camera_messages = 0
        self.newest_stamp = 0
        self.frames = self.go = self.without_pose = self.undecodable = 0
        self.latencies: list[float] = []
        self.last_map_ns: int | None = None
        self.events: list[str] = []
        self.last_stamp = 0
        self.renders = 0
        self.read_error = ""
        self.watch = ChanceWatch(self.options.check_frames, c.v_th, c.past, c.future)
        self.chance_warning: str | None = None
        from training.data import resize_rgb  # the very resize the classifier applies to stored frames

        self._resize = resize_rgb

    # --- events -------------------------------------------------------------------------------------------------

    def _event(self, line: str) -> None:
        self.events.append(line)
        self.on_event(line)

    # --- the loop -----------------------------------------------------------------------------------------------

    def run(self) -> LiveSummary:
        """Read the source to its end (or an interrupt) and close the sinks; returns what happened."""
        for note in self.model.notes:
            self._event(note)
        size = self.model.contract.image_size
        self.model.predict(np.zeros((1, 3, size, size), np.uint8))  # warm-up: the first call allocates
        ended = ""
        try:
            prefix: list[CameraMessage] = []
            for msg in self.source.messages():
                if isinstance(msg, MotionMessage):
                    self.motion.add(msg)
                    self._flush(final=False)
                    continue
                if isinstance(msg, LocalisationMessage):
                    self.loc.add(msg)
                    continue
                self.camera_messages += 1
                if self.crop is None:
                    self._check_contract(msg)
                if self.clock is None:
                    prefix.append(msg)
                    if len(prefix) >= PREFIX_FRAMES:
                        self.clock = camera_clock([m.frame for m in prefix], video=False)
                        for m in prefix:
                            self._push(m)
                        prefix = []
                else:
                    self._push(msg)
                self._flush(final=False)
            if self.clock is None and prefix:
                self.clock = camera_clock([m.frame for m in prefix], video=False)
                for m in prefix:
                    self._push(m)
            self.pending.extend(self.sampler.finish())
            self._flush(final=True)
        except KeyboardInterrupt:
            ended = "interrupted"
        except SourceError as err:
            if not self.frames:  # nothing to keep: the source is unreadable
                self._abort()
                raise
            self.read_error = f"{err.thing}: {err.problem} (after {self.camera_messages} camera messages)"
            ended = "damaged"
        except BaseException:
            self._abort()
            raise
        ended = ended or str(getattr(self.source, "ended", "")) or "end"
        if not self.camera_messages and ended != "interrupted":  # an empty or 6-byte file is no log: say so
            self._abort()
            where = getattr(self.source, "path", self.source.name)
            nbytes = f"{where.stat().st_size:,} bytes, " if isinstance(where, Path) and where.is_file() else ""
            raise SourceError(where, f"no camera message in it ({nbytes}stream ended: {ended}); too short or not a log",
                              "pass a recorded log (.bag, ROS2 bag folder, .mcap) with a camera topic")
        return self._close(ended)

    def _abort(self) -> None:
        """The run failed before it had anything: sinks drop what they started (no half-written file stays)."""
        for sink in self.sinks:
            abort = getattr(sink, "abort", None)
            if abort is not None:
                abort()

    def _check_contract(self, msg: CameraMessage) -> None:
        try:
            full = decode_frame(msg.frame, 1)
        except CorruptImageError:
            return  # the next frame that decodes is checked
        self.crop = resolve_source_crop(self.model.contract, full, self.source.name)
        self.camera_topic = msg.topic

    def _push(self, msg: CameraMessage) -> None:
        assert self.clock is not None
        stamp = self.clock.stamp(msg.frame.log_time_ns, msg.frame.header_stamp_ns)
        self.newest_stamp = max(self.newest_stamp, stamp)
        self.pending.extend(self.sampler.push(stamp, msg))

    def _flush(self, final: bool) -> None:
        wait_ns = int(self.options.max_wait_s * 1e9)
        while self.pending:
            s = self.pending[0]
            newest = self.motion.newest_log_ns
            shift = self.clock.base.offset_ns if self.clock is not None and self.clock.base.kind == "header" else 0
            ready = final or (newest is not None and newest - shift >= s.stamp_ns) or \
                self.newest_stamp - s.stamp_ns >= wait_ns
            if not ready:
                return
            self.pending.popleft()
            self._process(s)

    # --- one sample ---------------------------------------------------------------------------------------------

    def _process(self, s: Sampled[CameraMessage]) -> None:
        assert self.clock is not None
        raw = s.item.frame
        if self.crop is None:
            self.undecodable += 1
            return
        crop = self.crop
        t0 = time.perf_counter()
        reduce = crop.reduce_for(raw.encoding)
        try:
            img = decode_frame(raw, reduce)
        except CorruptImageError:
            img = None
        if img is None or img.ndim != 3 or abs(img.shape[1] * reduce - crop.width) >= reduce:
            self.undecodable += 1
            return
        t1 = time.perf_counter()
        view = crop.apply(img)
        x = self._model_input(view)
        t2 = time.perf_counter()
        p_go = float(self.model.predict(x)[0])
        t3 = time.perf_counter()
        speed, px, py, yaw = self.motion.at(s.stamp_ns, self.clock, reverse=crop.lens == "back")
        if self.pose_frame is None:
            self.pose_frame = "odom" if self.loc.decide() == "odometry" else "map"
        if self.pose_frame == "map":
            clock = self.clock
            px, py, yaw = self.loc.map_pose(s.stamp_ns, clock, px, py, yaw,
                                            lambda t: self.motion.at(t, clock, reverse=False)[1:],
                                            self.motion.newest_log_ns)
        yaw = yaw + LENS_HEADING.get(crop.lens, 0.0) if math.isfinite(yaw) else yaw
        go = self.map.update(px, py, yaw, p_go)
        t4 = time.perf_counter()
        fid = f"{self.source.name}:{s.stamp_ns}:{crop.lens}"
        pred = LivePrediction(fid, s.slot, s.stamp_ns, raw.log_time_ns, px, py, yaw, speed, p_go, go,
                              self.model.calibrated, s.item.read_s + (t1 - t0), t2 - t1, t3 - t2, t4 - t3, view)
        self.frames += 1
        self.go += go
        self.without_pose += not (math.isfinite(px) and math.isfinite(py) and math.isfinite(yaw))
        self.latencies.append(pred.latency_s)
        self.last_stamp = s.stamp_ns
        for sink in self.sinks:
            sink.prediction(pred)
        self.on_prediction(pred)
        self._check_chance(self.watch.add(s.slot, speed, go))
        self._calibrate(s.slot, speed, view, fid)
        if self.last_map_ns is None:
            self.last_map_ns = s.stamp_ns
        elif s.stamp_ns - self.last_map_ns >= self.options.map_every_s * 1e9:
            self._render(s.stamp_ns, final=False)

    def _check_chance(self, line: str | None) -> None:
        if line is not None and self.chance_warning is None:
            self.chance_warning = line
            self._event(f"WARNING: {line}")

    def _model_input(self, view: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        size = self.model.contract.image_size
        if view.shape[0] != size:
            view = self._resize(view, size)
        return np.ascontiguousarray(view.transpose(2, 0, 1)[None])

    def _calibrate(self, slot: int, speed: float, view: npt.NDArray[np.uint8], fid: str) -> None:
        if not self.model.calibrates_online or self.model.calibrated:
            return
        c = self.model.contract
        self.window.append((slot, speed, view, fid))
        want = slot - c.future
        slots = np.array([w[0] for w in self.window], np.int64)
        if want not in slots or slots[0] > want - c.past:
            return
        flags = auto_labels(slots, np.array([w[1] for w in self.window]), v_th=c.v_th, past=c.past,
                            future=c.future)
        k = int(np.flatnonzero(slots == want)[0])
        if flags[k] and self.model.offer_positive(self.window[k][2], self.window[k][3]):
            self._event(f"calibrated on this building: {self.model.describe_calibration()}, at sample {slot} "
                        f"(after {self.frames} frames classified)")

    def _render(self, stamp_ns: int, final: bool) -> None:
        cm = self.map.costmap()
        self.last_map_ns = stamp_ns
        if cm is None:
            return
        self.renders += 1
        for sink in self.sinks:
            sink.costmap(cm, stamp_ns, final)

    def _close(self, ended: str) -> LiveSummary:
        self._render(self.last_stamp, final=True)
        self._check_chance(self.watch.finish())
        warnings = [*([self.chance_warning] if self.chance_warning else []), *getattr(self.source, "warnings", []),
                    *sorted(self.motion.notes)[:5]]
        if self.read_error:
            warnings.append(f"the stream broke off: {self.read_error}; kept what came before")
        report = self.sampler.report()
        if self.without_pose:
            what = "odometry and localisation" if self.pose_frame == "map" else "odometry"
            unsure = (f" ({self.loc.unsure_left_out} of them unsure too long)" if self.loc.unsure_left_out
                      else "")
            warnings.append(f"{self.without_pose} of {self.frames} frames had no {what} at their time{unsure}: "
                            "classified, not on the costmap")
        if self.loc.unconverted:
            warnings.append(f"{self.loc.unconverted} {self.loc.amcl_topic} poses had no odometry at their time: "
                            "not used")
        if self.undecodable:
            warnings.append(f"{self.undecodable} sampled frames could not be decoded: skipped")
        if report.late:
            warnings.append(f"{report.late} camera messages arrived too far out of order and were skipped")
        c = self.model.contract
        if report.sample_hz and report.sample_hz < c.sample_rate_hz * 0.99:
            warnings.append(f"the camera runs at {report.camera_hz:.2f} Hz, below the model's sample rate "
                            f"{c.sample_rate_hz:g} Hz: every frame is a sample ({report.sample_hz:.2f} Hz)")
        summary = LiveSummary(
            source=self.source.name, camera_topic=self.camera_topic, motion_topic=self.motion.topic,
            camera_messages=self.camera_messages, motion_messages=self.motion.count, frames=self.frames,
            go=self.go, without_pose=self.without_pose, undecodable=self.undecodable, ended=ended,
            calibration=self.model.describe_calibration(),
            sampling={"camera_hz": report.camera_hz, "sample_hz": report.sample_hz, "mode": report.mode,
                      "late": report.late, "duplicates": report.duplicates,
                      "time_base": self.clock.base.kind if self.clock else ""},
            latency_ms=_percentiles(self.latencies), map_writes=self.renders, warnings=tuple(warnings),
            pose_frame=self.pose_frame or "odom", pose_source=self.loc.chosen or "odometry",
            poses=self.loc.describe())
        for sink in self.sinks:
            sink.close(summary)
        return summary


def describe_summary(summary: LiveSummary) -> list[str]:
    """The lines a user reads at the end of a live run."""
    lat = summary.latency_ms
    s = summary.sampling
    lines = [f"{summary.source}: {summary.camera_messages} camera and {summary.motion_messages} odometry messages "
             f"({summary.camera_topic or 'no camera'}, {summary.motion_topic or 'no odometry'}); stream ended: "
             f"{summary.ended}",
             f"{summary.frames} frames classified at {s.get('sample_hz', 0):.2f} Hz ({s.get('mode')}, camera "
             f"{s.get('camera_hz', 0):.2f} Hz): {summary.go} GO, {summary.frames - summary.go} NO GO",
             f"latency per frame (read, crop, classify, map): p50 {lat['p50']:.1f} ms, p95 {lat['p95']:.1f} ms, "
             f"max {lat['max']:.1f} ms",
             f"calibration: {summary.calibration}",
             summary.poses]
    lines += [f"warning: {w}" for w in summary.warnings]
    return lines


def run_live(source: LiveSource, model: LiveModel, sinks: Sequence[LiveSink], options: LiveOptions | None = None,
             **hooks: Any) -> LiveSummary:
    """:class:`LiveRunner` in one call."""
    return LiveRunner(source, model, sinks, options, **hooks).run()
