"""Near-duplicate frames: runs of near-identical views while the robot stands still.

A robot that stops in front of an obstacle keeps recording the same view; counted many times, that one view
weighs in a queue, a set and a figure as if it were many. :func:`near_duplicate_groups` is the one rule that
groups them, per recording, over the sampled sequence in slot order:

* a frame joins the group of the frame before it when the two are adjacent samples (no sampling gap), the robot
  is **still** at both (``|speed| <= STILL_MPS``, a known speed), and its image differs from the group's first
  frame (its **representative**) by at most ``PIXEL_TOLERANCE`` grey levels: the mean absolute difference over
  the pixels and channels of the two images reduced to ``THUMB`` x ``THUMB`` (area average), on 0-255;
* comparing with the representative, not with the previous frame, keeps a slow drift from chaining different
  views into one group.

Every frame's group is the ``sample_index`` of its representative (the ``view_group`` column of ``frames``; a
frame that starts its own group has ``view_group == sample_index``); its flipped twin carries the same value.
:func:`representatives` keeps one frame per group of a table of frames; ``gonogo-data split`` builds its queues
from those only and counts what it collapsed (``split.json``, ``status``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

STILL_MPS = 0.05  # the robot is still at or below this forward speed (m/s)
PIXEL_TOLERANCE = 3.0  # mean absolute difference of the thumbnails, grey levels of 0-255
THUMB = 32  # side of the thumbnails compared


def thumbnail(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    """An RGB image reduced to ``THUMB`` x ``THUMB`` by area averaging, as float32."""
    small = cv2.resize(image, (THUMB, THUMB), interpolation=cv2.INTER_AREA)
    return np.asarray(small, np.float32)


def image_distance(a: npt.NDArray[np.float32], b: npt.NDArray[np.float32]) -> float:
    """Mean absolute difference of two thumbnails (grey levels)."""
    return float(np.mean(np.abs(a - b)))


def near_duplicate_groups(slots: Sequence[int] | npt.NDArray[np.int64],
                          speeds: Sequence[float] | npt.NDArray[np.float64],
                          image: Callable[[int], npt.NDArray[np.uint8]], *, still_mps: float = STILL_MPS,
                          tolerance: float = PIXEL_TOLERANCE) -> npt.NDArray[np.int64]:
    """Each frame's group: the slot of its representative (see the module docstring).

    Args:
        slots: the frames' sample indices, strictly increasing (one recording).
        speeds: their forward speeds (m/s); NaN (unknown) is never still.
        image: the RGB image of frame ``k`` (called only for frames where the robot is still).
        still_mps: the robot is still at ``|speed| <=`` this.
        tolerance: the largest mean absolute thumbnail difference of a near-duplicate (grey levels).

    Returns:
        ``groups[k]``: the slot of frame ``k``'s representative (``slots[k]`` for a representative).
    """
    s = np.asarray(slots, np.int64)
    v = np.asarray(speeds, np.float64)
    groups = s.copy()
    still = np.isfinite(v) & (np.abs(v) <= still_mps)
    rep_thumb: npt.NDArray[np.float32] | None = None
    rep_slot = -1
    for k in range(s.size):
        if not still[k]:
            rep_thumb = None
            continue
        thumb = thumbnail(image(k))
        if (rep_thumb is not None and k > 0 and s[k] == s[k - 1] + 1 and still[k - 1]
                and image_distance(thumb, rep_thumb) <= tolerance):
            groups[k] = rep_slot
            continue
        rep_thumb, rep_slot = thumb, int(s[k])
    return groups


def representative_mask(frames: pa.Table) -> npt.NDArray[np.bool_]:
    """Which rows of a frames table represent their group (``view_group`` null or equal to ``sample_index``); a
    table without the columns (a dataset ingested before them) keeps every row."""
    if "view_group" not in frames.column_names or "sample_index" not in frames.column_names:
        return np.ones(frames.num_rows, bool)
    group = frames.column("view_group")
    same = pc.equal(pc.cast(group, pa.int64()), pc.cast(frames.column("sample_index"), pa.int64()))
    return np.asarray(pc.fill_null(same, True).to_numpy(zero_copy_only=False), bool)


def representatives(frames: pa.Table) -> tuple[pa.Table, int]:
    """The rows of ``frames`` that represent their group, and how many rows were collapsed into another."""
    keep = representative_mask(frames)
    return frames.filter(pa.array(keep, pa.bool_())), int((~keep).sum())


def distinct_views(frames: pa.Table) -> int:
    """How many distinct views (groups) the rows of ``frames`` hold (``recording_id`` + ``view_group``)."""
    if "view_group" not in frames.column_names:
        return int(frames.num_rows)
    rec: list[str] = frames.column("recording_id").to_pylist()
    grp: list[int | None] = frames.column("view_group").to_pylist()
    idx: list[int] = frames.column("sample_index").to_pylist()
    views: set[tuple[str, int]] = {(r, g if g is not None else i) for r, g, i in zip(rec, grp, idx, strict=True)}
    return len(views)
