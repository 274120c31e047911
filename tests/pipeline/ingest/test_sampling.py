"""Sampling at any camera rate: the camera's own period and phase, nearest index, reorder buffer, down to fps."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.ingest.sampling import GRID, NATIVE, REORDER_FRAMES, RateSampler, estimate_period, sample_stream

S = 1_000_000_000
T0 = 1_700_000_000 * S


def _run(stamps: list[int], fps: float = 3.0) -> tuple[list[tuple[int, int]], RateSampler[int]]:
    sampler: RateSampler[int] = RateSampler(fps)
    out = []
    for i, t in enumerate(stamps):
        out += sampler.push(t, i)
    out += sampler.finish()
    return [(s.slot, s.item) for s in out], sampler


def _camera(hz: float, n: int, *, jitter_s: float = 0.0, seed: int = 0, drop: set[int] | None = None,
            first_off_s: float = 0.0) -> list[int]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / hz + rng.uniform(-jitter_s, jitter_s, n)
    t[0] += first_off_s
    return [T0 + round(x * S) for i, x in enumerate(t) if not drop or i not in drop]


@pytest.mark.parametrize(("hz", "mode", "sample_hz"), [
    (30, GRID, 3.0), (15, GRID, 3.0), (5, GRID, 3.0), (4, NATIVE, 4.0), (3.3, NATIVE, 3.3), (3, NATIVE, 3.0),
    (2.95, NATIVE, 2.95), (2.5, NATIVE, 2.5)])
def test_steady_camera_at_any_rate_samples_without_gaps(hz: float, mode: str, sample_hz: float) -> None:
    got, sampler = _run(_camera(hz, int(hz * 60)))
    slots = [k for k, _ in got]
    assert slots == list(range(len(slots)))  # no sampling gap anywhere
    report = sampler.report()
    assert report.mode == mode
    assert report.camera_hz == pytest.approx(hz, rel=1e-6)
    assert report.sample_hz == pytest.approx(sample_hz, rel=1e-6)
    assert len(slots) == pytest.approx(60 * sample_hz, abs=1.5)


def test_fifteen_hz_takes_every_fifth_frame() -> None:
    got, _ = _run(_camera(15, 31))
    assert got == [(k, 5 * k) for k in range(7)]


@pytest.mark.parametrize("seed", range(8))
def test_three_hz_with_120ms_jitter_keeps_every_frame(seed: int) -> None:
    got, sampler = _run(_camera(3, 300, jitter_s=0.12, seed=seed))
    assert got == [(k, k) for k in range(300)]  # jitter below half a period: each frame keeps its own index
    assert sampler.report().duplicates == 0 and sampler.report().camera_hz == pytest.approx(3, rel=2e-3)


def test_a_first_frame_140ms_off_is_jitter_not_a_new_phase() -> None:
    got, _ = _run(_camera(3, 200, first_off_s=0.14))
    assert got == [(k, k) for k in range(200)]
    got, _ = _run(_camera(2.95, 200, first_off_s=0.14, jitter_s=0.05, seed=4))
    assert got == [(k, k) for k in range(200)]


def test_dropped_frames_leave_a_gap_not_a_shift() -> None:
    got = dict(_run(_camera(3, 120, drop={40, 41, 90}))[0])
    assert 40 not in got and 41 not in got and 90 not in got
    assert all(got[k] == k - (2 if k > 41 else 0) - (1 if k > 90 else 0) for k in got)  # items are positions
    fast = dict(_run(_camera(15, 300, drop=set(range(60, 75))))[0])  # 1 s missing at 15 Hz: samples 12..14
    assert {12, 13, 14} - fast.keys() == {12, 13, 14} - {12} and 11 in fast and 15 in fast


def test_stamps_jittered_past_half_a_period_are_reordered_not_dropped() -> None:
    stamps = _camera(15, 600)
    rng = np.random.default_rng(2)
    arrival = sorted(range(len(stamps)), key=lambda i: stamps[i] + rng.uniform(-0.1, 0.1) * S)  # log order
    sampler: RateSampler[int] = RateSampler(3.0)
    out = []
    for i in arrival:
        out += sampler.push(stamps[i], i)
    out += sampler.finish()
    assert sampler.late == 0
    assert [(s.slot, s.item) for s in out] == [(k, 5 * k) for k in range(120)] + [(120, 599)]  # 599 is nearest


def test_a_clock_going_back_past_the_buffer_counts_late_frames() -> None:
    stamps = _camera(3, 100)
    stamps.insert(80, stamps[10])  # one message 70 frames back in time
    got, sampler = _run(stamps)
    assert sampler.late == 1 and len(got) == 100
    assert REORDER_FRAMES < 70


def test_estimate_period_is_robust_to_drops_and_jitter() -> None:
    period, phase = estimate_period(_camera(2.5, 48, jitter_s=0.15, seed=3, drop={5, 6, 20}))
    assert period == pytest.approx(S / 2.5, rel=0.01)
    assert abs(phase - T0) < 0.1 * S
    with pytest.raises(ValueError):
        estimate_period([T0, T0])


def test_bad_fps_is_refused_and_stream_helper_matches() -> None:
    with pytest.raises(ValueError):
        RateSampler(0.0)
    stamps = _camera(15, 31)
    assert [(s.slot, s.item) for s in sample_stream(((t, i) for i, t in enumerate(stamps)), 3.0)] == \
        [(k, 5 * k) for k in range(7)]
