"""`gonogo-train export`: one trained variant as an ONNX or ``torch.export`` file, with its input contract."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, handle_errors
from schemas.model_contract import FORMATS

if TYPE_CHECKING:
    ModelFormat = str
else:
    ModelFormat = choices("ModelFormat", FORMATS)


def register(app: typer.Typer) -> None:
    """Add the ``export`` command to the ``gonogo-train`` app."""

    @app.command("export")
    @handle_errors
    def export(
        model: Annotated[list[Path], typer.Option("--model", help="Training run folder (RUN_DIR); repeat it with "
                                                  "each seed's run to export their seed ensemble as one graph "
                                                  "(ens-VARIANT, the mean logit).")],
        out: Annotated[Path, typer.Option("--out", help="File to write (.onnx or .pt2); FILE.json is written "
                                          "beside it.")],
        variant: Annotated[str, typer.Option("--variant", help="Trained variant to export.")] = "fc-RDF",
        fmt: Annotated[ModelFormat, typer.Option("--format", help="onnx (onnxruntime) or pt2 (torch.export).")
                       ] = "onnx",
        dataset: Annotated[Path | None, typer.Option("--dataset", "-d", help="The run's dataset, if it moved (the "
                                                     "input contract and the check frames come from it).")] = None,
        building: Annotated[str | None, typer.Option("--building", help="A calibrated variant: bake this "
                                                     "building's statistics (default: the train buildings' "
                                                     "pooled ones).")] = None,
    ) -> None:
        """Export a variant: uint8 RGB N x 3 x S x S in, probability of GO out, checked against PyTorch.

        \b
        Example: gonogo-train export --model runs/demo --variant fc-RDF --format onnx --out fc-RDF.onnx
                 gonogo-train export --model runs/s0 --model runs/s1 --out ens-fc-RDF.onnx
        """
        from training.export import PARITY_TOL, export_ensemble, export_variant

        if len(model) > 1:
            if building is not None:
                raise typer.BadParameter("a seed ensemble is of uncalibrated variants: it has no building's "
                                         "statistics to bake", param_hint="--building")
            result = export_ensemble(model, variant, fmt, out, dataset=dataset)
        else:
            result = export_variant(model[0], variant, fmt, out, dataset=dataset, building=building)
        m = result.manifest
        c = m.contract
        crops = "; ".join(crop.describe() for crop in c.crops)
        typer.echo(f"{m.variant} -> {result.path} ({fmt}, {result.bytes / 1e6:.1f} MB, {result.seconds:.1f} s)")
        typer.echo(f"input: uint8 RGB N x 3 x {c.image_size} x {c.image_size} (N dynamic); output: p_go, GO when "
                   f">= {m.threshold:g}; sampled at {c.sample_rate_hz:g} Hz; crop {crops}")
        if m.calibration.get("mode", "none") != "none":
            typer.echo(f"calibration {m.calibration['mode']}: {m.calibration.get('statistics')}")
        p = result.parity
        typer.echo(f"checked under its runtime against PyTorch (float32) on {p.source}: max |dp| "
                   f"{p.max_abs_diff:.1e} (< {PARITY_TOL:g}), {p.decision_mismatches} decisions differ, "
                   f"{p.near_threshold} within {PARITY_TOL:g} of the threshold")
        typer.echo(f"wrote {result.path} and {result.manifest_path}")
