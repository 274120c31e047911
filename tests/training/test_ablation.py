"""`gonogo-train ablation` end to end through the CLI: trains what is missing, reuses the rest, writes Table IV."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from schemas.io import read_parquet
from schemas.layout import RunLayout
from schemas.tables import TABLE4
from tests.factories import FactoryDataset
from tests.training.gonet_fixtures import TINY
from training.baselines.resnet import ResNet
from training.card import read_front_matter
from training.cli import app
from training.data import load_labeled
from training.inference import load_classifier
from training.variants import CANONICAL_VARIANTS

runner = CliRunner()


def _args(ds: FactoryDataset, out: Path, *extra: str) -> list[str]:
    args = ["ablation", "--dataset", str(ds.layout.root), "--out", str(out), "--anogan-steps", "3",
            "--anogan-images", "6", "--resnet-input-size", "32", "--set", "fc.flips=false", *extra]
    for item in TINY:
        args += ["--set", item]
    return args


@pytest.fixture(scope="module")
def resnet50_weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A torchvision-named ResNet-50 state dict on disk (seeded weights standing in for ImageNet's)."""
    with torch.device("meta"):
        model = ResNet(50)
    model = model.to_empty(device="cpu")
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for name, t in model.state_dict().items():
            if t.is_floating_point():
                t.copy_(torch.ones_like(t) if name.endswith(("running_var", "bn3.weight")) and "layer" in name
                        else 0.02 * torch.randn(t.shape, generator=g))
    path = tmp_path_factory.mktemp("weights") / "resnet50.pth"
    torch.save(model.state_dict(), path)
    return path


def test_ablation_cli_trains_missing_baselines_and_writes_table4(
        gonet_dataset: FactoryDataset, run_copy: Path, resnet50_weights: Path) -> None:
    run = RunLayout(run_copy)
    gonet_before = {v: run.metrics(v).stat().st_mtime_ns for v in ("fc-RDF", "unsup-RD")}
    result = runner.invoke(app, _args(gonet_dataset, run_copy, "--resnet-weights-50", str(resnet50_weights),
                                      "--variants", "fc-RDF,unsup-RD,resnet50,resnet152,anogan-RD,trivial"))
    assert result.exit_code == 0, result.output
    # the GONet rows existed: reused, not retrained
    assert {v: run.metrics(v).stat().st_mtime_ns for v in gonet_before} == gonet_before
    for v in ("resnet50", "resnet152", "anogan-RD", "trivial"):
        assert run.metrics(v).is_file() and run.checkpoint(v).is_file() and run.model_card(v).is_file()
    # the ResNet without weights says so loudly: in the output, the notes, the table and its card
    assert "WARNING" in result.output and "resnet152: RANDOM INIT" in result.output
    r152 = json.loads(run.metrics("resnet152").read_text())
    r50 = json.loads(run.metrics("resnet50").read_text())
    assert r152["notes"].startswith("RANDOM INIT") and r152["random_init"] is True
    assert r50["random_init"] is False and "ImageNet weights resnet50.pth" in r50["notes"]
    card = run.model_card("resnet152").read_text()
    assert "WARNING: RANDOM INITIALISATION" in card and "random-init" in read_front_matter(run.model_card(
        "resnet152"))["tags"]
    md = run.table4_md.read_text()
    assert "WARNING: `resnet152` ran from RANDOM INITIALISATION" in md
    assert "WARNING: `resnet50`" not in md
    rows = read_parquet(TABLE4, run.table4_parquet).to_pylist()
    variants = [r["variant"] for r in rows]
    assert variants == [v for v in CANONICAL_VARIANTS if v in variants]  # the paper's order
    assert {"fc-RDF", "unsup-RD", "fc-R", "resnet50", "resnet152", "anogan-RD", "trivial"} <= set(variants)
    anogan = next(r for r in rows if r["variant"] == "anogan-RD")
    assert anogan["n_test"] == 6 and "3 Adam steps" in anogan["notes"]
    assert run.figure("table4").is_file()
    # the baseline's checkpoint (plus the weights file it names) rebuilds the classifier: same test accuracy
    test = load_labeled(gonet_dataset.layout, "test")
    probs = load_classifier(run.root, "resnet50", device="cpu").predict_go(test.images.permute(0, 2, 3, 1).numpy())
    assert float(np.mean((probs >= 0.5) == test.go.numpy())) == pytest.approx(r50["accuracy"], abs=1.5 / len(test))
    # a second call trains nothing and prints the same table
    again = runner.invoke(app, _args(gonet_dataset, run_copy, "--variants", "resnet50,trivial"))
    assert again.exit_code == 0, again.output
    assert json.loads(run.metrics("resnet50").read_text()) == r50


def test_ablation_cli_retrains_a_missing_gonet_variant(gonet_dataset: FactoryDataset, run_copy: Path) -> None:
    run = RunLayout(run_copy)
    run.metrics("fc-RD").unlink()
    gan_before = run.gan_checkpoint.stat().st_mtime_ns
    result = runner.invoke(app, _args(gonet_dataset, run_copy, "--variants", "fc-RD"))
    assert result.exit_code == 0, result.output
    assert run.metrics("fc-RD").is_file()
    assert run.gan_checkpoint.stat().st_mtime_ns == gan_before  # the complete GAN stage was skipped
    assert "fc-RD" in run.table4_md.read_text()


def test_ablation_cli_reports_bad_arguments(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    result = runner.invoke(app, _args(gonet_dataset, tmp_path / "run", "--variants", "fc-XYZ"))
    assert result.exit_code == 1
    assert "error: --variants: unknown variants ['fc-XYZ']; use some of" in result.output
    result = runner.invoke(app, _args(gonet_dataset, tmp_path / "run", "--resnet-weights-50",
                                      str(tmp_path / "none.pth")))
    assert result.exit_code == 1
    assert f"error: {tmp_path / 'none.pth'}: --resnet-weights-50: file not found" in result.output
    result = runner.invoke(app, _args(gonet_dataset, tmp_path / "run", "--profile", "gpu"))
    assert result.exit_code == 2 and "'gpu' is not one of 'cpu', 'paper'" in result.output
