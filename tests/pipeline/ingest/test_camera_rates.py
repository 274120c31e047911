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


def test_label_import_matches_within_half_the_recordings_own_sample_period(tmp_path: Path) -> None:
    """A 2.5 Hz camera is sampled at 2.5 Hz: a label 180 ms off a frame is within half its 400 ms period (it
    was beyond half of the 3 fps period, 167 ms, that import used to assume)."""
    from pipeline.labels.io import import_labels
    from pipeline.labels.store import LabelStore
    from schemas.layout import DatasetLayout

    write_log(tmp_path / "hall" / "slow.bag", "rosbag1", n_frames=60, fps=2.5, width=160, height=120)
    ds = tmp_path / "ds"
    assert run_ingest(tmp_path / "hall" / "slow.bag", "--dataset", ds).exit_code == 0
    rows = frames_of(ds)
    labels = tmp_path / "labels.csv"
    labels.write_text("recording,stamp_ns,label\n" + "".join(
        f"slow.bag,{rows[k]['stamp_ns'] + 180_000_000},no_go\n" for k in (3, 10, 20)) +
        f"slow.bag,{rows[-1]['stamp_ns'] + 210_000_000},no_go\n")  # past the last frame by over half a period
    report = import_labels(DatasetLayout(ds), labels, annotator="ann")
    assert report.matched == 3 and report.written == 3
    current = LabelStore(DatasetLayout(ds).labels_db).current_for("ann")
    assert set(current) == {rows[k]["frame_id"] for k in (3, 10, 20)}
