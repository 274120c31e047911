"""Hand labels survive a re-ingest that changes the sampled frames.

Frame ids derive from (recording id, stamp, lens), so most re-ingests keep every labelled frame. Some change the
sampled frames: another ``--fps``, a new sampling algorithm, a video's recording id that no longer hashes its
odometry file. Before such a recording is committed, every frame that holds a current hand label (any annotator)
and would disappear is *re-attached*: its label moves to the new frame nearest in time (the ``stamp_ns`` column,
on the recording's time base) within half the new sampling period, as one ``reattach`` event per label, with the
annotator, label and queue of the label it moves.

A label cannot be placed when no new frame lies within half a period, or when the nearest new frame already holds
another current label by the same annotator. Without ``--force`` such an ingest is refused before anything
changes; with it the ingest goes on and the labels stay in ``labels.sqlite`` unattached (counted in a warning).

Idempotent: a new frame that already holds the label being moved (a re-run after a kill between the events and
the commit) counts as placed and writes nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.labels.store import LabelEvent, LabelStore

#: Unplaced labels named in a refusal (the rest are counted).
SHOWN = 8


@dataclass(frozen=True)
class Move:
    """One label to move: its current event on the old frame and the new frame it goes to."""

    event: LabelEvent
    new_frame_id: str
    shift_ns: int


@dataclass(frozen=True)
class Unplaced:
    """A label that cannot be placed, and why."""

    event: LabelEvent
    reason: str


@dataclass(frozen=True)
class ReattachPlan:
    """What re-attaching the labels of a recording's vanishing frames would do."""

    moves: tuple[Move, ...]
    already: int  # labels already on their new frame (a resumed re-ingest)
    unplaced: tuple[Unplaced, ...]

    @property
    def needed(self) -> bool:
        return bool(self.moves or self.unplaced)

    def describe_unplaced(self) -> str:
        """The unplaced labels, the first :data:`SHOWN` named."""
        shown = "; ".join(f"{u.event.frame_id} ({u.event.label} by {u.event.annotator}: {u.reason})"
                          for u in self.unplaced[:SHOWN])
        more = f"; and {len(self.unplaced) - SHOWN} more" if len(self.unplaced) > SHOWN else ""
        return shown + more


def plan_reattach(store: LabelStore | None, old: Sequence[tuple[str, int]], new: Sequence[tuple[str, int]],
                  half_period_ns: int) -> ReattachPlan:
    """Plan the moves for the labelled frames of ``old`` that are not in ``new``.

    Args:
        store: the dataset's label store (None when the dataset has none: nothing to move).
        old: ``(unflipped frame_id, stamp_ns)`` of the frames the recording has now (all its old parts).
        new: the same for the frames it is about to have.
        half_period_ns: half the new sampling period.
    """
    if store is None or not old:
        return ReattachPlan((), 0, ())
    new_ids = {f for f, _ in new}
    old_stamp = dict(old)
    vanishing = {f for f in old_stamp if f not in new_ids}
    if not vanishing:
        return ReattachPlan((), 0, ())
    current = store.current()
    moving = [e for e in current if e.frame_id in vanishing]
    if not moving:
        return ReattachPlan((), 0, ())
    held = {(e.annotator, e.frame_id): e.label for e in current if e.frame_id in new_ids}
    order = sorted(new, key=lambda x: x[1])
    stamps = np.array([s for _, s in order], np.int64)
    ids = [f for f, _ in order]
    moves: list[Move] = []
    unplaced: list[Unplaced] = []
    already = 0
    taken: dict[tuple[str, str], str] = {}
    for e in moving:
        t = old_stamp[e.frame_id]
        if stamps.size == 0:
            unplaced.append(Unplaced(e, "the recording has no frames now"))
            continue
        k = int(np.searchsorted(stamps, t))
        near = [j for j in (k - 1, k) if 0 <= j < stamps.size]
        j = min(near, key=lambda j: (abs(int(stamps[j]) - t), j))
        shift = int(stamps[j]) - t
        if abs(shift) > half_period_ns:
            unplaced.append(Unplaced(e, f"no new frame within {half_period_ns / 1e6:.0f} ms "
                                        f"(nearest {abs(shift) / 1e6:.0f} ms away)"))
            continue
        target = ids[j]
        have = held.get((e.annotator, target)) or taken.get((e.annotator, target))
        if have == e.label:
            already += 1
        elif have is not None:
            unplaced.append(Unplaced(e, f"its nearest new frame {target} already holds {have} by {e.annotator}"))
        else:
            taken[(e.annotator, target)] = e.label
            moves.append(Move(e, target, shift))
    return ReattachPlan(tuple(moves), already, tuple(unplaced))


def apply_reattach(store: LabelStore, plan: ReattachPlan) -> int:
    """Write one ``reattach`` event per move (each annotator's in one transaction); returns how many."""
    by_who: dict[tuple[str, str | None], list[tuple[str, str]]] = {}
    for m in plan.moves:
        by_who.setdefault((m.event.annotator, m.event.queue), []).append((m.new_frame_id, m.event.label))
    n = 0
    for (who, queue), items in by_who.items():
        n += store.add_many(items, who, source="reattach", queue=queue)
    return n
