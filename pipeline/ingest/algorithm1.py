"""Algorithm 1 of GONet: automatic positive labels from the robot's own motion.

Over the sampled sequence (one slot per grid instant, 3 fps by default), frame ``i`` is *positive* iff the
signed forward speed exceeds ``v_th`` at every slot ``j`` in ``[i - past, i + future]``. Everything else is
*unlabeled* (a candidate for hand labelling), in particular a frame whose window

- reaches before the first or after the last slot of the recording,
- contains a sampling gap (a slot without a frame),
- contains an unknown speed (NaN: outside the odometry or across an odometry gap), or
- contains a reversing or slow frame (reversing is negative speed, so never GO).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

POSITIVE = "positive"
UNLABELED = "unlabeled"


def auto_labels(
    slots: npt.ArrayLike, speeds: npt.ArrayLike, *, v_th: float, past: int, future: int,
    n_slots: int | None = None,
) -> npt.NDArray[np.bool_]:
    """Algorithm 1 over sampled frames.

    Args:
        slots: Slot index of each sampled frame (strictly increasing, >= 0); missing slots are sampling gaps.
        speeds: Signed forward speed (m/s) of each sampled frame; NaN when unknown.
        v_th: Speed threshold (m/s), > 0.
        past: Slots before ``i`` that must also be fast, >= 0.
        future: Slots after ``i`` that must also be fast, >= 0.
        n_slots: Number of slots of the recording (default: last slot + 1).

    Returns:
        A boolean array, True where the frame is positive.
    """
    if v_th <= 0 or past < 0 or future < 0:
        raise ValueError("v_th must be > 0 and past/future >= 0")
    s = np.asarray(slots, dtype=np.int64)
    v = np.asarray(speeds, dtype=np.float64)
    if s.shape != v.shape or s.ndim != 1:
        raise ValueError("slots and speeds must be 1-D arrays of one length")
    if s.size == 0:
        return np.zeros(0, dtype=bool)
    if np.any(np.diff(s) <= 0) or s[0] < 0:
        raise ValueError("slots must be strictly increasing and >= 0")
    total = int(s[-1]) + 1 if n_slots is None else int(n_slots)
    fast = np.zeros(total, dtype=bool)
    with np.errstate(invalid="ignore"):
        fast[s] = np.isfinite(v) & (v > v_th)
    # cumulative count of fast slots: a window is all-fast iff its count equals its length
    csum = np.concatenate(([0], np.cumsum(fast, dtype=np.int64)))
    lo, hi = s - past, s + future
    inside = (lo >= 0) & (hi <= total - 1)
    out = np.zeros(s.size, dtype=bool)
    idx = np.nonzero(inside)[0]
    out[idx] = (csum[hi[idx] + 1] - csum[lo[idx]]) == past + future + 1
    return out


def gap_broken(
    slots: npt.ArrayLike, speeds: npt.ArrayLike, *, v_th: float, past: int, future: int, n_slots: int | None = None,
) -> int:
    """How many frames are not positive only because their window holds a sampling gap.

    Those windows lie inside the recording and every frame present in them is fast; a gap (a slot without a
    frame) is all that keeps them from Algorithm 1's GO. Same arguments as :func:`auto_labels`.
    """
    s = np.asarray(slots, dtype=np.int64)
    v = np.asarray(speeds, dtype=np.float64)
    if s.size == 0:
        return 0
    total = int(s[-1]) + 1 if n_slots is None else int(n_slots)
    present = np.zeros(total, dtype=bool)
    slow = np.zeros(total, dtype=bool)
    present[s] = True
    with np.errstate(invalid="ignore"):
        slow[s] = ~(np.isfinite(v) & (v > v_th))
    c_present = np.concatenate(([0], np.cumsum(present, dtype=np.int64)))
    c_slow = np.concatenate(([0], np.cumsum(slow, dtype=np.int64)))
    lo, hi = s - past, s + future
    inside = (lo >= 0) & (hi <= total - 1)
    idx = np.nonzero(inside)[0]
    n_present = c_present[hi[idx] + 1] - c_present[lo[idx]]
    n_slow = c_slow[hi[idx] + 1] - c_slow[lo[idx]]
    return int(((n_present < past + future + 1) & (n_slow == 0)).sum())
