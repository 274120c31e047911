"""The one-by-one view: one frame large with its context; a key labels it and the next frame shows.

Every label is one committed event in ``labels.sqlite`` before the next frame is shown.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import streamlit as st

from labeling_app import data
from labeling_app.context import (
    LABEL_TEXT,
    QUEUE_TITLES,
    Ctx,
    flash,
    labelled_in,
    mark_shown,
    next_unlabelled,
    queue_ids,
    queue_name,
    too_soon,
)
from labeling_app.panels import (
    context_ui,
    flash_ui,
    frame_panel_ui,
    key_buttons_ui,
    order_note,
    prefetch,
    progress_ui,
    score_note,
)
from labeling_app.text import code, esc
from schemas.errors import GoNoGoError

EXTEND_STEP = 200


def commit_label(ctx: Ctx, frame_id: str, label: str, split: str, kind: str) -> None:
    """Button callback: write the label, then move to the next frame this annotator has not labelled."""
    qname = queue_name(split, kind)
    if too_soon(ctx, frame_id):
        return
    try:
        ctx.store.add(frame_id, label, ctx.annotator, source="app", queue=qname)
        mine = ctx.store.current_for(ctx.annotator)
        queue = queue_ids(ctx, split, kind, mine)
    except GoNoGoError as err:
        flash(error=f"Label NOT saved: {esc(err)}")
        return
    idx = queue.index(frame_id) if frame_id in queue else st.session_state.positions.get(qname, 0)
    st.session_state.positions[qname] = next_unlabelled(queue, mine, idx + 1)
    flash(f"Saved {LABEL_TEXT[label]} for {code(frame_id)}.")


def undo_label(ctx: Ctx, split: str, kind: str) -> None:
    """Button callback: retract this annotator's last label in the queue and show that frame again."""
    qname = queue_name(split, kind)
    try:
        undone = ctx.store.undo_last(ctx.annotator, queue=qname)
        queue = queue_ids(ctx, split, kind, ctx.store.current_for(ctx.annotator)) if undone else []
    except GoNoGoError as err:
        flash(error=f"Undo failed: {esc(err)}")
        return
    if undone is None:
        flash("Nothing to undo in this queue.")
        return
    if undone.frame_id in queue:
        st.session_state.positions[qname] = queue.index(undone.frame_id)
    flash(f"Undid {LABEL_TEXT.get(undone.label, undone.label)} for {code(undone.frame_id)}: label it again.")


def step(qname: str, delta: int, length: int) -> None:
    pos = st.session_state.positions.get(qname, 0)
    st.session_state.positions[qname] = min(max(pos + delta, 0), length)
    flash()


def primary_note(ctx: Ctx, split: str, kind: str) -> None:
    """Above the queue: the primary annotator (whose labels the sets use) when it is someone else."""
    progress = progress_ui(ctx, split)
    if progress and progress.primary and progress.primary != ctx.annotator and kind != "overlap":
        st.caption(f"{esc(progress.primary)} is the primary annotator of {split}: the sets use their labels; yours "
                   "here count for agreement. **Double annotation** shows you a seeded subset of their frames.")


def open_queue(ctx: Ctx, split: str, kind: str) -> tuple[dict[str, Any], Sequence[str]] | None:
    """The primary annotator's note, then this annotator's current labels and the queue's frame ids; ``None``
    (with the error shown) when the queue cannot be read."""
    primary_note(ctx, split, kind)
    try:
        mine = ctx.store.current_for(ctx.annotator)
        return mine, queue_ids(ctx, split, kind, mine)
    except GoNoGoError as err:
        st.error(f"**Cannot open the {QUEUE_TITLES[kind].lower()} queue of {split}.** {esc(err)}")
        return None


@st.fragment
def labeller_ui(ctx: Ctx) -> None:
    """The labelling loop: only this fragment reruns on a key press."""
    split, kind = st.session_state.split, st.session_state.queue_kind
    qname = queue_name(split, kind)
    opened = open_queue(ctx, split, kind)
    if opened is None:
        return
    mine, queue = opened
    positions = st.session_state.positions
    if qname not in positions:  # resume: first frame of the queue this annotator has not labelled
        positions[qname] = next_unlabelled(queue, mine, 0)
    pos = min(positions[qname], len(queue))
    done = labelled_in(queue, mine)
    st.markdown(f"#### {QUEUE_TITLES[kind]} · {split} · you ({esc(ctx.annotator)}) labelled {done} of {len(queue)}")
    if kind == "candidates":
        st.caption(order_note(ctx, split))
    flash_ui()
    frame_id = queue[pos] if pos < len(queue) else None
    shown = False
    if frame_id is None:
        if not queue:
            st.info(empty_queue_text(kind, split))
        else:
            st.success(f"You have labelled every frame of this queue ({len(queue)}). Go back with Left to check, "
                       "review them in **Review**, or pick another queue in the sidebar.")
        if kind == "candidates":
            extend_ui(ctx, split)
    else:
        ev = mine.get(frame_id)
        yours = f"your label: **{LABEL_TEXT[ev.label]}**" if ev else "not labelled by you yet"
        score = score_note(ctx, split, frame_id) if kind == "candidates" else ""
        shown = frame_panel_ui(ctx, frame_id, f"frame **{pos + 1}** of {len(queue)} · {yours}{score}") is not None
    key_buttons_ui(
        ctx, "lbl", frame_id is not None and shown,
        on_label=lambda label: commit_label(ctx, str(frame_id), label, split, kind),
        on_undo=lambda: undo_label(ctx, split, kind),
        on_prev=lambda: step(qname, -1, len(queue)), on_next=lambda: step(qname, +1, len(queue)),
        can_prev=pos > 0, can_next=pos < len(queue))
    if frame_id is not None:
        context_ui(ctx, frame_id)
        mark_shown(frame_id)
    prefetch(ctx, queue, pos)


def empty_queue_text(kind: str, split: str) -> str:
    if kind == "overlap":
        return ("No frames to double-annotate here: the double-annotation subset is drawn from the frames the "
                f"primary annotator of {split} labelled, and is shown to a second annotator.")
    return f"The {QUEUE_TITLES[kind].lower()} queue of {split} is empty."


def extend_ui(ctx: Ctx, split: str) -> None:
    if st.button(f"Add {EXTEND_STEP} more negative candidates to the {split} queue", key="extend"):
        try:
            added = data.extend_queue(ctx.layout, split, EXTEND_STEP)
        except GoNoGoError as err:
            st.error(esc(err))
            return
        flash(f"Added {added} candidates." if added else "No more unlabelled frames to add in this split.")
        st.rerun()
