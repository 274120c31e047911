"""The progress rule of a split, one for ``gonogo-data status`` and the labelling app.

Progress is counted on the primary annotator's current labels of the split's evaluation frames: GO, NO GO and
unsure; the candidates still to label (queue frames the primary has not labelled); the auto-positives a label
rejects (:data:`pipeline.curation.sets.REJECTING`); and Cohen's kappa against the other annotator with the largest
overlap. Both callers pass what they already hold (the app its cached sets, ``status`` what it read), so the rule
costs a walk over the labels, not over the dataset.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Collection, Container, Iterable, Mapping
from dataclasses import dataclass

from pipeline.curation.sets import REJECTING
from pipeline.labels.agreement import agreement
from pipeline.labels.store import LabelEvent


@dataclass(frozen=True)
class LabelTally:
    """A split's labels as ``status`` and the app count them."""

    hand_go: int
    hand_no_go: int
    unsure: int
    candidates_remaining: int
    kappa: float | None
    kappa_with: str | None
    overlap: int


def labels_by_annotator(current: Iterable[LabelEvent], ids: Container[str]) -> dict[str, dict[str, str]]:
    """Annotator -> frame_id -> current label, for the frames in ``ids``."""
    by: dict[str, dict[str, str]] = {}
    for e in current:
        if e.frame_id in ids:
            by.setdefault(e.annotator, {})[e.frame_id] = e.label
    return by


def rejected_positives(labels: Mapping[str, str], positives: Container[str]) -> int:
    """Auto-positives the primary annotator's labels take out of the positive set."""
    return sum(1 for f, lab in labels.items() if lab in REJECTING and f in positives)


def tally(primary: str | None, labels: Mapping[str, str], by_annotator: Mapping[str, Mapping[str, str]],
          queue: Collection[str]) -> LabelTally:
    """Count ``primary``'s ``labels`` against the candidate ``queue`` (a set: no frame twice) and the others."""
    kappa, kappa_with, overlap = None, None, 0
    if primary is not None:
        for other, theirs in sorted(by_annotator.items()):
            if other == primary:
                continue
            agr = agreement(primary, labels, other, theirs)
            if agr.overlap > overlap:
                overlap, kappa, kappa_with = agr.overlap, agr.kappa, other
    counts = Counter(labels.values())
    remaining = len(queue) - sum(1 for f in labels if f in queue)
    return LabelTally(counts["go"], counts["no_go"], counts["unsure"], remaining, kappa, kappa_with, overlap)
