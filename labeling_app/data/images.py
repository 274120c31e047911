"""Frame images for the page: a thread-safe LRU shared by every session with a one-thread prefetcher, and the
uncropped source frame read back from the original log on request.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import streamlit as st

from labeling_app.data.manifest import FrameInfo, Manifest, readonly
from labeling_app.data.speed_chart import render_trace
from pipeline.dataset.images import encode_png, load_frame_image
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout

IMAGE_CACHE_ENTRIES = 2048  # 128 px images (about 50 kB each with their PNG) and traces

PREFETCH_AHEAD = 4


def upscale(rgb: npt.NDArray[np.uint8], factor: int) -> npt.NDArray[np.uint8]:
    """Nearest-neighbour upscale: every pixel becomes a ``factor`` x ``factor`` block (no smoothing)."""
    if factor <= 1:
        return rgb
    out = np.repeat(np.repeat(rgb, factor, axis=0), factor, axis=1)
    return np.ascontiguousarray(out)


@dataclass(frozen=True)
class ImageResult:
    """A loaded image (its pixels and the PNG the page sends), or the reason it could not be shown."""

    image: npt.NDArray[np.uint8] | None
    error: str | None = None
    png: bytes | None = None  # the image as stored (128 px): the browser enlarges it, nearest neighbour

    def width(self, scale: int) -> int:
        """Display width in CSS pixels at ``scale``."""
        return int(self.image.shape[1]) * scale if self.image is not None else 0


class ImageCache:
    """A thread-safe LRU of frame images (pixels + PNG bytes) and speed traces, plus a one-thread prefetcher,
    shared by all sessions.

    The page sends each frame's 128 px PNG as it is and the browser enlarges it with ``image-rendering:
    pixelated`` (nearest neighbour): no per-key upscale or PNG encoding of a 512 px image on the server.
    """

    def __init__(self, root: Path, entries: int = IMAGE_CACHE_ENTRIES) -> None:
        self.layout = DatasetLayout(root)
        self.entries = entries
        self._lock = threading.Lock()
        self._items: OrderedDict[tuple[str, str], ImageResult] = OrderedDict()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gonogo-prefetch")

    def _cached(self, key: tuple[str, str]) -> ImageResult | None:
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
            return hit

    def _store(self, key: tuple[str, str], result: ImageResult) -> ImageResult:
        with self._lock:
            self._items[key] = result
            while len(self._items) > self.entries:
                self._items.popitem(last=False)
        return result

    def get(self, image_path: str) -> ImageResult:
        """The frame image at ``image_path`` (relative to the dataset; never outside it)."""
        key = ("image", image_path)
        hit = self._cached(key)
        if hit is not None:
            return hit
        try:
            img = readonly(load_frame_image(self.layout, image_path, flipped=False))
            result = ImageResult(img, None, encode_png(img))
        except GoNoGoError as err:
            result = ImageResult(None, str(err))
        return self._store(key, result)

    def trace(self, info: FrameInfo) -> bytes:
        """The speed trace of a frame as PNG (drawn once per frame)."""
        key = ("trace", info.frame_id)
        hit = self._cached(key)
        if hit is not None and hit.png is not None:
            return hit.png
        png = encode_png(render_trace(info.trace))
        self._store(key, ImageResult(None, None, png))
        return png

    def prefetch(self, paths: Sequence[str], traces: Sequence[FrameInfo] = ()) -> None:
        """Load images and draw traces in the background (errors are cached like results)."""
        with self._lock:
            todo = [p for p in paths if ("image", p) not in self._items]
            todo_traces = [i for i in traces if ("trace", i.frame_id) not in self._items]
        for p in todo:
            self._pool.submit(self.get, p)
        for info in todo_traces:
            self._pool.submit(self.trace, info)


@st.cache_resource(show_spinner=False, max_entries=4)
def image_cache(root: str, signature: tuple[tuple[str, int, int], ...]) -> ImageCache:
    """The shared image cache of one dataset version."""
    del signature
    return ImageCache(Path(root))


def source_candidates(path: str, dataset_root: Path) -> list[Path]:
    """Where a recording's log may be: its path as given at ingest (relative paths were relative to where ingest
    ran, so also try them next to the dataset)."""
    p = Path(path)
    if p.is_absolute():
        return [p]
    out: list[Path] = []
    for base in (Path.cwd(), dataset_root, dataset_root.parent):
        cand = base / p
        if cand not in out:
            out.append(cand)
    return out


def source_frame(m: Manifest, info: FrameInfo, dataset_root: Path | None = None) -> ImageResult:
    """The uncropped camera frame from the original log, when that log is still readable and unchanged.

    Only the log named in ``recordings.parquet`` is opened, only when the person asks, only through the pipeline's
    log readers (never as a plain file), and only after its content-derived id matches the recording's: a file
    that was replaced or edited since ingest is not shown.
    """
    from pipeline.readers import decode_frame, discover_sources, open_source, recording_identity

    rec = info.recording
    if rec is None:
        return ImageResult(None, f"{info.recording_id}: recording not in recordings.parquet")
    found = [p for p in source_candidates(rec.path, dataset_root or Path.cwd()) if p.exists()]
    if not found:
        return ImageResult(None, f"{rec.path}: source log not found (moved or deleted since ingest)")
    try:
        spec = None
        for src in found:
            specs, _ = discover_sources([src])
            if specs and recording_identity(specs[0]).recording_id == rec.recording_id:
                spec = specs[0]
                break
        if spec is None:
            return ImageResult(None, f"{found[0]}: the file changed since ingest (its content id differs)")
        src = spec.path
        with open_source(spec) as reader:
            for raw in reader.iter_camera(rec.camera_topic):
                if raw.index == info.source_index:
                    return ImageResult(np.ascontiguousarray(decode_frame(raw, source=src)))
                if raw.index > info.source_index:
                    break
    except GoNoGoError as err:
        return ImageResult(None, str(err))
    except (OSError, ValueError) as err:
        return ImageResult(None, f"{rec.path}: cannot read the source frame ({err})")
    return ImageResult(None, f"{rec.path}: camera message {info.source_index} not found")
