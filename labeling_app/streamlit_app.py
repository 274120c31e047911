"""GoNoGo labelling app: hand-label GO / NO GO frames, review them, and watch progress and agreement.

Start it from anywhere::

    streamlit run labeling_app -- --dataset DIR --annotator NAME

``labeling_app/.streamlit/config.toml`` makes Streamlit listen on 127.0.0.1 only and send no usage statistics
(Streamlit reads that file next to this script, whatever the working directory). If a flag or a ``STREAMLIT_*``
variable points the server at another interface, the page refuses to work and shows the command to type instead::

    streamlit run labeling_app --server.address 127.0.0.1 --browser.gatherUsageStats false -- --dataset DIR \
        --annotator NAME

Serving other machines on purpose takes ``--allow-remote`` after the ``--``. Other app options: ``--split
train|val|test`` (``val`` where the split has validation buildings) and ``--queue candidates|positives|overlap``
(where to start), ``--overlap-size N`` and ``--overlap-seed S`` (the double-annotation subset).

Keys (shown on the buttons): ``g`` GO, ``n`` NO GO, ``u`` unsure, ``z`` undo the last label (the frame shows
again), ``Left``/``Right`` previous/next without labelling. Every label is one committed event in the dataset's
``labels.sqlite`` before the next frame is shown; nothing is kept only in the browser, so a closed tab, a restart or
two annotators at once lose nothing, and each annotator resumes at their first unlabelled frame of a queue.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

try:
    from labeling_app import data
except ImportError:  # started from a checkout that is not installed: the package's parent is the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from labeling_app import data

import pandas as pd
import streamlit as st

from labeling_app.options import QUEUE_KINDS, AppOptions, OptionsError, address_refusal, parse_options
from pipeline.labels import LabelStore
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout

LABEL_BUTTONS = (("go", "GO", "g"), ("no_go", "NO GO", "n"), ("unsure", "Unsure", "u"))
LABEL_TEXT = {"go": "GO", "no_go": "NO GO", "unsure": "unsure", "retract": "retracted"}
QUEUE_TITLES = {"candidates": "Negative candidates", "positives": "Review auto-positives",
                "overlap": "Double annotation"}
VIEWS = ("Label", "Review", "Status")
EXTEND_STEP = 200
# frames stay sharp when the browser scales them to a narrow column (never smoothed, never wider than the column)
PIXELATED_CSS = ("<style>.st-key-frames img {image-rendering: pixelated;} "
                 "[data-testid='stImage'] img {height: auto;} "
                 "[data-testid='stImage'], [data-testid='stImageContainer'] {max-width: 100%; min-width: 0;} "
                 "[data-testid='stColumn'] {min-width: 0;}</style>")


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


# -- state ------------------------------------------------------------------------------------------------------------
def init_state(opts: AppOptions) -> None:
    ss = st.session_state
    ss.setdefault("view", "Label")
    ss.setdefault("split", opts.split)
    ss.setdefault("queue_kind", opts.queue)
    ss.setdefault("positions", {})
    ss.setdefault("review_pos", 0)
    ss.setdefault("flash", None)
    ss.setdefault("flash_error", None)


def _flash(text: str | None = None, error: str | None = None) -> None:
    st.session_state.flash = text
    st.session_state.flash_error = error


# -- queues -----------------------------------------------------------------------------------------------------------
def queue_name(split: str, kind: str) -> str:
    return f"{split}/{kind}"


def queue_ids(ctx: Ctx, split: str, kind: str, mine: dict[str, Any]) -> list[str]:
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
    return list(order)


def next_unlabelled(queue: list[str], mine: dict[str, Any], start: int) -> int:
    """First index at or after ``start`` this annotator has not labelled, wrapping round; ``len(queue)`` if none."""
    for i in range(max(start, 0), len(queue)):
        if queue[i] not in mine:
            return i
    for i in range(min(start, len(queue))):
        if queue[i] not in mine:
            return i
    return len(queue)


def mark_shown(frame_id: str) -> None:
    """Remember when a frame's page was fully sent (for the double-press guard); call at the end of a run.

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
        _flash(f"Ignored a key pressed {waited * 1000:.0f} ms after this frame appeared (a double press?): "
               "look at it, then press again.")
        return True
    return False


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
        _flash(error=f"Label NOT saved: {err}")
        return
    idx = queue.index(frame_id) if frame_id in queue else st.session_state.positions.get(qname, 0)
    st.session_state.positions[qname] = next_unlabelled(queue, mine, idx + 1)
    _flash(f"Saved {LABEL_TEXT[label]} for `{frame_id}`.")


