"""What every view of the labelling app shares: the per-run context, session state, queues and the key guard."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import streamlit as st

from labeling_app import data
from labeling_app.options import AppOptions
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout

LABEL_TEXT = {"go": "GO", "no_go": "NO GO", "unsure": "unsure", "retract": "retracted"}
QUEUE_TITLES = {"candidates": "Negative candidates", "positives": "Review auto-positives",
                "overlap": "Double annotation"}


@dataclass(frozen=True)
class Ctx:
    """Everything a view needs, resolved once per run."""

    opts: AppOptions
    layout: DatasetLayout
    root: str
    manifest: data.Manifest
    split: data.SplitView
    store: LabelStore
    images: data.ImageCache
    index: data.SplitIndex
    annotator: str


def init_state(opts: AppOptions) -> None:
    ss = st.session_state
    ss.setdefault("view", "Label")
    ss.setdefault("label_view", opts.label_view)
    ss.setdefault("split", opts.split)
    ss.setdefault("queue_kind", opts.queue)
    ss.setdefault("positions", {})
    ss.setdefault("review_pos", 0)
    ss.setdefault("flash", None)
    ss.setdefault("flash_error", None)
    ss.setdefault("grid_marks", {})
    ss.setdefault("grid_pages", [])


def flash(text: str | None = None, error: str | None = None) -> None:
    """What the last key did (Markdown: data strings in it must be escaped by the caller)."""
    st.session_state.flash = text
    st.session_state.flash_error = error


def queue_name(split: str, kind: str) -> str:
    return f"{split}/{kind}"


def queue_ids(ctx: Ctx, split: str, kind: str, mine: dict[str, Any]) -> Sequence[str]:
    """The frames of a queue for this annotator, in labelling order."""
    if kind == "overlap":
        # the library's queue drops frames as this annotator labels them; keep them on screen (for Left and undo)
        # (the library call reads the frame manifest: refresh only when every frame shown so far is labelled)
        key = f"overlap_list_{split}_{ctx.annotator}"
        shown: list[str] = list(st.session_state.get(key, []))
        if not shown or all(f in mine for f in shown):
            seen = set(shown)
            fresh = data.overlap_ids(ctx.layout, split, ctx.annotator, ctx.opts.overlap_size, ctx.opts.overlap_seed)
            shown += [f for f in fresh if f not in seen]
            st.session_state[key] = shown
        return shown
    order = data.load_queue(ctx.root, split, kind, data.file_signature(data.queue_file(ctx.layout, split, kind)))
    if kind == "positives":
        return data.positives_review_queue(order, ctx.split.target_positives, mine)
    return order  # the cached tuple itself: a ranked queue holds every unlabelled frame of the split


def next_unlabelled(queue: Sequence[str], mine: dict[str, Any], start: int) -> int:
    """First index at or after ``start`` this annotator has not labelled, wrapping round; ``len(queue)`` if none."""
    for i in range(max(start, 0), len(queue)):
        if queue[i] not in mine:
            return i
    for i in range(min(start, len(queue))):
        if queue[i] not in mine:
            return i
    return len(queue)


def mark_shown(frame_id: str) -> None:
    """Remember when a frame's (or page's) view was fully sent (for the double-press guard); call at the end of a
    run.

    A key pressed while the browser is still busy with the previous key is delivered as soon as the new page is
    in, so it arrives right after this moment; a person who looked at the frame presses much later.
    """
    if st.session_state.get("shown", (None, 0.0))[0] != frame_id:
        st.session_state.shown = (frame_id, time.monotonic())


def too_soon(ctx: Ctx, frame_id: str) -> bool:
    """True (and a message) when a label key came sooner after its frame appeared than a person can look.

    Two presses in quick succession would otherwise label the next frame before it was ever seen. The limit is
    ``--min-view-ms`` (default 300 ms; 0 turns the guard off).
    """
    shown_id, at = st.session_state.get("shown", (None, 0.0))
    waited = time.monotonic() - at
    if shown_id == frame_id and waited * 1000 < ctx.opts.min_view_ms:
        flash(f"Ignored a key pressed {waited * 1000:.0f} ms after this appeared (a double press?): "
              "look at it, then press again.")
        return True
    return False


def queue_order(ctx: Ctx, split: str, kind: str) -> tuple[str, ...]:
    return data.load_queue(ctx.root, split, kind, data.file_signature(data.queue_file(ctx.layout, split, kind)))


def labelled_in(queue: Sequence[str], mine: dict[str, Any]) -> int:
    """How many frames of ``queue`` this annotator has labelled (walks the labels, not the queue)."""
    inside = data.frozen(tuple(queue))
    return sum(1 for f in mine if f in inside)
