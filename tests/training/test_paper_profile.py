"""The paper profile (Tables I-III at 128x128, batch 100) runs a few steps on the CPU, so it never rots."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_checkpoint
from training.cli import app

SMOKE = ["threads=1", "gan.steps=2", "gan.pool_limit=12", "invgen.steps=1", "fc.epochs=2", "fc.subsets=RDF",
         "eval.unsup_subsets=RD", "eval.speed_seconds=0.05", "eval.speed_batch=2", "eval.n_grid=2"]


def test_paper_profile_smoke(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["all", "--dataset", str(gonet_dataset.layout.root), "--out", str(out), "--profile", "paper"]
    for item in SMOKE:
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    run = RunLayout(out)
    gan = load_checkpoint(run.gan_checkpoint, "gan")
    assert gan.step == 2 and gan.model_args["image_size"] == 128 and gan.model_args["width"] == 64
    assert gan.modules["discriminator"]["fc.weight"].shape == (2, 512 * 8 * 8)
    assert gan.extra["pool_size"] == 12 and gan.extra["batch_size"] == 12  # batch 100 needs a pool of 100
    head = load_checkpoint(run.checkpoint("fc-RDF"), "fc")
    assert head.modules["head"]["maps.R.weight"].shape == (1, 3 * 128 * 128)
    metrics = json.loads(run.metrics("fc-RDF").read_text())
    assert metrics["image_size"] == 128 and metrics["n_test"] > 0
    # trained and evaluated in float32 (bf16 is an override away), whatever the CPU offers
    assert "float32" in gan.extra["runtime"] and "bf16" not in gan.extra["runtime"]
    assert "float32" in metrics["hardware"] and "bf16" not in metrics["hardware"]
    # its card lists each place it follows the authors' code rather than Tables I-III
    card = run.model_card("fc-RDF").read_text()
    assert "follows Tables I-III" not in card
    for note in ("Generator output: linear, as in the authors' code", "Gen^-1 activations: ReLU, as in the authors'",
                 "Batch norm after the generator's first FC layer", "No batch norm on the first convolution"):
        assert note in card
