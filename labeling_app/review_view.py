"""The review and status views: every label so far (filter, step through, change), progress and agreement."""

from __future__ import annotations

from typing import Any

import pandas as pd
import streamlit as st

from labeling_app.context import LABEL_TEXT, Ctx, flash, mark_shown, too_soon
from labeling_app.panels import context_ui, flash_ui, frame_panel_ui, key_buttons_ui, progress_ui
from labeling_app.text import code, esc
from schemas.errors import GoNoGoError


def split_status(ctx: Ctx) -> dict[str, Any]:
    from labeling_app import data

    status = data.dataset_status_cached(ctx.root, data.labels_signature(ctx.layout),
                                        data.sets_signature(ctx.layout))
    return dict(status)


def review_rows(ctx: Ctx, labels: list[str], annotators: list[str], splits: list[str],
                disagreements_only: bool = False) -> list[dict[str, Any]]:
    """Current labels (one row per frame and annotator) that pass the filters, oldest first."""
    current = ctx.store.current()
    differ: set[str] = set()
    if disagreements_only:
        seen: dict[str, set[str]] = {}
        for ev in current:
            seen.setdefault(ev.frame_id, set()).add(ev.label)
        differ = {f for f, labs in seen.items() if len(labs) > 1}
    rows = []
    for ev in current:
        row = ctx.manifest.row(ev.frame_id)
        building = str(ctx.manifest.value("building", row)) if row is not None else "?"
        split = ctx.split.of_building(building) if row is not None else "?"
        if ev.label in labels and ev.annotator in annotators and split in splits and \
                (not disagreements_only or ev.frame_id in differ):
            rows.append({"frame_id": ev.frame_id, "label": ev.label, "annotator": ev.annotator, "split": split,
                         "building": building, "labeled_at": ev.labeled_at, "queue": ev.queue})
    return rows


def review_ui(ctx: Ctx) -> None:
    """Everything labelled so far, filterable; step through it with the same keys to change labels."""
    annotators = ctx.store.annotators()
    c1, c2, c3, c4 = st.columns([3, 3, 2, 2], vertical_alignment="bottom")
    labels = c1.multiselect("label", ["go", "no_go", "unsure"], default=["go", "no_go", "unsure"], key="f_label")
    who = c2.multiselect("annotator", annotators, default=annotators, key="f_annotator")
    splits = c3.multiselect("split", list(ctx.split.splits), default=list(ctx.split.splits), key="f_split")
    differ = c4.checkbox("disagreements only", key="f_disagree", help="frames whose annotators gave different labels")
    filters = (tuple(labels), tuple(who), tuple(splits), differ)
    if st.session_state.get("review_filters") != filters:  # new filters: start at the top of the list
        st.session_state.review_filters = filters
        st.session_state.review_pos = 0
    review_pass_ui(ctx, labels, who, splits, differ)


@st.fragment
def review_pass_ui(ctx: Ctx, labels: list[str], who: list[str], splits: list[str], differ: bool) -> None:
    rows = review_rows(ctx, labels, who, splits, differ)
    progress_ui(ctx, st.session_state.split)
    st.markdown(f"#### Review · {len(rows)} labels match")
    flash_ui()
    if not rows:
        st.info("No labels match these filters.")
        return
    event = st.dataframe(pd.DataFrame(rows), hide_index=True, height=180, width="stretch", key="review_table",
                         on_select="rerun", selection_mode="single-row")
    picked = list(event.selection.rows) if event is not None and hasattr(event, "selection") else []
    if picked and picked[0] != st.session_state.get("review_picked"):  # a row clicked: show that label
        st.session_state.review_pos = int(picked[0])
    st.session_state.review_picked = picked[0] if picked else None
    pos = min(st.session_state.review_pos, len(rows) - 1)
    st.session_state.review_pos = pos
    r = rows[pos]
    note = "" if r["annotator"] == ctx.annotator else \
        f" · a change is saved as **your** label ({esc(ctx.annotator)}); {esc(r['annotator'])}'s stays in the log"
    shown = frame_panel_ui(ctx, r["frame_id"], f"label **{pos + 1}** of {len(rows)} · "
                           f"**{LABEL_TEXT[r['label']]}** by {esc(r['annotator'])}{note}") is not None

    def change(label: str) -> None:
        qname = f"{r['split']}/review"
        if too_soon(ctx, r["frame_id"]):
            return
        try:
            ctx.store.add(r["frame_id"], label, ctx.annotator, source="app", queue=qname)
        except GoNoGoError as err:
            flash(error=f"Label NOT saved: {esc(err)}")
            return
        after = review_rows(ctx, labels, who, splits, differ)
        keys = [(x["frame_id"], x["annotator"]) for x in after]
        key = (r["frame_id"], ctx.annotator)
        st.session_state.review_pos = keys.index(key) + 1 if key in keys else pos
        flash(f"Changed {code(r['frame_id'])} to {LABEL_TEXT[label]}.")

    def undo() -> None:
        try:
            undone = ctx.store.undo_last(ctx.annotator, queue=f"{r['split']}/review")
        except GoNoGoError as err:
            flash(error=f"Undo failed: {esc(err)}")
            return
        flash(f"Undid your review change of {code(undone.frame_id)}." if undone else "No review change to undo.")

    def move(delta: int) -> None:
        st.session_state.review_pos = min(max(pos + delta, 0), len(rows) - 1)
        flash()

    key_buttons_ui(ctx, "rev", shown, on_label=change, on_undo=undo, on_prev=lambda: move(-1),
                   on_next=lambda: move(+1), can_prev=pos > 0, can_next=pos + 1 < len(rows))
    context_ui(ctx, r["frame_id"])
    mark_shown(r["frame_id"])


