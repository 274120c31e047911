"""The one progress rule of `status` and the app: the primary's labels, the queue left, rejections, kappa."""

from __future__ import annotations

from pipeline.curation.progress import labels_by_annotator, rejected_positives, tally
from pipeline.labels.store import LabelEvent


def _ev(frame: str, label: str, who: str) -> LabelEvent:
    return LabelEvent(0, frame, label, who, "2026-01-01T00:00:00+00:00", "app", None)


def test_tally_counts_the_primary_against_the_queue_and_the_best_overlapping_annotator() -> None:
    current = [_ev("a", "go", "ann"), _ev("b", "no_go", "ann"), _ev("c", "unsure", "ann"), _ev("x", "go", "ann"),
               _ev("a", "go", "bob"), _ev("b", "go", "bob"), _ev("a", "go", "cy")]
    by = labels_by_annotator(current, {"a", "b", "c"})
    assert set(by) == {"ann", "bob", "cy"} and "x" not in by["ann"]  # outside the split's frames
    t = tally("ann", by["ann"], by, {"b", "c", "d", "e"})
    assert (t.hand_go, t.hand_no_go, t.unsure, t.candidates_remaining) == (1, 1, 1, 2)
    assert t.kappa_with == "bob" and t.overlap == 2  # bob overlaps on a and b, cy on a only
    assert rejected_positives(by["ann"], {"a", "b", "c"}) == 2  # no_go and unsure reject an auto-positive
    none = tally(None, {}, by, {"b"})
    assert (none.kappa, none.kappa_with, none.overlap, none.candidates_remaining) == (None, None, 0, 1)
