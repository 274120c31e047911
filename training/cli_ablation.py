"""`gonogo-train ablation`: train what is missing in a run directory and write the full Table IV."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, handle_errors, split_list
from training.config import PROFILES

if TYPE_CHECKING:
    Profile = str
else:
    Profile = choices("Profile", PROFILES)


def register(app: typer.Typer) -> None:
    """Add the ``ablation`` command to the ``gonogo-train`` app."""

    @app.command("ablation")
    @handle_errors
    def ablation(
        dataset: Annotated[Path, typer.Option("--dataset", "-d",
                                              help="Dataset directory DIR (with materialised sets).")],
        out: Annotated[Path, typer.Option("--out", help="Run directory RUN_DIR; existing parts are reused.")],
        profile: Annotated[Profile, typer.Option(
            "--profile", help="cpu (2-core budgets) or paper (Tables I-III), for a new RUN_DIR; an existing run "
                              "keeps its stored config.")] = "cpu",
        anogan_steps: Annotated[int, typer.Option("--anogan-steps", min=1, help="Adam steps of AnoGAN's z search.")]
        = 500,
        anogan_images: Annotated[
            int | None,
            typer.Option("--anogan-images", min=0,
                         help="Score AnoGAN on a seeded, balanced subset of this many test images, 0 = all "
                              "(default: 120 for cpu, all for paper)."),
        ] = None,
        resnet_weights_50: Annotated[
            Path | None,
            typer.Option("--resnet-weights-50", help="ImageNet ResNet-50 state dict (.pth, torchvision names)."),
        ] = None,
        resnet_weights_152: Annotated[
            Path | None,
            typer.Option("--resnet-weights-152", help="ImageNet ResNet-152 state dict (.pth, torchvision names)."),
        ] = None,
        resnet_input_size: Annotated[
            int, typer.Option("--resnet-input-size", min=32, help="ResNet input side (224 as in the paper; "
                              "smaller only for smoke tests).")
        ] = 224,
        variants: Annotated[
            list[str] | None,
            typer.Option("--variants", help="Only these variants (comma-separated or repeated); default: all."),
        ] = None,
        retrain: Annotated[
            bool, typer.Option("--retrain", help="Re-train baselines whose metrics exist already.")
        ] = False,
        seed: Annotated[int, typer.Option("--seed", help="Seed of the subsets and baselines.")] = 0,
        sets: Annotated[
            list[str] | None,
            typer.Option("--set", help="GONet config override section.key=value (repeatable), as for `all`."),
        ] = None,
    ) -> None:
        """Train every Table IV variant missing in RUN_DIR (GONet and baselines) and write table4.md/.parquet."""
        from training.ablation import AblationOptions, run_ablation

        options = AblationOptions(
            dataset=dataset, run_dir=out, profile=profile, anogan_steps=anogan_steps, anogan_images=anogan_images,
            resnet_weights_50=resnet_weights_50, resnet_weights_152=resnet_weights_152,
            resnet_input_size=resnet_input_size, variants=tuple(split_list(variants)), retrain=retrain, seed=seed,
            overrides=tuple(sets or ()),
        )
        result = run_ablation(options)
        for line in result.summary_lines():
            typer.echo(line)
