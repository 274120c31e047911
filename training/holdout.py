"""The early-stopping hold-out of the FC layer (and of the baselines' linear probes), split by recording.

Neighbouring frames of one recording are near-duplicates, so a hold-out drawn frame by frame shares scenes
with the fit set and scores close to 1.0 whatever the fit. Here the hold-out is made of **whole recordings**:
a seeded choice whose frame count comes closest to ``fraction`` of the set, never every recording. Where the
set has one recording only, the hold-out is **one contiguous time block** of it (``fraction`` of its frames),
and every fit frame closer than ``guard_s`` seconds to the block is dropped, so that no fit frame is a
neighbour of a hold-out frame. Either way both classes must be left in the fit set (two frames each); among the
seeded candidates the first that also leaves both classes in the hold-out is taken.

Flipped twins are not rows of the labeled set: whoever adds them keeps each on its frame's side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from training.data import LabeledSet
from training.errors import TrainingDataError

IndexArray = npt.NDArray[np.int64]
CANDIDATES = 32  # seeded candidate hold-outs tried before giving up on one with both classes


@dataclass(frozen=True)
class HoldoutSplit:
    """Row indices of the labeled set: fit and hold-out, and how the hold-out was cut."""

    fit: IndexArray
    val: IndexArray
    method: str  # "recordings" (whole recordings) or "time block" (one recording, a guarded block)
    val_recordings: tuple[str, ...]  # the recordings the hold-out frames come from
    guard_s: float  # the guard of a time block (0 for whole recordings)
    dropped: int  # frames left out of both sides by the guard

    def describe(self) -> str:
        """One line for logs and model cards."""
        if self.method == "recordings":
            return (f"hold-out of {self.val.size} frames = whole recording(s) {', '.join(self.val_recordings)}; "
                    f"fit {self.fit.size} frames from the other recordings")
        return (f"hold-out of {self.val.size} frames = one contiguous time block of recording "
                f"{self.val_recordings[0]} (the only one); fit {self.fit.size} frames, {self.dropped} dropped by "
                f"a {self.guard_s:g} s guard on each side of the block")


def _classes_ok(go: npt.NDArray[np.bool_], idx: IndexArray, minimum: int) -> bool:
    return int(go[idx].sum()) >= minimum and int((~go[idx]).sum()) >= minimum


def _pick(candidates: list[HoldoutSplit], go: npt.NDArray[np.bool_], train: LabeledSet,
          what: str) -> HoldoutSplit:
    usable = [c for c in candidates if c.val.size and _classes_ok(go, c.fit, 2)]
    if not usable:
        raise TrainingDataError(f"sets/{train.split}/labeled.parquet",
                                f"no {what} leaves two GO and two NO GO frames to fit on",
                                "label more frames, add a recording, or lower fc.val_fraction / "
                                "fc.holdout_guard_s")
    both = [c for c in usable if _classes_ok(go, c.val, 1)]
    return (both or usable)[0]


def _by_recordings(train: LabeledSet, recs: list[str], fraction: float, seed: int) -> HoldoutSplit:
    rec_of = np.asarray(train.recording_ids)
    counts = {r: int((rec_of == r).sum()) for r in recs}
    target = fraction * len(train)
    rng = np.random.default_rng(seed)
    go = train.go.numpy()
    candidates: list[HoldoutSplit] = []
    seen: set[tuple[str, ...]] = set()
    for _ in range(CANDIDATES):
        chosen: list[str] = []
        n_val = 0
        for r in rng.permutation(recs).tolist():
            if len(chosen) == len(recs) - 1:
                break
            if not chosen or abs(n_val + counts[r] - target) < abs(n_val - target):
                chosen.append(r)
                n_val += counts[r]
        key = tuple(sorted(chosen))
        if key in seen:
            continue
        seen.add(key)
        in_val = np.isin(rec_of, key)
        candidates.append(HoldoutSplit(fit=np.flatnonzero(~in_val), val=np.flatnonzero(in_val),
                                       method="recordings", val_recordings=key, guard_s=0.0, dropped=0))
    return _pick(candidates, go, train, "choice of whole recordings")


def _by_time_block(train: LabeledSet, fraction: float, seed: int, guard_s: float) -> HoldoutSplit:
    n = len(train)
    order = np.argsort(np.asarray(train.stamps_ns, dtype=np.int64), kind="stable")
    stamps = np.asarray(train.stamps_ns, dtype=np.int64)[order]
    n_val = min(n - 1, max(1, round(fraction * n)))
    guard_ns = int(guard_s * 1e9)
    starts = np.unique(np.linspace(0, n - n_val, min(CANDIDATES, n - n_val + 1)).round().astype(np.int64))
    # the last block first (the end of the recording), then the other positions in a seeded order
    rest = np.random.default_rng(seed).permutation(starts[:-1]).tolist()
    go = train.go.numpy()
    candidates: list[HoldoutSplit] = []
    for start in [int(starts[-1]), *rest]:
        t0, t1 = stamps[start], stamps[start + n_val - 1]
        val = np.sort(order[start:start + n_val])
        outside = np.ones(n, dtype=bool)
        outside[start:start + n_val] = False
        far = (stamps <= t0 - guard_ns) | (stamps >= t1 + guard_ns)
        fit = np.sort(order[outside & far])
        candidates.append(HoldoutSplit(fit=fit, val=val, method="time block",
                                       val_recordings=(train.recording_ids[0],), guard_s=guard_s,
                                       dropped=int((outside & ~far).sum())))
    return _pick(candidates, go, train, f"time block with a {guard_s:g} s guard")


def holdout_split(train: LabeledSet, fraction: float, seed: int, guard_s: float = 30.0) -> HoldoutSplit:
    """Split the labeled set's rows into fit and hold-out by recording (see the module docstring).

    Args:
        train: the train split's labeled set.
        fraction: the share of frames the hold-out aims at.
        seed: seed of the choice.
        guard_s: with a single recording, the seconds of frames dropped on each side of the hold-out block.

    Raises:
        TrainingDataError: no candidate leaves two frames of each class to fit on.
    """
    recs = sorted(set(train.recording_ids))
    if len(recs) >= 2:
        return _by_recordings(train, recs, fraction, seed)
    return _by_time_block(train, fraction, seed, guard_s)
