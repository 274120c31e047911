from __future__ import annotations

from pathlib import Path

from pipeline.dataset.images import load_frame_image
from pipeline.dataset.manifest import read_frames, read_recordings
from tests.factories import make_dataset


def test_factory_writes_a_readable_dataset(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", frames_per_recording=30)
    frames = read_frames(ds.layout)
    assert frames.num_rows == 3 * 30 * 2
    assert read_recordings(ds.layout).num_rows == 3
    row = frames.slice(1, 1).to_pylist()[0]
    assert row["flipped"] and row["frame_id"].endswith(":flip")
    img = load_frame_image(ds.layout, row["image_path"], flipped=True)
    assert img.shape == (128, 128, 3)
    assert (img == load_frame_image(ds.layout, row["image_path"])[:, ::-1]).all()