def undo_label(ctx: Ctx, split: str, kind: str) -> None:
    """Button callback: retract this annotator's last label in the queue and show that frame again."""
    qname = queue_name(split, kind)
    try:
        undone = ctx.store.undo_last(ctx.annotator, queue=qname)
        queue = queue_ids(ctx, split, kind, ctx.store.current_for(ctx.annotator)) if undone else []
    except GoNoGoError as err:
        _flash(error=f"Undo failed: {err}")
        return
    if undone is None:
        _flash("Nothing to undo in this queue.")
        return
    if undone.frame_id in queue:
        st.session_state.positions[qname] = queue.index(undone.frame_id)
    _flash(f"Undid {LABEL_TEXT.get(undone.label, undone.label)} for `{undone.frame_id}`: label it again.")


def step(qname: str, delta: int, length: int) -> None:
    pos = st.session_state.positions.get(qname, 0)
    st.session_state.positions[qname] = min(max(pos + delta, 0), length)
    _flash()


# -- pieces of UI -----------------------------------------------------------------------------------------------------
def flash_ui() -> None:
    """What the last key did, on one line that is always there (so the frame never jumps); errors stand out."""
    ss = st.session_state
    if ss.flash_error:
        st.error(ss.flash_error)
    else:
        st.markdown(f":green[{ss.flash}]" if ss.flash else "&nbsp;")


def neighbour_ui(ctx: Ctx, frame_id: str | None, title: str) -> None:
    if frame_id is None:
        st.caption(f"{title}: none (recording edge)")
        return
    path = data.image_path_of(ctx.manifest, frame_id)
    res = ctx.images.get(path, data.NEIGHBOUR_SCALE) if path else data.ImageResult(None, "unknown frame")
    if res.image is None:
        st.warning(f"{title}: {res.error}")
        return
    st.image(res.image, caption=title, output_format="PNG", width=res.image.shape[1])


def frame_panel_ui(ctx: Ctx, frame_id: str, header: str) -> data.FrameInfo | None:
    """The frame large and sharp, its neighbours and metadata; returns its info when it could be shown."""
    info = data.frame_info(ctx.manifest, frame_id)
    if info is None:
        st.error(f"`{frame_id}`: not in the frame manifest (re-ingested since the queue was made?); skip it with "
                 "Right, or re-run `gonogo-data split`.")
        return None
    res = ctx.images.get(info.image_path, data.SCALE)
    main, side, meta = st.container(key="frames").columns([2.2, 1.1, 1.2])
    with main:
        st.markdown(header)
        if res.image is None:
            st.error(f"**Cannot show this frame.** {res.error}")
        else:
            st.image(res.image, output_format="PNG", width=res.image.shape[1],
                     caption=f"{frame_id} (128 px shown {data.SCALE}x, nearest neighbour)")
    with side:
        neighbour_ui(ctx, info.previous, "previous sampled frame")
        neighbour_ui(ctx, info.next, "next sampled frame")
    rec = info.recording
    with meta:
        st.markdown(
            f"**building** `{info.building}`  \n**recording** `{rec.name if rec else '?'}`  \n"
            f"`{info.recording_id}`  \n**time** {info.time_utc}  \n(t = {info.t_rel_s:.2f} s in the recording)  \n"
            f"**sample** {info.sample_index} · **speed** {info.speed_mps:+.2f} m/s  \n"
            f"**auto label** {info.auto_label}")
    return info if res.image is not None else None


