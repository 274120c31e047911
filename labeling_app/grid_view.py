"""The grid view: a page of thumbnails; mark the NO GO frames, commit the page, the rest are GO.

A click on a cell's button, or the cell's key (``1`` ... ``0``), marks the frame NO GO; again: unsure; again:
unmarked. The commit key writes the whole page in one transaction (the unmarked frames as GO), so every label of
the page is a committed event before the next page shows; undo takes the whole page back (it shows again, with
its marks). Marks not committed are only marks: closing the tab before the commit labels nothing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import streamlit as st

from labeling_app import data
from labeling_app.context import (
    LABEL_TEXT,
    QUEUE_TITLES,
    Ctx,
    flash,
    labelled_in,
    mark_shown,
    queue_name,
    too_soon,
)
from labeling_app.keys import shown
from labeling_app.panels import flash_ui, order_note, prefetch
from labeling_app.single_view import empty_queue_text, extend_ui, open_queue
from labeling_app.text import code, esc
from schemas.errors import GoNoGoError

COLUMNS = 5
THUMB_SCALE = 2  # 128 px thumbnails shown at 256 px (or the cell's width), nearest neighbour
NEXT_MARK = {None: "no_go", "no_go": "unsure", "unsure": None}


def page_of(queue: Sequence[str], mine: Mapping[str, object], size: int) -> list[str]:
    """The next page: the first ``size`` frames of the queue this annotator has not labelled."""
    out: list[str] = []
    for fid in queue:
        if fid not in mine:
            out.append(fid)
            if len(out) == size:
                break
    return out


def page_key(page: list[str]) -> str:
    return "page:" + (page[0] if page else "")


def toggle(frame_id: str) -> None:
    """Cell callback: unmarked -> NO GO -> unsure -> unmarked."""
    marks: dict[str, str] = st.session_state.grid_marks
    nxt = NEXT_MARK[marks.get(frame_id)]
    if nxt is None:
        marks.pop(frame_id, None)
    else:
        marks[frame_id] = nxt
    flash()


def commit_page(ctx: Ctx, page: list[str], split: str, kind: str) -> None:
    """Commit callback: the page's labels (unmarked frames GO) in one transaction."""
    if too_soon(ctx, page_key(page)):
        return
    marks: dict[str, str] = st.session_state.grid_marks
    items = [(fid, marks.get(fid, "go")) for fid in page]
    try:
        ctx.store.add_many(items, ctx.annotator, source="app", queue=queue_name(split, kind))
    except GoNoGoError as err:
        flash(error=f"Page NOT saved: {esc(err)}")
        return
    for fid in page:
        marks.pop(fid, None)
    counts = {lab: sum(1 for _, x in items if x == lab) for lab in ("go", "no_go", "unsure")}
    flash(f"Saved the page: {counts['go']} GO, {counts['no_go']} NO GO, {counts['unsure']} unsure.")


def undo_page(ctx: Ctx, split: str, kind: str) -> None:
    """Undo callback: retract the last committed page of this queue; it shows again with its marks."""
    try:
        undone = ctx.store.undo_last_batch(ctx.annotator, queue_name(split, kind))
    except GoNoGoError as err:
        flash(error=f"Undo failed: {esc(err)}")
        return
    if not undone:
        flash("Nothing to undo in this queue.")
        return
    marks: dict[str, str] = st.session_state.grid_marks
    for ev in undone:
        if ev.label in ("no_go", "unsure"):
            marks[ev.frame_id] = ev.label
    what = "page" if len(undone) > 1 else f"label of {code(undone[0].frame_id)}"
    flash(f"Undid the last {what} ({len(undone)} label{'s' if len(undone) != 1 else ''}): mark and commit again.")


def cell_ui(ctx: Ctx, i: int, frame_id: str, key: str) -> bool:
    """One thumbnail with its button; False when the frame cannot be shown (the page cannot be committed)."""
    mark = st.session_state.grid_marks.get(frame_id)
    info = data.frame_info(ctx.manifest, frame_id)
    res = ctx.images.get(info.image_path) if info is not None else data.ImageResult(None, "not in the manifest")
    with st.container(key=f"gcell_{i}_{mark or 'go'}", border=True):
        if res.png is None:
            st.error(f"{code(frame_id)}: {esc(res.error)}")
        else:
            rec = info.recording if info is not None else None
            st.image(res.png, width=res.width(THUMB_SCALE), alt=frame_id,
                     caption=f"{esc(rec.name if rec else frame_id)} · t {info.t_rel_s:.1f} s" if info else None)
        st.button(LABEL_TEXT[mark] if mark else "GO", key=f"gbtn_{i}", shortcut=key, on_click=toggle,
                  args=(frame_id,), width="stretch", type="primary" if mark else "secondary",
                  help=f"{frame_id}: click or press {shown(key)} to mark NO GO, again unsure, again unmarked")
    return res.png is not None


@st.fragment
def grid_ui(ctx: Ctx) -> None:
    """The grid loop: only this fragment reruns on a click or key."""
    split, kind = st.session_state.split, st.session_state.queue_kind
    keys = ctx.opts.keys
    opened = open_queue(ctx, split, kind)
    if opened is None:
        return
    mine, queue = opened
    cells = keys.cells
    page = page_of(queue, mine, len(cells))
    done = labelled_in(queue, mine)
    st.markdown(f"#### Grid · {QUEUE_TITLES[kind]} · {split} · you ({esc(ctx.annotator)}) labelled {done} of "
                f"{len(queue)}")
    if kind == "candidates":
        st.caption(order_note(ctx, split))
    flash_ui()
    if not page:
        if not queue:
            st.info(empty_queue_text(kind, split))
        else:
            st.success(f"You have labelled every frame of this queue ({len(queue)}): review them in **Review**, "
                       "undo the last page, or pick another queue in the sidebar.")
        if kind == "candidates":
            extend_ui(ctx, split)
    ok = True
    for start in range(0, len(page), COLUMNS):
        for j, col in enumerate(st.columns(COLUMNS)):
            if start + j < len(page):
                with col:
                    ok &= cell_ui(ctx, start + j, page[start + j], cells[start + j])
    marked = sum(1 for f in page if f in st.session_state.grid_marks)
    c1, c2 = st.columns([3, 1])
    c1.button(f"Commit the page: {marked} marked, {len(page) - marked} GO", key="grid_commit",
              shortcut=keys["commit"], type="primary", width="stretch", disabled=not page or not ok,
              on_click=commit_page, args=(ctx, page, split, kind))
    c2.button("Undo the last page", key="grid_undo", shortcut=keys["undo"], width="stretch", on_click=undo_page,
              args=(ctx, split, kind))
    if page:
        mark_shown(page_key(page))
        on_page = set(page)
        nxt = page_of(queue, {**dict.fromkeys(on_page), **mine}, len(cells))
        prefetch(ctx, [page[-1], *nxt], 0, ahead=len(nxt))
