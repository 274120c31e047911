"""`gonogo-train choose`: pick a setting among fold sweeps on their validation buildings."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from clikit import handle_errors, split_list
from clikit.jsonout import echo_json


def register(app: typer.Typer) -> None:
    """Add the ``choose`` command to the ``gonogo-train`` app."""

    @app.command("choose")
    @handle_errors
    def choose(
        sweeps: Annotated[list[str], typer.Option(
            "--sweeps", help="Two or more fold sweep folders (`gonogo-train sweep --folds K`) over the same folds "
            "and seeds, one setting each, the current or simpler setting first (it wins a tie); comma-separated "
            "or repeated.")],
        variant: Annotated[str, typer.Option("--variant", help="The variant whose mean validation accuracy, at "
                                             "the cut its sweep chose on validation, decides.")] = "fc-RDF",
        tie_variant: Annotated[str, typer.Option(
            "--tie-variant", help="Within --margin, the variant whose mean validation AUROC decides; none: the "
            "order given decides.")] = "unsup-RD",
        by: Annotated[str, typer.Option(
            "--by", help="The primary figure: accuracy (the variant's mean validation accuracy at its sweep's cut) "
            "or auroc (its mean validation AUROC, the primary figure of an unsupervised variant).")] = "accuracy",
        margin: Annotated[float, typer.Option("--margin", help="Figures within this of the best one tie with it.",
                                              min=0.0)] = 0.005,
        report: Annotated[Path | None, typer.Option("--report", help="Also write the report (Markdown) to "
                                                    "this file.")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print the choice as one JSON object.")] = False,
    ) -> None:
        """Choose a setting among fold sweeps on their validation buildings only, by a rule fixed in advance,
        then show every candidate's test buildings, read after the choice.

        \b
        Example: gonogo-train choose --sweeps runs/cv,runs/cv-jitter
        Example: gonogo-train choose --sweeps runs/cv --sweeps runs/cv-2x --variant fc-RDF --tie-variant none
        Example: gonogo-train choose --sweeps runs/cv,runs/cv-2x --variant ens-unsup-R-own --by auroc --tie-variant none
        """
        from schemas.io import atomic_write_text
        from training.choose import ChoiceRule, choose_setting

        rule = ChoiceRule(variant=variant, tie_variant=None if tie_variant == "none" else tie_variant,
                          margin=margin, by=by)
        choice = choose_setting([Path(s) for s in split_list(sweeps)], rule)
        text = choice.render()
        if report is not None:
            atomic_write_text(report, text)
        if as_json:
            echo_json(choice)
            return
        typer.echo(text, nl=False)