def status_ui(ctx: Ctx) -> None:
    """Progress per split and building, annotators, Cohen's kappa and the frames annotators disagree on."""
    for split in ctx.split.splits:
        progress_ui(ctx, split)
    status = split_status(ctx)
    stale = (status.get("split") or {}).get("stale")
    if stale:
        st.warning(f"The split is out of date: {esc(stale)}. Re-run `gonogo-data split` with the same options (labels "
                   "are kept).")
    st.markdown("#### Splits")
    splits = status.get("splits", {})
    table = {name: {k: ", ".join(map(str, v)) if isinstance(v, list) else ("-" if v is None else str(v))
                    for k, v in s.items()} for name, s in splits.items()}
    st.dataframe(pd.DataFrame(table), width="stretch")
    for name, s in splits.items():
        kappa = s.get("kappa")
        txt = "fewer than two annotators overlap" if kappa is None else \
            f"{kappa:.3f} ({esc(s.get('primary_annotator'))} vs {esc(s.get('kappa_with'))} on " \
            f"{s.get('overlap')} frames)"
        st.markdown(f"**{name}**: Cohen's κ between the primary annotator and the others: {txt}")
    st.markdown("#### Agreement between annotators")
    agreement_ui(ctx)
    st.markdown("#### Buildings")
    st.dataframe(pd.DataFrame(status.get("buildings", {})).T, width="stretch")
    st.caption("When the targets are met, run `gonogo-data sets --dataset DIR` to materialise the labelled sets.")


def agreement_ui(ctx: Ctx) -> None:
    """Every pair of annotators per split: frames both labelled, agreement, kappa, and the disagreements."""
    from pipeline.labels.agreement import agreement

    by: dict[str, dict[str, dict[str, str]]] = {}
    for ev in ctx.store.current():
        by.setdefault(_split_of(ctx, ev.frame_id), {}).setdefault(ev.annotator, {})[ev.frame_id] = ev.label
    rows, disagreements = [], []
    for split in ctx.split.splits:
        names = list(by.get(split, {}))
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                agr = agreement(a, by[split][a], b, by[split][b])
                if not agr.overlap:
                    continue
                rows.append({"split": split, "annotator A": a, "annotator B": b, "frames both labelled": agr.overlap,
                             "agree": f"{(agr.observed or 0.0):.0%}",
                             "Cohen's κ": None if agr.kappa is None else round(agr.kappa, 3)})
                disagreements += [{"split": split, "frame_id": f, a: la, b: lb} for f, la, lb in agr.disagreements]
    if not rows:
        st.info("No frame has been labelled by two annotators yet: a second annotator can pick "
                "**Double annotation** in the sidebar.")
        return
    st.dataframe(pd.DataFrame(rows), hide_index=True, width="stretch")
    if disagreements:
        with st.expander(f"{len(disagreements)} disagreement(s): review them in **Review** (filter by annotator)"):
            st.dataframe(pd.DataFrame(disagreements), hide_index=True, width="stretch")


def _split_of(ctx: Ctx, frame_id: str) -> str:
    row = ctx.manifest.row(frame_id)
    return "?" if row is None else ctx.split.of_building(str(ctx.manifest.value("building", row)))
