"""`gonogo-data`: the dataset command line (a thin layer over the pipeline library)."""

from __future__ import annotations

import typer

from clikit import add_global_options

app = typer.Typer(
    help="GoNoGo Data: robot logs -> curated, labelled GO / NO GO datasets.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


add_global_options(
    app, "GoNoGo Data: ingest robot logs, auto-label with Algorithm 1, split, label and build training sets.",
    name="gonogo-data",
)


def _register() -> None:
    # Each command family lives in its own module with a `register(app)` function.
    from labeling_app import launch as label_cli  # gonogo-data label: the one import of the app (a command line)
    from pipeline.cli import export as cli_export
    from pipeline.cli import ingest as cli_ingest
    from pipeline.cli import sets as cli_sets
    from simulator import cli as simulator_cli

    simulator_cli.register(app)
    cli_ingest.register(app)
    cli_sets.register(app)
    cli_export.register(app)
    label_cli.register(app)


_register()
