"""Data access of the labelling app: cached, read-only wrappers over the pipeline library.

The page never touches a file itself. Manifests are read once per dataset version and shared by every session
(``st.cache_resource``; the arrays are made read-only), queues are re-read only when their file changes, and every
label goes straight to the append-only :class:`pipeline.labels.store.LabelStore` (one SQLite transaction per key
press, committed before the next frame is shown). Images are loaded with
:func:`pipeline.dataset.images.load_frame_image`, which refuses any manifest path that leaves the dataset directory.

One module per job: :mod:`~labeling_app.data.signatures` (cache keys), :mod:`~labeling_app.data.manifest` (the
dataset, its frames and one frame's context), :mod:`~labeling_app.data.queues` (the split, its queues, the label
store), :mod:`~labeling_app.data.progress` (a split's progress, by the rule of ``gonogo-data status``),
:mod:`~labeling_app.data.images` (the image cache with its prefetcher, the source frame) and
:mod:`~labeling_app.data.speed_chart` (the speed chart). The page uses them through this package's names.
"""

from __future__ import annotations

from labeling_app.data.images import (
    IMAGE_CACHE_ENTRIES,
    PREFETCH_AHEAD,
    ImageCache,
    ImageResult,
    image_cache,
    source_candidates,
    source_frame,
    upscale,
)
from labeling_app.data.manifest import (
    NEIGHBOUR_SCALE,
    SCALE,
    TRACE_HALF_WIDTH,
    FrameInfo,
    Manifest,
    RecordingInfo,
    build_manifest,
    frame_info,
    image_path_of,
    load_manifest,
    open_layout,
)
from labeling_app.data.progress import SplitIndex, SplitProgress, frozen, split_index, split_progress
from labeling_app.data.queues import (
    SplitView,
    dataset_status_cached,
    extend_queue,
    get_store,
    load_queue,
    load_scores,
    load_split_view,
    overlap_ids,
    positives_review_queue,
    primary_of,
)
from labeling_app.data.signatures import (
    file_signature,
    labels_signature,
    manifest_signature,
    queue_file,
    sets_signature,
)
from labeling_app.data.speed_chart import TRACE_SIZE, SpeedTrace, render_trace

__all__ = [
    "IMAGE_CACHE_ENTRIES",
    "NEIGHBOUR_SCALE",
    "PREFETCH_AHEAD",
    "SCALE",
    "TRACE_HALF_WIDTH",
    "TRACE_SIZE",
    "FrameInfo",
    "ImageCache",
    "ImageResult",
    "Manifest",
    "RecordingInfo",
    "SpeedTrace",
    "SplitIndex",
    "SplitProgress",
    "SplitView",
    "build_manifest",
    "dataset_status_cached",
    "extend_queue",
    "file_signature",
    "frame_info",
    "frozen",
    "get_store",
    "image_cache",
    "image_path_of",
    "labels_signature",
    "load_manifest",
    "load_queue",
    "load_scores",
    "load_split_view",
    "manifest_signature",
    "open_layout",
    "overlap_ids",
    "positives_review_queue",
    "primary_of",
    "queue_file",
    "render_trace",
    "sets_signature",
    "source_candidates",
    "source_frame",
    "split_index",
    "split_progress",
    "upscale",
]
