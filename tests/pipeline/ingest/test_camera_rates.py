"""Real logs at other people's camera rates: a steady 0.6 m/s drive is GO almost everywhere, at any rate.

Before the camera-rate-aware sampling, a 2.5 Hz camera at a steady 0.6 m/s gave 0 of 141 positives, 2.95 Hz
lost 86 % and 3 Hz with +-120 ms of stamp jitter 7 %: the 3 fps grid counted every empty slot as a gap.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import frames_of, recordings_of, run_ingest

SECONDS = 40.0
CASES = {  # name: (camera Hz, write_log options, sampling mode, sample rate)
    "15hz": (15.0, {}, "grid", 3.0),
    "5hz": (5.0, {}, "grid", 3.0),
    "3.3hz": (3.3, {}, "native", 3.3),
    "3hz": (3.0, {}, "native", 3.0),
    "2.95hz": (2.95, {}, "native", 2.95),
    "2.5hz": (2.5, {}, "native", 2.5),
    "3hz-jitter-120ms": (3.0, {"jitter_s": 0.12, "seed": 5}, "native", 3.0),
    "3hz-first-frame-140ms-off": (3.0, {"first_frame_offset_s": 0.14}, "native", 3.0),
}


@pytest.mark.parametrize("name", list(CASES))
def test_steady_speed_at_any_camera_rate_is_positive_inside(tmp_path: Path, name: str) -> None:
    hz, extra, mode, sample_hz = CASES[name]
    fmt, fname = ("mcap", "run.mcap") if name == "5hz" else ("rosbag1", "run.bag")
    write_log(tmp_path / "hall" / fname, fmt, n_frames=int(SECONDS * hz), fps=hz, width=160, height=120,
              speed_profile=lambda _t: 0.6, **extra)  # type: ignore[arg-type]
    res = run_ingest(tmp_path / "hall" / fname, "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    rows = frames_of(tmp_path / "ds")
    slots = [r["sample_index"] for r in rows]
    assert slots == list(range(len(slots)))  # no sampling gap
    interior = [r for r in rows if 5 <= r["sample_index"] <= slots[-1] - 3]
    positive = sum(r["auto_label"] == "positive" for r in interior)
    assert positive >= 0.9 * len(interior), (positive, len(interior))
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["sampling_mode"] == mode
    assert rec["camera_hz"] == pytest.approx(hz, rel=5e-3)
    assert rec["sample_hz"] == pytest.approx(sample_hz, rel=5e-3)
    assert len(rows) == pytest.approx(SECONDS * sample_hz, abs=2)
    if hz < 3.0:
        assert f"the camera runs at {hz:.2f} Hz, below --fps 3" in res.stderr
