"""`gonogo-train rank`: order the train NO GO candidate queue by a trained run's score (written by the data layer)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, handle_errors

ORDERS = ("random", "anomaly", "model")
if TYPE_CHECKING:
    Order = str
else:
    Order = choices("Order", ORDERS)


def register(app: typer.Typer) -> None:
    """Add the ``rank`` command to the ``gonogo-train`` app."""

    @app.command("rank")
    @handle_errors
    def rank(
        dataset: Annotated[Path, typer.Option("--dataset", "-d", help="Dataset directory.")],
        model: Annotated[Path | None, typer.Option("--model", help="Training run RUN_DIR that scores the "
                                                   "candidates (with --order anomaly|model).")] = None,
        order: Annotated[Order, typer.Option(
            "--order", help="anomaly (the unsupervised anomaly score of --model's GAN and Gen^-1, trainable before "
            "any label), model (P(NO GO) of its FC variant) or random (the seeded order back). Val and test always "
            "stay random.")] = "anomaly",
        variant: Annotated[str, typer.Option(help="FC variant for --order model.")] = "fc-RDF",
    ) -> None:
        """Rank the train NO GO candidates by a model, highest score first, then label them in that order.

        \b
        Example: gonogo-train rank --model runs/unsup --dataset DIR --order anomaly
        Example: gonogo-train rank --model runs/demo --dataset DIR --order model --variant fc-RDF
        """
        if order in ("anomaly", "model") and model is None:
            raise typer.BadParameter(f"--order {order} needs --model RUN_DIR (a training run)",
                                     param_hint="--model")
        from pipeline.dataset.directory import open_dataset
        from training.ranking import rank_candidates

        typer.echo(rank_candidates(open_dataset(dataset, write=True), order, model, variant).render())
