"""Sampling camera frames at any camera rate, online.

A camera runs at its own steady period ``P`` with its own phase, whatever rate a lab chose (15 Hz, a throttled
3 Hz topic, 2.5 Hz), and its stamps jitter around that grid. The sampler works on the camera's *own* sequence:

1. **Rate and phase.** The first :data:`WARMUP_FRAMES` stamps (sorted) give a first estimate: the period whose
   placement of the stamps at their nearest indices puts no two at one index and fits a straight line of stamp
   against index best, among candidates within 25 % of the median step, each with the phase of its periodogram
   term (robust to jitter, drops and a first frame off its slot), refined by a least-squares fit.
   After that, a least-squares fit over the last :data:`FIT_WINDOW` placed frames follows the camera (a slowly
   drifting clock is followed; a pause that changes the phase is absorbed within the window).
2. **Camera index.** Every frame is placed at the index nearest to its stamp on the fitted line. A missing
   index is a dropped frame; two frames at one index keep the one nearer the index's instant (counted).
3. **Reordering.** Frames arrive in log order; stamps jittered by more than half a period arrive out of order.
   A bounded buffer of :data:`REORDER_FRAMES` frames releases them in stamp order; only a frame older than one
   already released is *late* (counted and skipped).
4. **Down to the target rate.** With ``r = camera rate / target fps``: when ``r < 1.5`` every camera index is a
   sample (*native*: the sample rate is the camera's own, e.g. 2.5 Hz); otherwise sample ``k`` is the present
   camera index nearest to ``phase + k r`` within half a sample period (*grid*: 3 fps from a 15 Hz camera is
   every 5th index; from 5 Hz it alternates 2 and 1). Sample 0 is the first frame's index, unless another
   offset fills more samples of the warm-up frames. A sample without a frame is a
   *sampling gap*: Algorithm 1 never reaches across it.

Algorithm 1 counts ``past``/``future`` in samples, so its window lasts ``(past + future + 1) / sample rate``
seconds: 3 s at 3 fps, 3.6 s at 2.5 Hz.

Only the chosen frame of each sample is handed on (to be decoded); everything else is dropped undecoded.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")

#: Stamps used for the first rate and phase estimate.
WARMUP_FRAMES = 48
#: Placed frames the running fit uses.
FIT_WINDOW = 400
#: Frames held to put jittered stamps back in order.
REORDER_FRAMES = 16
#: Below this ratio of camera rate to target rate, every camera frame is a sample.
NATIVE_BELOW = 1.5
#: Version of the sequence definition; part of every recording's ``params``, so a change re-ingests.
SAMPLING_VERSION = 2

NATIVE = "native"
GRID = "grid"


@dataclass(frozen=True)
class Sampled(Generic[T]):
    """The frame chosen for one sample: ``slot`` is its position in the sampled sequence."""

    slot: int
    stamp_ns: int
    item: T
    camera_index: int = 0


@dataclass(frozen=True)
class SamplingReport:
    """What the sampler measured and did (recorded per recording)."""

    camera_hz: float
    sample_hz: float
    mode: str
    camera_frames: int
    late: int
    duplicates: int
    missing_camera_frames: int


def estimate_period(stamps_ns: Iterable[int]) -> tuple[float, float]:
    """``(period_ns, phase_ns)`` of a camera from some of its stamps (see the module docstring, step 1).

    Each candidate period within 25 % of the median step (and within 2 % of the message count's rate) gets the
    phase of its periodogram term; each stamp goes to its nearest index; the candidate with the fewest two
    stamps at one index wins, then the one whose least-squares line of stamp against index leaves the smallest
    residual (a period that "closes" a run of dropped frames leaves a step, a wrong one a drift). A
    least-squares fit then refines it. Jitter below half a period, drops and a first frame off its slot leave
    it exact.

    Raises:
        ValueError: fewer than two distinct stamps.
    """
    t = np.sort(np.asarray(list(stamps_ns), np.int64))
    if t.size < 2 or t[-1] == t[0]:
        raise ValueError("need two distinct stamps")
    rel = (t - t[0]).astype(np.float64)
    steps = np.diff(rel)
    med = float(np.median(steps[steps > 0]))
    counted = rel[-1] / (rel.size - 1)  # exact when nothing was dropped
    cands = np.concatenate((med * np.linspace(0.75, 1.25, 1001), counted * np.linspace(0.98, 1.02, 201)))
    terms = np.exp(2j * np.pi * rel[None, :] / cands[:, None]).mean(axis=1)
    phase = np.angle(terms) / (2 * np.pi) * cands
    idx = np.round((rel[None, :] - phase[:, None]) / cands[:, None])
    collisions = (np.diff(idx, axis=1) == 0).sum(axis=1)
    dn = idx - idx.mean(axis=1, keepdims=True)
    dt = rel[None, :] - rel.mean()
    den = (dn * dn).sum(axis=1)
    slope = np.where(den > 0, (dn * dt).sum(axis=1) / np.where(den > 0, den, 1.0), cands)
    resid = dt - slope[:, None] * dn
    skips = idx[:, -1] - idx[:, 0] + 1 - (idx.shape[1] - collisions)
    # squared residuals in periods, a collision as bad as a residual of a whole period, a skipped index (a drop)
    # a tenth of that
    cost = (resid * resid).sum(axis=1) / (slope * slope) + collisions + 0.1 * skips
    best = int(np.argmin(cost))
    period, ph = float(cands[best]), float(phase[best])
    for _ in range(2):
        n = np.round((rel - ph) / period)
        if np.unique(n).size < 2:
            break
        slope, icpt = np.polyfit(n, rel, 1)
        period, ph = float(slope), float(icpt)
    return period, ph + float(t[0])


class _Fit:
    """A running least-squares line ``stamp = a + P * index`` over the last ``window`` points."""

    def __init__(self, period_ns: float, phase_ns: float, window: int, min_points: int) -> None:
        self.period, self.a = period_ns, phase_ns
        self.min_points = max(8, min(min_points, window))
        self.ref_t = phase_ns
        self.pts: deque[tuple[float, float]] = deque()
        self.window = window
        self.sn = self.st = self.snn = self.snt = 0.0

    def index_of(self, stamp_ns: int) -> tuple[int, float]:
        """Nearest index and the distance (ns) to its instant."""
        x = (stamp_ns - self.a) / self.period
        n = math.floor(x + 0.5)
        return n, abs(x - n) * self.period

    def add(self, n: int, stamp_ns: int) -> None:
        t = float(stamp_ns - self.ref_t)
        self.pts.append((float(n), t))
        self.sn += n
        self.st += t
        self.snn += n * n
        self.snt += n * t
        if len(self.pts) > self.window:
            on, ot = self.pts.popleft()
            self.sn -= on
            self.st -= ot
            self.snn -= on * on
            self.snt -= on * ot
        k = len(self.pts)
        den = k * self.snn - self.sn * self.sn
        if k >= self.min_points and den > 0:
            slope = (k * self.snt - self.sn * self.st) / den
            if 0.5 * self.period < slope < 2.0 * self.period:
                self.period = slope
                self.a = self.ref_t + (self.st - slope * self.sn) / k


class RateSampler(Generic[T]):
    """Online camera-rate-aware sampler (see the module docstring).

    Args:
        fps: Target sample rate (Hz), > 0.
    """

    def __init__(self, fps: float, *, warmup: int = WARMUP_FRAMES, reorder: int = REORDER_FRAMES) -> None:
        if not fps > 0:
            raise ValueError("fps must be > 0")
        self.fps = fps
        self.warmup_n = max(2, warmup)
        self.reorder_n = max(1, reorder)
        self.late = 0
        self.duplicates = 0
        self.frames = 0
        self._seq = itertools.count()
        self._warm: list[tuple[int, int, T]] = []
        self._heap: list[tuple[int, int, T]] = []
        self._released = -(2**63)
        self._fit: _Fit | None = None
        self._first_index: int | None = None
        self._last_index: int | None = None
        self._pending: tuple[int, int, T, float] | None = None  # (index, stamp, item, distance)
        self.ratio = 1.0
        self.mode = NATIVE
        self.phase = 0.0
        self._slot: int | None = None
        self._best: Sampled[T] | None = None
        self._best_dist = 0.0
        self._placed = 0

    # -- input ------------------------------------------------------------------------------------------

    def push(self, stamp_ns: int, item: T) -> list[Sampled[T]]:
        """Offer one frame (in arrival order); returns the samples it completed (often none)."""
        self.frames += 1
        if self._fit is None:
            self._warm.append((stamp_ns, next(self._seq), item))
            if len(self._warm) < self.warmup_n:
                return []
            return self._start()
        if stamp_ns < self._released:
            self.late += 1
            return []
        heapq.heappush(self._heap, (stamp_ns, next(self._seq), item))
        out: list[Sampled[T]] = []
        while len(self._heap) > self.reorder_n:
            s, _, it = heapq.heappop(self._heap)
            out.extend(self._place(s, it))
        return out

    def finish(self) -> list[Sampled[T]]:
        """Every remaining sample (call once after the last :meth:`push`)."""
        out: list[Sampled[T]] = []
        if self._fit is None:
            if not self._warm:
                return out
            out.extend(self._start())
        while self._heap:
            s, _, it = heapq.heappop(self._heap)
            out.extend(self._place(s, it))
        out.extend(self._flush_index())
        if self._best is not None:
            out.append(self._best)
            self._best = None
        return out

    def report(self) -> SamplingReport:
        """The measured camera rate, the sample rate and the counts, so far."""
        period = self._fit.period if self._fit is not None else 0.0
        cam_hz = 1e9 / period if period > 0 else 0.0
        span = (self._last_index - self._first_index + 1) if self._first_index is not None and \
            self._last_index is not None else 0
        return SamplingReport(cam_hz, cam_hz / self.ratio if self.ratio else 0.0, self.mode, self.frames, self.late,
                              self.duplicates, max(0, span - self._placed))

    # -- stages -----------------------------------------------------------------------------------------

    def _start(self) -> list[Sampled[T]]:
        warm = sorted(self._warm)
        self._warm = []
        stamps = [s for s, _, _ in warm]
        if len(set(stamps)) >= 2:
            period, phase = estimate_period(stamps)
        else:  # one frame (or one stamp): any period will do
            period, phase = 1e9 / self.fps, float(stamps[0])
        self._fit = _Fit(period, phase, FIT_WINDOW, len(warm))
        cam_hz = 1e9 / period
        self.ratio = cam_hz / self.fps
        if self.ratio < NATIVE_BELOW:
            self.mode, self.ratio = NATIVE, 1.0
        else:
            self.mode = GRID
            idx = sorted({self._fit.index_of(s)[0] for s in stamps})
            base = idx[0]
            best, best_fill = 0, -1
            for off in range(math.ceil(self.ratio)):  # most samples filled; the first offset on a tie
                fill = len({k for i in idx if (k := math.floor((i - base - off) / self.ratio + 0.5)) >= 0})
                if fill > best_fill:
                    best, best_fill = off, fill
            self.phase = base + best
        for s, seq, it in warm:
            heapq.heappush(self._heap, (s, seq, it))
        out: list[Sampled[T]] = []
        while len(self._heap) > self.reorder_n:
            s, _, it = heapq.heappop(self._heap)
            out.extend(self._place(s, it))
        return out

    def _place(self, stamp_ns: int, item: T) -> list[Sampled[T]]:
        """Put one frame (in stamp order) at its camera index."""
        assert self._fit is not None
        self._released = stamp_ns
        n, dist = self._fit.index_of(stamp_ns)
        if self._pending is not None:
            pn, _, _, pdist = self._pending
            if n <= pn:  # two frames at one index (or a step back): keep the nearer
                self.duplicates += 1
                if dist < pdist:
                    self._pending = (pn, stamp_ns, item, dist)
                return []
        out = self._flush_index()
        self._pending = (n, stamp_ns, item, dist)
        return out

    def _flush_index(self) -> list[Sampled[T]]:
        if self._pending is None:
            return []
        assert self._fit is not None
        n, stamp, item, _ = self._pending
        self._pending = None
        self._fit.add(n, stamp)
        self._placed += 1
        if self._first_index is None:
            self._first_index = n
            if self.mode == NATIVE:
                self.phase = float(n)
        self._last_index = n
        return self._offer(n, stamp, item)

    def _offer(self, n: int, stamp: int, item: T) -> list[Sampled[T]]:
        """Hand camera index ``n`` to the index-space sampler."""
        x = (n - self.phase) / self.ratio
        k = math.floor(x + 0.5)
        if k < 0:
            return []  # before the first sample's window (grid mode, the warm-up's phase)
        dist = abs(x - k)
        if self.mode == NATIVE:
            return [Sampled(k, stamp, item, n)]
        if self._slot is not None and k < self._slot:
            return []
        if self._slot == k:
            if dist < self._best_dist:
                self._best, self._best_dist = Sampled(k, stamp, item, n), dist
            return []
        closed = self._best
        self._slot, self._best, self._best_dist = k, Sampled(k, stamp, item, n), dist
        return [closed] if closed is not None else []


def sample_stream(stamps_items: Iterable[tuple[int, T]], fps: float) -> Iterator[Sampled[T]]:
    """Sample an iterable of ``(stamp_ns, item)`` in arrival order; yields one :class:`Sampled` per sample."""
    sampler: RateSampler[T] = RateSampler(fps)
    for stamp, item in stamps_items:
        yield from sampler.push(stamp, item)
    yield from sampler.finish()
