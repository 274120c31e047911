"""Frame images: lossless 128x128 RGB PNGs inside the dataset, loaded safely."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from pipeline.errors import DatasetError
from schemas.io import atomic_write_bytes
from schemas.layout import DatasetLayout

RGBImage = npt.NDArray[np.uint8]


def encode_png(rgb: RGBImage) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("PNG encoding failed")
    return bytes(buf.tobytes())


def write_png(path: Path, rgb: RGBImage) -> None:
    """Write an RGB image as PNG atomically."""
    atomic_write_bytes(path, encode_png(rgb))


def load_frame_image(layout: DatasetLayout, image_path: str, flipped: bool = False) -> RGBImage:
    """Load a frame's RGB image (mirrored for a flipped twin); never reads outside the dataset.

    Raises:
        DatasetError: the path escapes the dataset or the file is missing or unreadable.
    """
    path = layout.resolve(image_path)
    data = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if data is None:
        raise DatasetError(path, "image missing or unreadable", "re-run `gonogo-data ingest` for its recording")
    rgb: RGBImage = np.ascontiguousarray(cv2.cvtColor(data, cv2.COLOR_BGR2RGB), dtype=np.uint8)
    if flipped:
        rgb = np.ascontiguousarray(rgb[:, ::-1])
    return rgb