def context_ui(ctx: Ctx, frame_id: str) -> None:
    """Below the keys: the speed trace with Algorithm 1's window, and the source frame on request."""
    info = data.frame_info(ctx.manifest, frame_id)
    if info is None:
        return
    rec = info.recording
    if rec:
        st.caption(f"Algorithm 1: positive when speed > v_th = {rec.v_th:g} m/s over samples "
                   f"[i - {rec.past}, i + {rec.future}] (shaded); dashed line: v_th; orange: this frame.")
    st.image(data.render_trace(info.trace), output_format="PNG", width=data.TRACE_SIZE[0],
             caption=f"speed around sample {info.sample_index} of {rec.name if rec else info.recording_id}")
    if st.toggle("Show the uncropped source frame", key=f"src_{frame_id}"):
        with st.spinner("Reading the frame from the source log…"):
            src = data.source_frame(ctx.manifest, info, ctx.layout.root)
        if src.image is None:
            st.info(f"Source frame unavailable: {src.error}")
        else:
            st.image(src.image, caption=f"source frame {info.source_index} of {rec.name if rec else '?'}",
                     output_format="PNG")


def key_buttons_ui(prefix: str, can_label: bool, on_label: Any, on_undo: Any, on_prev: Any, on_next: Any,
                   can_prev: bool, can_next: bool) -> None:
    cols = st.columns(6)
    for col, (label, text, key) in zip(cols, LABEL_BUTTONS, strict=False):
        col.button(text, key=f"{prefix}_{label}", shortcut=key, disabled=not can_label, on_click=on_label,
                   args=(label,), width="stretch", type="primary" if label != "unsure" else "secondary")
    cols[3].button("Undo", key=f"{prefix}_undo", shortcut="z", on_click=on_undo, width="stretch")
    cols[4].button("Previous", key=f"{prefix}_prev", shortcut="Left", on_click=on_prev, disabled=not can_prev,
                   width="stretch")
    cols[5].button("Next", key=f"{prefix}_next", shortcut="Right", on_click=on_next, disabled=not can_next,
                   width="stretch")


def split_status(ctx: Ctx) -> dict[str, Any]:
    status = data.dataset_status_cached(ctx.root, data.labels_signature(ctx.layout),
                                        data.sets_signature(ctx.layout))
    return dict(status)


def progress_of(ctx: Ctx, split: str) -> data.SplitProgress:
    def order(kind: str) -> tuple[str, ...]:
        return data.load_queue(ctx.root, split, kind, data.file_signature(data.queue_file(ctx.layout, split, kind)))

    return data.split_progress(ctx.index, ctx.split, split, ctx.store.events(), ctx.store.current(),
                               order("positives"), order("candidates"))


def progress_ui(ctx: Ctx, split: str) -> data.SplitProgress | None:
    """The split's progress toward its targets (always on screen, recomputed on every key press)."""
    try:
        p = progress_of(ctx, split)
    except GoNoGoError as err:
        st.warning(f"Progress unavailable: {err}")
        return None
    c1, c2, c3 = st.columns(3)
    tn, tp = p.target_negatives, p.target_positives
    c1.progress(min(p.negatives / tn, 1.0) if tn else 1.0, text=f"{split}: NO GO found {p.negatives} / {tn}")
    c2.progress(min(p.positives_selected / tp, 1.0) if tp else 1.0,
                text=f"{split}: positives {p.positives_selected} / {tp}")
    kappa = "-" if p.kappa is None else f"{p.kappa:.2f} ({p.primary} vs {p.kappa_with}, {p.overlap} frames)"
    c3.markdown(f"candidates left **{p.candidates_remaining}** · unsure **{p.unsure}** · rejected positives "
                f"**{p.rejected_positives}** · primary **{p.primary or '-'}** · κ **{kappa}**")
    return p


