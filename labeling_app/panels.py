"""Pieces of the labelling page shared by its views: the frame with its context, the keys, the progress strip.

Every data string reaches Markdown through :func:`labeling_app.text.esc` or :func:`labeling_app.text.code`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import streamlit as st

from labeling_app import data
from labeling_app.context import Ctx, queue_order
from labeling_app.text import code, esc
from schemas.errors import GoNoGoError

# frames stay sharp when the browser scales them up (nearest neighbour, never smoothed, never wider than the column)
PIXELATED_CSS = ("<style>[data-testid='stImage'] img {image-rendering: pixelated;} "
                 "[data-testid='stImage'] img {height: auto;} "
                 "[data-testid='stImage'], [data-testid='stImageContainer'] {max-width: 100%; min-width: 0;} "
                 "[data-testid='stColumn'] {min-width: 0;} "
                 "[class*='st-key-gcell_'][class*='_no_go'] {outline: 4px solid #d62728; outline-offset: -2px;} "
                 "[class*='st-key-gcell_'][class*='_unsure'] {outline: 4px dashed #ff7f0e; "
                 "outline-offset: -2px;}</style>")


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
    res = ctx.images.get(path) if path else data.ImageResult(None, "unknown frame")
    if res.png is None:
        st.warning(f"{title}: {esc(res.error)}")
        return
    st.image(res.png, caption=title, width=res.width(data.NEIGHBOUR_SCALE))


def frame_panel_ui(ctx: Ctx, frame_id: str, header: str) -> data.FrameInfo | None:
    """The frame large and sharp, its neighbours and metadata; returns its info when it could be shown."""
    info = data.frame_info(ctx.manifest, frame_id)
    if info is None:
        st.error(f"{code(frame_id)}: not in the frame manifest (re-ingested since the queue was made?); skip it "
                 "with Right, or re-run `gonogo-data split`.")
        return None
    res = ctx.images.get(info.image_path)
    main, side, meta = st.container(key="frames").columns([2.2, 1.1, 1.2])
    with main:
        st.markdown(header)
        if res.png is None:
            st.error(f"**Cannot show this frame.** {esc(res.error)}")
        else:
            st.image(res.png, width=res.width(data.SCALE),
                     caption=f"{esc(frame_id)} (128 px shown {data.SCALE}x, nearest neighbour)")
    with side:
        neighbour_ui(ctx, info.previous, "previous sampled frame")
        neighbour_ui(ctx, info.next, "next sampled frame")
    rec = info.recording
    with meta:
        st.markdown(
            f"**building** {code(info.building)}  \n**recording** {code(rec.name if rec else '?')}  \n"
            f"{code(info.recording_id)}  \n**time** {info.time_utc}  \n(t = {info.t_rel_s:.2f} s in the "
            f"recording)  \n**sample** {info.sample_index} · **speed** {info.speed_mps:+.2f} m/s  \n"
            f"**auto label** {code(info.auto_label)}")
    return info if res.png is not None else None


def context_ui(ctx: Ctx, frame_id: str) -> None:
    """Below the keys: the speed trace with Algorithm 1's window, and the source frame on request."""
    info = data.frame_info(ctx.manifest, frame_id)
    if info is None:
        return
    rec = info.recording
    if rec:
        st.caption(f"Algorithm 1: positive when speed > v_th = {rec.v_th:g} m/s over samples "
                   f"[i - {rec.past}, i + {rec.future}] (shaded); dashed line: v_th; orange: this frame.")
    st.image(ctx.images.trace(info), width=data.TRACE_SIZE[0],
             caption=f"speed around sample {info.sample_index} of {esc(rec.name if rec else info.recording_id)}")
    if st.toggle("Show the uncropped source frame", key=f"src_{frame_id}"):
        with st.spinner("Reading the frame from the source log…"):
            src = data.source_frame(ctx.manifest, info, ctx.layout.root)
        if src.image is None:
            st.info(f"Source frame unavailable: {esc(src.error)}")
        else:
            st.image(src.image, caption=f"source frame {info.source_index} of {esc(rec.name if rec else '?')}",
                     output_format="PNG")


