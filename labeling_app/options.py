"""Command-line options of the labelling app and the loopback guard (plain Python, no Streamlit needed).

The app is started as ``streamlit run labeling_app -- --dataset DIR --annotator NAME``: Streamlit's own flags go
before ``--``, the app's after it. ``labeling_app/.streamlit/config.toml`` (read by Streamlit next to the main
script, wherever the command is started from) binds the server to 127.0.0.1 and turns usage statistics off. A flag
or environment variable can still override that file, so the page checks the address it actually listens on and
refuses anything but loopback unless ``--allow-remote`` is given.
"""

from __future__ import annotations

import argparse
import ipaddress
import shlex
from dataclasses import dataclass, field
from pathlib import Path

from labeling_app.keys import KeyMap, KeysError, parse_keys
from pipeline.labels.store import annotator_problem
from schemas.tables import SPLITS  # train, val, test (val only where the split has validation buildings)

QUEUE_KINDS = ("candidates", "positives", "overlap")
LABEL_VIEWS = ("single", "grid")  # one frame at a time, or a page of thumbnails
MIN_TOKEN_CHARS = 16
LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost", "ip6-loopback")


class OptionsError(ValueError):
    """The app's command line is wrong; the message says what to type."""


@dataclass(frozen=True)
class AppOptions:
    """What the app was started with."""

    dataset: Path
    annotator: str | None
    allow_remote: bool = False
    split: str = "train"
    queue: str = "candidates"
    overlap_size: int = 100
    overlap_seed: int = 0
    min_view_ms: int = 300
    keys: KeyMap = field(default_factory=lambda: parse_keys(None))
    token: str | None = None  # --token (with --allow-remote); None: generated when the app first needs it
    label_view: str = "single"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise OptionsError(message)


def _parser() -> _Parser:
    p = _Parser(prog="streamlit run labeling_app --", add_help=False)
    p.add_argument("--dataset", type=Path, help="dataset directory (written by `gonogo-data ingest`)")
    p.add_argument("--annotator", help="who labels: stored with every label")
    p.add_argument("--allow-remote", action="store_true",
                   help="serve other machines (a non-loopback --server.address); needs the access token")
    p.add_argument("--token", help="the access token with --allow-remote (default: generated and printed)")
    p.add_argument("--keys", action="append", help="remap keys: action=key,... (go, no_go, unsure, undo, "
                   "previous, next, commit), e.g. go=1,no_go=0,unsure=2")
    p.add_argument("--view", choices=LABEL_VIEWS, default="single",
                   help="label one frame at a time (single) or a page of thumbnails (grid)")
    p.add_argument("--split", choices=SPLITS, default="train",
                   help="split to start in (val: where the split has validation buildings)")
    p.add_argument("--queue", choices=QUEUE_KINDS, default="candidates", help="queue to start in")
    p.add_argument("--overlap-size", type=int, default=100, help="frames in the double-annotation subset")
    p.add_argument("--overlap-seed", type=int, default=0, help="seed of the double-annotation subset")
    p.add_argument("--min-view-ms", type=int, default=300,
                   help="ignore a label key pressed sooner than this after its frame was shown (double presses)")
    return p


def parse_options(argv: list[str]) -> AppOptions:
    """Parse the app's arguments (those after ``--``); unknown arguments are an error.

    Raises:
        OptionsError: missing ``--dataset``, an unknown option or a bad value.
    """
    ns, unknown = _parser().parse_known_args(argv)
    if unknown:
        raise OptionsError(f"unknown argument(s) {' '.join(unknown)}")
    if ns.dataset is None:
        raise OptionsError("--dataset DIR is required")
    if ns.overlap_size < 1:
        raise OptionsError("--overlap-size must be at least 1")
    if ns.min_view_ms < 0:
        raise OptionsError("--min-view-ms must be at least 0")
    annotator = ns.annotator.strip() if ns.annotator is not None else None
    if annotator is not None and (problem := annotator_problem(annotator)) is not None:
        raise OptionsError(f"--annotator: {problem}; pass a printable name of 1 to 64 characters")
    if ns.allow_remote and annotator is not None:
        raise OptionsError("--annotator with --allow-remote: everyone who opens the app with the token names "
                           "themselves in the page, and their labels carry that name; drop --annotator")
    token = ns.token
    if token is not None and not ns.allow_remote:
        raise OptionsError("--token is for --allow-remote (a loopback app needs no token)")
    if token is not None and (len(token) < MIN_TOKEN_CHARS or not token.isascii() or not token.isprintable()
                              or " " in token):
        raise OptionsError(f"--token must be at least {MIN_TOKEN_CHARS} printable ASCII characters without spaces "
                           "(or leave it out: one is generated)")
    try:
        keys = parse_keys(ns.keys)
    except KeysError as err:
        raise OptionsError(f"--keys: {err}") from err
    return AppOptions(Path(ns.dataset), annotator, bool(ns.allow_remote), ns.split, ns.queue,
                      int(ns.overlap_size), int(ns.overlap_seed), int(ns.min_view_ms), keys, token, ns.view)


def start_hint(argv: list[str]) -> tuple[str, str]:
    """How to start the app after an error about ``argv`` (installed, from a checkout), never suggesting a flag that
    ``argv``'s error refused: with ``--allow-remote`` each person names themselves in the page, so no ``--annotator``.
    """
    app = "--dataset DIR --allow-remote" if "--allow-remote" in argv else "--dataset DIR --annotator NAME"
    return f"gonogo-data label {app}", f"streamlit run labeling_app -- {app}"


def is_loopback(address: str | None) -> bool:
    """True when ``address`` only accepts connections from this machine.

    An unset or empty address is *not* loopback: Streamlit then listens on every interface.
    """
    if not address:
        return False
    host = address.strip().strip("[]").lower()
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def safe_command(options: AppOptions | None, port: int | None = None) -> str:
    """The exact command that starts the app bound to loopback with usage statistics off."""
    parts = ["streamlit", "run", "labeling_app", "--server.address", "127.0.0.1"]
    if port:
        parts += ["--server.port", str(port)]
    parts += ["--browser.gatherUsageStats", "false", "--"]
    if options is not None:
        parts += ["--dataset", str(options.dataset)]
        if options.annotator:
            parts += ["--annotator", options.annotator]
    else:
        parts += ["--dataset", "DIR", "--annotator", "NAME"]
    return shlex.join(parts)


def address_refusal(address: str | None, options: AppOptions | None, port: int | None = None) -> str | None:
    """Why the app refuses to serve on ``address`` (None when it may serve)."""
    if is_loopback(address) or (options is not None and options.allow_remote):
        return None
    where = f"`{address}`" if address else "every network interface (no `server.address` set)"
    return (f"This labelling app is listening on {where}, so anyone on the network could read the dataset and "
            f"write labels. Restart it bound to this machine:\n\n`{safe_command(options, port)}`\n\n"
            "or, to serve other machines on purpose, add `--allow-remote` after the `--`.")
