"""GoNoGo labelling app: hand-label GO / NO GO frames, review them, and watch progress and agreement.

Start it from anywhere::

    streamlit run labeling_app -- --dataset DIR --annotator NAME

``labeling_app/.streamlit/config.toml`` makes Streamlit listen on 127.0.0.1 only and send no usage statistics
(Streamlit reads that file next to this script, whatever the working directory). If a flag or a ``STREAMLIT_*``
variable points the server at another interface, the page refuses to work and shows the command to type instead::

    streamlit run labeling_app --server.address 127.0.0.1 --browser.gatherUsageStats false -- --dataset DIR \
        --annotator NAME

Serving other machines on purpose takes ``--allow-remote`` after the ``--``, and an access token (``--token``, or
one generated and printed with the URL): see :mod:`labeling_app.gate`, which also refuses a page requested under a
name that is not a loopback name (DNS rebinding). Other app options: ``--split train|val|test`` (``val`` where the
split has validation buildings), ``--queue candidates|positives|overlap`` and ``--view single|grid`` (where to
start), ``--overlap-size N`` and ``--overlap-seed S`` (the double-annotation subset), ``--keys go=1,no_go=0``
(remapped keys; :mod:`labeling_app.keys`).

Keys (shown on the buttons): ``g`` GO, ``n`` NO GO, ``u`` unsure, ``z`` undo the last label (the frame shows
again), ``Left``/``Right`` previous/next without labelling; in the grid view ``1`` ... ``0`` mark a cell, ``g``
commits the page and ``z`` takes it back. Every label is one committed event in the dataset's ``labels.sqlite``
before the next frame (or page) is shown; nothing is kept only in the browser, so a closed tab, a restart or two
annotators at once lose nothing, and each annotator resumes at their first unlabelled frame of a queue.

The page is split by job: :mod:`~labeling_app.gate` (who may see it), :mod:`~labeling_app.single_view` and
:mod:`~labeling_app.grid_view` (labelling), :mod:`~labeling_app.review_view` (review and status),
:mod:`~labeling_app.panels` (shared pieces) and :mod:`~labeling_app.data` (cached reads over the pipeline).
"""

from __future__ import annotations

import sys
from pathlib import Path

try:
    from labeling_app import data
except ImportError:  # started from a checkout that is not installed: the package's parent is the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from labeling_app import data

import streamlit as st

from labeling_app.context import QUEUE_TITLES, Ctx, init_state
from labeling_app.gate import annotator_ui, host_refusal, token_ui
from labeling_app.grid_view import grid_ui
from labeling_app.options import (
    LABEL_VIEWS,
    QUEUE_KINDS,
    OptionsError,
    address_refusal,
    parse_options,
    start_hint,
)
from labeling_app.panels import PIXELATED_CSS
from labeling_app.review_view import review_ui, status_ui
from labeling_app.single_view import labeller_ui
from labeling_app.text import code, esc
from schemas.errors import GoNoGoError

VIEWS = ("Label", "Review", "Status")
LABEL_VIEW_TITLES = {"single": "one by one", "grid": "grid"}


def sidebar_ui(ctx: Ctx) -> str:
    with st.sidebar:
        st.markdown(f"**{esc(ctx.annotator)}** on {code(ctx.opts.dataset)}")
        view = st.radio("View", VIEWS, key="view", horizontal=True)
        if st.session_state.split not in ctx.split.splits:  # e.g. --split val on a split without val buildings
            st.warning(f"This dataset's split has no `{st.session_state.split}` split: showing train. Run "
                       "`gonogo-data split --val-buildings B` for a validation split.")
            st.session_state.split = "train"
        st.radio("Split", ctx.split.splits, key="split", horizontal=True)
        st.radio("Queue", QUEUE_KINDS, key="queue_kind", format_func=lambda k: QUEUE_TITLES[k])
        label_view = st.radio("Label", LABEL_VIEWS, key="label_view", horizontal=True,
                              format_func=lambda k: LABEL_VIEW_TITLES[k])
        st.caption(ctx.opts.keys.help_line(str(label_view)) + " Every label is saved the moment you press the key"
                   + (" (a page: when you commit it)." if label_view == "grid" else "."))
        held = f"test buildings: {esc(', '.join(sorted(ctx.split.test_buildings)))}"
        if ctx.split.val_buildings:
            held += f" · validation buildings: {esc(', '.join(sorted(ctx.split.val_buildings)))}"
        if ctx.split.calibration is not None:
            held += " · their calibration parts are in no queue"
        st.caption(f"{len(ctx.manifest):,} frames · {held}")
    return str(view)


def fail(title: str, detail: str) -> None:
    st.error(f"**{title}** {detail}")
    st.stop()


def main() -> None:
    st.set_page_config(page_title="GoNoGo labelling", layout="wide")
    st.markdown(PIXELATED_CSS, unsafe_allow_html=True)
    try:
        opts = parse_options(sys.argv[1:])
    except OptionsError as err:
        installed, checkout = start_hint(sys.argv[1:])
        fail("Wrong app arguments:", f"{esc(err)}. Start it as `{installed}` (from a checkout: `{checkout}`).")
        return
    refusal = address_refusal(st.get_option("server.address"), opts, st.get_option("server.port"))
    if refusal:
        fail("Refusing to serve on a network address.", refusal)
    host = host_refusal(dict(st.context.headers), opts.allow_remote)
    if host:
        fail("Refusing this request.", f"{host}: this labelling app only answers requests to a loopback name "
             "(`localhost`, `127.0.0.1`, `[::1]`), so that another web site cannot read the dataset through the "
             "browser (DNS rebinding). Open it as `http://127.0.0.1:PORT/`, or start it with `--allow-remote` "
             "(and its token) to serve other machines.")
    if opts.allow_remote and not token_ui(opts):
        st.stop()
        return
    if st.get_option("browser.gatherUsageStats"):
        st.warning("Streamlit usage statistics are on (a flag or STREAMLIT_BROWSER_GATHER_USAGE_STATS overrides "
                   "`labeling_app/.streamlit/config.toml`): restart with `--browser.gatherUsageStats false`.")
    annotator = annotator_ui(opts)
    if not annotator:
        st.stop()
        return
    try:
        layout = data.open_layout(opts.dataset)
        root = str(layout.root.resolve())
        manifest = data.load_manifest(root, data.manifest_signature(layout))
        if not len(manifest):
            fail("No frames in this dataset.", "Run `gonogo-data ingest --dataset DIR LOGS...` first.")
        split = data.load_split_view(root, data.file_signature(layout.split_json))
        store = data.get_store(root)
    except GoNoGoError as err:
        fail("Cannot open the dataset.", esc(err))
        return
    init_state(opts)
    msig = data.manifest_signature(layout)
    ssig = data.file_signature(layout.split_json)
    ctx = Ctx(opts, layout, root, manifest, split, store, data.image_cache(root, msig),
              data.split_index(root, msig, ssig, manifest, split), annotator)
    view = sidebar_ui(ctx)
    if view == "Label":
        grid_ui(ctx) if st.session_state.label_view == "grid" else labeller_ui(ctx)
    elif view == "Review":
        review_ui(ctx)
    else:
        status_ui(ctx)


main()