def key_buttons_ui(ctx: Ctx, prefix: str, can_label: bool, on_label: Callable[[str], None],
                   on_undo: Callable[[], None], on_prev: Callable[[], None], on_next: Callable[[], None],
                   can_prev: bool, can_next: bool) -> None:
    """GO, NO GO, unsure, undo, previous, next: each button shows its (remappable) key, as Streamlit draws it."""
    keys = ctx.opts.keys
    cols = st.columns(6)
    for col, (label, text) in zip(cols, (("go", "GO"), ("no_go", "NO GO"), ("unsure", "Unsure")), strict=False):
        col.button(text, key=f"{prefix}_{label}", shortcut=keys[label], disabled=not can_label, on_click=on_label,
                   args=(label,), width="stretch", type="primary" if label != "unsure" else "secondary")
    cols[3].button("Undo", key=f"{prefix}_undo", shortcut=keys["undo"], on_click=on_undo, width="stretch")
    cols[4].button("Previous", key=f"{prefix}_prev", shortcut=keys["previous"], on_click=on_prev,
                   disabled=not can_prev, width="stretch")
    cols[5].button("Next", key=f"{prefix}_next", shortcut=keys["next"], on_click=on_next, disabled=not can_next,
                   width="stretch")


def progress_of(ctx: Ctx, split: str) -> data.SplitProgress:
    return data.split_progress(ctx.index, ctx.split, split, ctx.store.events(), ctx.store.current(),
                               queue_order(ctx, split, "positives"), queue_order(ctx, split, "candidates"))


def progress_ui(ctx: Ctx, split: str) -> data.SplitProgress | None:
    """The split's progress toward its targets (always on screen, recomputed on every key press)."""
    try:
        p = progress_of(ctx, split)
    except GoNoGoError as err:
        st.warning(f"Progress unavailable: {esc(err)}")
        return None
    c1, c2, c3 = st.columns(3)
    tn, tp = p.target_negatives, p.target_positives
    c1.progress(min(p.negatives / tn, 1.0) if tn else 1.0, text=f"{split}: NO GO found {p.negatives} / {tn}")
    c2.progress(min(p.positives_selected / tp, 1.0) if tp else 1.0,
                text=f"{split}: positives {p.positives_selected} / {tp}")
    kappa = "-" if p.kappa is None else f"{p.kappa:.2f} ({esc(p.primary)} vs {esc(p.kappa_with)}, {p.overlap} frames)"
    c3.markdown(f"candidates left **{p.candidates_remaining}** · unsure **{p.unsure}** · rejected positives "
                f"**{p.rejected_positives}** · primary **{esc(p.primary or '-')}** · κ **{kappa}**")
    return p


def order_note(ctx: Ctx, split: str) -> str:
    """How a split's candidate queue is ordered, for the line above the frames."""
    rk = ctx.split.ranking
    if rk is not None and rk.split == split:
        what = "anomaly score A of the unsupervised model" if rk.order == "anomaly" else "P(NO GO) of the FC layer"
        return (f"Candidates ranked by the {what} ({code(rk.variant)} of run {code(rk.model_name)}), most likely "
                "NO GO first.")
    if split != "train":
        return (f"The {split} candidates keep their seeded random order: a ranked {split} set would be a biased "
                "evaluation set.")
    return "Candidates in seeded random order (rank them with `gonogo-train rank --model RUN --dataset DIR`)."


def score_note(ctx: Ctx, split: str, frame_id: str) -> str:
    """`` · score ...`` for a ranked candidate (empty otherwise)."""
    rk = ctx.split.ranking
    if rk is None or rk.split != split:
        return ""
    scores = data.load_scores(ctx.root, split, data.file_signature(ctx.layout.candidates(split)))
    value = scores.get(frame_id)
    if value is None:
        return ""
    return f" · {'A' if rk.order == 'anomaly' else 'P(NO GO)'} = {value:.3g}"


def prefetch(ctx: Ctx, queue: Sequence[str], pos: int, ahead: int = data.PREFETCH_AHEAD) -> None:
    """Warm the image cache with the next frames of the queue, their neighbours and their speed traces."""
    paths: list[str] = []
    infos: list[data.FrameInfo] = []
    for fid in queue[pos + 1: pos + 1 + ahead]:
        info = data.frame_info(ctx.manifest, fid)
        if info is None:
            continue
        infos.append(info)
        paths.append(info.image_path)
        for nb in (info.previous, info.next):
            path = data.image_path_of(ctx.manifest, nb) if nb else None
            if path:
                paths.append(path)
    ctx.images.prefetch(paths, infos)