# -- views ------------------------------------------------------------------------------------------------------------
@st.fragment
def labeller_ui(ctx: Ctx) -> None:
    """The labelling loop: only this fragment reruns on a key press."""
    split, kind = st.session_state.split, st.session_state.queue_kind
    qname = queue_name(split, kind)
    progress = progress_ui(ctx, split)
    if progress and progress.primary and progress.primary != ctx.annotator and kind != "overlap":
        st.caption(f"{progress.primary} is the primary annotator of {split}: the sets use their labels; yours here "
                   "count for agreement. **Double annotation** shows you a seeded subset of their frames.")
    try:
        mine = ctx.store.current_for(ctx.annotator)
        queue = queue_ids(ctx, split, kind, mine)
    except GoNoGoError as err:
        st.error(f"**Cannot open the {QUEUE_TITLES[kind].lower()} queue of {split}.** {err}")
        return
    positions = st.session_state.positions
    if qname not in positions:  # resume: first frame of the queue this annotator has not labelled
        positions[qname] = next_unlabelled(queue, mine, 0)
    pos = min(positions[qname], len(queue))
    done = sum(1 for f in queue if f in mine)
    st.markdown(f"#### {QUEUE_TITLES[kind]} · {split} · you ({ctx.annotator}) labelled {done} of {len(queue)}")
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
        shown = frame_panel_ui(ctx, frame_id, f"frame **{pos + 1}** of {len(queue)} · {yours}") is not None
    key_buttons_ui(
        "lbl", frame_id is not None and shown,
        on_label=lambda label: commit_label(ctx, str(frame_id), label, split, kind),
        on_undo=lambda: undo_label(ctx, split, kind),
        on_prev=lambda: step(qname, -1, len(queue)), on_next=lambda: step(qname, +1, len(queue)),
        can_prev=pos > 0, can_next=pos < len(queue))
    if frame_id is not None:
        context_ui(ctx, frame_id)
        mark_shown(frame_id)
    prefetch(ctx, queue, pos)


