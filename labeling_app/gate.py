"""The security gate of the labelling app: nothing of the dataset is shown before it lets a session through.

1. The listening address (:func:`labeling_app.options.address_refusal`): loopback only unless ``--allow-remote``.
2. The ``Host`` (and ``Origin``) of the request, against DNS rebinding: a page on another site whose name
   resolves to 127.0.0.1 reaches a loopback server with its own name in ``Host``. Streamlit has no Host
   allow-list, so the page reads ``st.context.headers`` (the headers of the websocket request that runs the
   script) and refuses any name that is not a loopback name unless ``--allow-remote``.
3. With ``--allow-remote``, an access token: ``--token``, else ``GONOGO_APP_TOKEN``, else one generated once per
   server process and printed on the server's output as part of the URL (``...?token=...``), the first time a
   page asks for it. A session shows nothing until it has sent the token (in the URL or typed in) and names its
   annotator, who is recorded with each of its labels.
"""

from __future__ import annotations

import hmac
import os
import secrets
import sys
import threading
from collections.abc import Mapping
from urllib.parse import urlsplit

import streamlit as st

from labeling_app.options import AppOptions, is_loopback
from labeling_app.text import code, esc
from pipeline.labels.store import ANNOTATOR_MAX_CHARS, annotator_problem

TOKEN_ENV = "GONOGO_APP_TOKEN"
_lock = threading.Lock()
_generated: str | None = None


def host_name(value: str) -> str:
    """The name part of a ``Host`` header (``name:port``, ``[v6]:port``) or of an ``Origin`` URL."""
    value = value.strip()
    if "://" in value:
        return (urlsplit(value).hostname or "").lower()
    if value.startswith("["):
        return value[1:value.find("]")].lower() if "]" in value else value.lower()
    return (value.rsplit(":", 1)[0] if value.count(":") == 1 else value).lower()


def host_refusal(headers: Mapping[str, str], allow_remote: bool) -> str | None:
    """Why a request with these headers may not see the dataset (None when it may).

    No headers at all means no HTTP request runs the script (Streamlit's AppTest); a request over HTTP always
    carries ``Host``, and a browser sends ``Origin`` with the websocket.
    """
    if allow_remote or not headers:
        return None
    lower = {k.lower(): v for k, v in headers.items()}
    host = lower.get("host")
    if host is None:
        return "the request has no Host header"
    if not is_loopback(host_name(host)):
        return f"the page was requested as {code(host)}, which is not a loopback name"
    origin = lower.get("origin")
    if origin is not None and not is_loopback(host_name(origin)):  # "null" too: a sandboxed frame of any site
        return f"the page was opened from {code(origin)}, which is not a loopback origin"
    return None


def expected_token(opts: AppOptions) -> str:
    """The access token of this server: ``--token``, ``GONOGO_APP_TOKEN`` or one generated (and printed) once."""
    global _generated
    if opts.token:
        return opts.token
    env = os.environ.get(TOKEN_ENV, "").strip()
    if env:
        return env
    with _lock:
        if _generated is None:
            _generated = secrets.token_urlsafe(24)
            port = st.get_option("server.port")
            host = st.get_option("browser.serverAddress") or st.get_option("server.address") or "HOST"
            print(f"GoNoGo labelling app access token (give it only to the annotators): "
                  f"http://{host}:{port}/?token={_generated}", file=sys.stderr, flush=True)
        return _generated


def token_ok(opts: AppOptions) -> bool:
    """True when this session sent the server's token (checked once per session, in constant time)."""
    ss = st.session_state
    if ss.get("token_ok"):
        return True
    want = expected_token(opts).encode()
    for sent in (st.query_params.get("token", ""), ss.get("token_typed", "")):
        if sent and hmac.compare_digest(str(sent).encode(), want):
            ss.token_ok = True
            return True
    return False


def token_ui(opts: AppOptions) -> bool:
    """Ask for the token until this session has sent the right one; True once it has."""
    typed = str(st.session_state.get("token_input") or "")
    if typed:
        st.session_state.token_typed = typed
    if token_ok(opts):
        return True
    st.error("**This labelling app serves other machines and needs its access token.** Open the URL with "
             "`?token=...` printed by the server when it first asked for one (or given with `--token` / "
             f"`{TOKEN_ENV}`), or type the token here.")
    st.text_input("Access token", type="password", key="token_input")
    if typed:
        st.warning("That is not the token.")
    return False


def annotator_ui(opts: AppOptions) -> str | None:
    """The session's annotator: ``--annotator``, else the name typed in (validated), else None."""
    if opts.annotator:
        return opts.annotator
    ss = st.session_state
    if ss.get("annotator_chosen"):
        return str(ss.annotator_chosen)
    if opts.allow_remote:
        st.info("Every label is stored with the name you give here.")
    else:
        st.warning("No `--annotator NAME` given: every label is stored with its annotator's name.")
    name = st.text_input("Your name (stored with each label)", key="annotator_name",
                         max_chars=ANNOTATOR_MAX_CHARS).strip()
    if not name:
        return None
    problem = annotator_problem(name)
    if problem is not None:
        st.error(f"{esc(problem)}: use printable characters only, at most {ANNOTATOR_MAX_CHARS}.")
        return None
    ss.annotator_chosen = name  # kept for the session; the field goes, so the keys reach the page again
    st.rerun()
    return name
