"""``gonogo-data label``: start the labelling app from the installed package, from any directory.

``streamlit run labeling_app`` needs the source checkout (Streamlit runs a script file, which an installed package
does not sit next to the working directory as); this command finds the installed ``streamlit_app.py`` and starts
the same app on it, bound to 127.0.0.1 with usage statistics off unless ``--allow-remote``. The app's own options
are checked first (:func:`labeling_app.options.parse_options`), so a wrong one is one error line, not a page.
The command then *becomes* the Streamlit server (``exec``): Ctrl-C or a signal to this process stops the server.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, error_line, handle_errors
from labeling_app.options import LABEL_VIEWS, QUEUE_KINDS, OptionsError, is_loopback, parse_options
from schemas.tables import SPLITS

if TYPE_CHECKING:
    View = str
    AppSplit = str
    Queue = str
else:
    View = choices("View", LABEL_VIEWS)
    AppSplit = choices("AppSplit", SPLITS)
    Queue = choices("Queue", QUEUE_KINDS)

SCRIPT = Path(__file__).resolve().parent / "streamlit_app.py"
DEFAULT_PORT = 8501  # Streamlit's own default


def app_arguments(dataset: Path, annotator: str | None, *, allow_remote: bool, token: str | None, view: str,
                  split: str, queue: str, keys: list[str] | None) -> list[str]:
    """The app's arguments (those after ``--`` of ``streamlit run``), as :func:`parse_options` reads them."""
    argv = ["--dataset", str(dataset)]
    if annotator is not None:
        argv += ["--annotator", annotator]
    if allow_remote:
        argv.append("--allow-remote")
    if token is not None:
        argv += ["--token", token]
    argv += ["--view", view, "--split", split, "--queue", queue]
    for k in keys or []:
        argv += ["--keys", k]
    return argv


def streamlit_command(app_argv: list[str], *, address: str, port: int) -> list[str]:
    """``python -m streamlit run <installed streamlit_app.py> <server flags> -- <app arguments>``."""
    return [sys.executable, "-m", "streamlit", "run", str(SCRIPT), "--server.address", address,
            "--server.port", str(port), "--browser.gatherUsageStats", "false", "--", *app_argv]


def register(app: typer.Typer) -> None:
    """Add ``label`` to the ``gonogo-data`` app."""

    @app.command("label")
    @handle_errors
    def label_command(
        dataset: Annotated[Path, typer.Option("--dataset", "-d", help="Dataset directory.")],
        annotator: Annotated[str | None, typer.Option(
            "--annotator", help="Who labels: stored with every label (not with --allow-remote: there each person "
            "names themselves in the page).")] = None,
        port: Annotated[int, typer.Option("--port", help="Port to serve on.")] = DEFAULT_PORT,
        allow_remote: Annotated[bool, typer.Option(
            "--allow-remote", help="Serve other machines (on --address, default every interface); needs the access "
            "token.")] = False,
        address: Annotated[str | None, typer.Option(
            "--address", help="Address to listen on (default: 127.0.0.1; with --allow-remote 0.0.0.0).")] = None,
        token: Annotated[str | None, typer.Option(
            "--token", help="Access token with --allow-remote (default: GONOGO_APP_TOKEN, else generated and "
            "printed).")] = None,
        view: Annotated[View, typer.Option(
            "--view", help="Label one frame at a time (single) or a page of thumbnails (grid).")] = "single",
        split: Annotated[AppSplit, typer.Option("--split", help="Split to start in.")] = "train",
        queue: Annotated[Queue, typer.Option("--queue", help="Queue to start in.")] = "candidates",
        keys: Annotated[list[str] | None, typer.Option(
            "--keys", help="Remap keys: action=key,... e.g. go=1,no_go=0,unsure=2.")] = None,
    ) -> None:
        """Start the labelling app in the browser (the same app as `streamlit run labeling_app` in a checkout).

        \b
        Example: gonogo-data label -d ds --annotator alice --view grid
        """
        argv = app_arguments(dataset, annotator, allow_remote=allow_remote, token=token, view=view, split=split,
                             queue=queue, keys=keys)
        try:
            parse_options(argv)
        except OptionsError as err:
            error_line(f"gonogo-data label: {err}")
            raise typer.Exit(code=2) from err
        if not dataset.is_dir():
            error_line(f"{dataset}: no such dataset directory; run gonogo-data ingest LOGS -d {dataset} first")
            raise typer.Exit(code=1)
        where = address or ("0.0.0.0" if allow_remote else "127.0.0.1")
        if not allow_remote and not is_loopback(where):
            error_line(f"--address {where}: not a loopback address; pass --allow-remote to serve other machines")
            raise typer.Exit(code=2)
        cmd = streamlit_command(argv, address=where, port=port)
        sys.stderr.write(f"starting the labelling app on http://{where}:{port}/ (Ctrl-C stops it)\n")
        sys.stderr.flush()
        os.execv(cmd[0], cmd)