def prefetch(ctx: Ctx, queue: list[str], pos: int) -> None:
    """Warm the image cache with the next frames of the queue and their neighbours."""
    items: list[tuple[str, int]] = []
    for fid in queue[pos + 1: pos + 1 + data.PREFETCH_AHEAD]:
        info = data.frame_info(ctx.manifest, fid)
        if info is None:
            continue
        items.append((info.image_path, data.SCALE))
        for nb in (info.previous, info.next):
            path = data.image_path_of(ctx.manifest, nb) if nb else None
            if path:
                items.append((path, data.NEIGHBOUR_SCALE))
    ctx.images.prefetch(items)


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
            st.error(str(err))
            return
        _flash(f"Added {added} candidates." if added else "No more unlabelled frames to add in this split.")
        st.rerun()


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
        f" · a change is saved as **your** label ({ctx.annotator}); {r['annotator']}'s stays in the log"
    shown = frame_panel_ui(ctx, r["frame_id"], f"label **{pos + 1}** of {len(rows)} · "
                           f"**{LABEL_TEXT[r['label']]}** by {r['annotator']}{note}") is not None

    def change(label: str) -> None:
        qname = f"{r['split']}/review"
        if too_soon(ctx, r["frame_id"]):
            return
        try:
            ctx.store.add(r["frame_id"], label, ctx.annotator, source="app", queue=qname)
        except GoNoGoError as err:
            _flash(error=f"Label NOT saved: {err}")
            return
        after = review_rows(ctx, labels, who, splits, differ)
        keys = [(x["frame_id"], x["annotator"]) for x in after]
        key = (r["frame_id"], ctx.annotator)
        st.session_state.review_pos = keys.index(key) + 1 if key in keys else pos
        _flash(f"Changed `{r['frame_id']}` to {LABEL_TEXT[label]}.")

    def undo() -> None:
        try:
            undone = ctx.store.undo_last(ctx.annotator, queue=f"{r['split']}/review")
        except GoNoGoError as err:
            _flash(error=f"Undo failed: {err}")
            return
        _flash(f"Undid your review change of `{undone.frame_id}`." if undone else "No review change to undo.")

    def move(delta: int) -> None:
        st.session_state.review_pos = min(max(pos + delta, 0), len(rows) - 1)
        _flash()

    key_buttons_ui("rev", shown, on_label=change, on_undo=undo, on_prev=lambda: move(-1),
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
        st.warning(f"The split is out of date: {stale}. Re-run `gonogo-data split` with the same options (labels "
                   "are kept).")
    st.markdown("#### Splits")
    splits = status.get("splits", {})
    table = {name: {k: ", ".join(map(str, v)) if isinstance(v, list) else ("-" if v is None else str(v))
                    for k, v in s.items()} for name, s in splits.items()}
    st.dataframe(pd.DataFrame(table), width="stretch")
    for name, s in splits.items():
        kappa = s.get("kappa")
        txt = "fewer than two annotators overlap" if kappa is None else \
            f"{kappa:.3f} ({s.get('primary_annotator')} vs {s.get('kappa_with')} on {s.get('overlap')} frames)"
        st.markdown(f"**{name}**: Cohen's κ between the primary annotator and the others: {txt}")
    st.markdown("#### Agreement between annotators")
    agreement_ui(ctx)
    st.markdown("#### Buildings")
    st.dataframe(pd.DataFrame(status.get("buildings", {})).T, width="stretch")
    st.caption("When the targets are met, run `gonogo-data sets --dataset DIR` to materialise the labelled sets.")


def agreement_ui(ctx: Ctx) -> None:
    """Every pair of annotators per split: frames both labelled, agreement, kappa, and the disagreements."""
    from pipeline.agreement import agreement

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


def sidebar_ui(ctx: Ctx) -> str:
    with st.sidebar:
        st.markdown(f"**{ctx.annotator}** on `{ctx.opts.dataset}`")
        view = st.radio("View", VIEWS, key="view", horizontal=True)
        if st.session_state.split not in ctx.split.splits:  # e.g. --split val on a split without val buildings
            st.warning(f"This dataset's split has no `{st.session_state.split}` split: showing train. Run "
                       "`gonogo-data split --val-buildings B` for a validation split.")
            st.session_state.split = "train"
        st.radio("Split", ctx.split.splits, key="split", horizontal=True)
        st.radio("Queue", QUEUE_KINDS, key="queue_kind", format_func=lambda k: QUEUE_TITLES[k])
        st.caption("Keys: g GO · n NO GO · u unsure · z undo · ← previous · → next. Every label is saved the "
                   "moment you press the key.")
        held = f"test buildings: {', '.join(sorted(ctx.split.test_buildings))}"
        if ctx.split.val_buildings:
            held += f" · validation buildings: {', '.join(sorted(ctx.split.val_buildings))}"
        if ctx.split.calibration is not None:
            held += " · their calibration parts are in no queue"
        st.caption(f"{len(ctx.manifest):,} frames · {held}")
    return str(view)


def annotator_ui(opts: AppOptions) -> str | None:
    if opts.annotator:
        return opts.annotator
    st.warning("No `--annotator NAME` given: every label is stored with its annotator's name.")
    name = st.text_input("Your name (stored with each label)", key="annotator_name").strip()
    return name or None


def fail(title: str, detail: str) -> None:
    st.error(f"**{title}** {detail}")
    st.stop()


def main() -> None:
    st.set_page_config(page_title="GoNoGo labelling", layout="wide")
    st.markdown(PIXELATED_CSS, unsafe_allow_html=True)
    try:
        opts = parse_options(sys.argv[1:])
    except OptionsError as err:
        fail("Wrong app arguments:", f"{err}. Start it as `streamlit run labeling_app -- --dataset DIR "
             "--annotator NAME`.")
        return
    refusal = address_refusal(st.get_option("server.address"), opts, st.get_option("server.port"))
    if refusal:
        fail("Refusing to serve on a network address.", refusal)
    if st.get_option("browser.gatherUsageStats"):
        st.warning("Streamlit usage statistics are on (a flag or STREAMLIT_BROWSER_GATHER_USAGE_STATS overrides "
                   "`labeling_app/.streamlit/config.toml`): restart with `--browser.gatherUsageStats false`.")
    try:
        layout = data.open_layout(opts.dataset)
        root = str(layout.root.resolve())
        manifest = data.load_manifest(root, data.manifest_signature(layout))
        if not len(manifest):
            fail("No frames in this dataset.", "Run `gonogo-data ingest --dataset DIR LOGS...` first.")
        split = data.load_split_view(root, data.file_signature(layout.split_json))
        store = data.get_store(root)
    except GoNoGoError as err:
        fail("Cannot open the dataset.", str(err))
        return
    annotator = annotator_ui(opts)
    if not annotator:
        st.stop()
        return
    init_state(opts)
    msig = data.manifest_signature(layout)
    ssig = data.file_signature(layout.split_json)
    ctx = Ctx(opts, layout, root, manifest, split, store, data.image_cache(root, msig),
              data.split_index(root, msig, ssig, manifest, split), annotator)
    view = sidebar_ui(ctx)
    if view == "Label":
        labeller_ui(ctx)
    elif view == "Review":
        review_ui(ctx)
    else:
        status_ui(ctx)


main()
