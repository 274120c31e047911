"""`gonogo-train` end to end on a tiny factory dataset, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
from typer.testing import CliRunner

from schemas.layout import RunLayout
from schemas.tables import TABLE4
from tests.factories import FactoryDataset, make_dataset
from tests.training.gonet_fixtures import TINY
from training.checkpoint import load_checkpoint
from training.cli import app

VARIANTS = ("fc-R", "fc-D", "fc-F", "fc-RD", "fc-RF", "fc-DF", "fc-RDF", "unsup-R", "unsup-D", "unsup-RD")
FIGURES = ("training_curves", "reconstruction_go", "reconstruction_no_go", "saliency_go", "fc_weights_R",
           "anomaly_score", "gan_samples")


def _tiny_args() -> list[str]:
    out: list[str] = []
    for item in TINY:
        out += ["--set", item]
    return out


def test_all_writes_every_variant_table_figures_and_config(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    keys = [n for n in TABLE4.names if not n.startswith("paper_") and n != "chance_flag"]  # the table derives it
    for variant in VARIANTS:
        assert run.checkpoint(variant).exists(), variant
        metrics = json.loads(run.metrics(variant).read_text())
        assert list(metrics)[: len(keys)] == keys or set(keys) <= set(metrics)
        assert metrics["variant"] == variant and metrics["n_test"] == metrics["n_go"] + metrics["n_no_go"] > 0
        assert 0.0 <= metrics["accuracy"] <= 1.0 and metrics["hz_batch1"] > 0 and metrics["hz_batched"] > 0
        assert metrics["peak_mem_mb"] > 0
        assert "mean_R_s_go" in metrics and "mean_R_s_no_go" in metrics
        assert run.model_card(variant).exists()
    unsup = json.loads(run.metrics("unsup-RD").read_text())
    assert unsup["method"] == "unsupervised" and unsup["paper_threshold"] == 0.17
    assert set(unsup["paper_threshold_metrics"]) >= {"accuracy", "recall_go", "recall_no_go"}
    for name in FIGURES:
        assert run.figure(name).stat().st_size > 1000, name
    assert run.table4_md.exists()
    table = pq.read_table(run.table4_parquet).to_pydict()
    assert set(VARIANTS) <= set(table["variant"])
    info = json.loads(run.config_json.read_text())
    train_lab = pq.read_table(gonet_dataset.layout.labeled("train")).to_pydict()
    assert info["data"]["splits"]["train"]["labels_fingerprint"] == train_lab["labels_fingerprint"][0]
    assert info["data"]["splits"]["train"]["split_fingerprint"] == train_lab["split_fingerprint"][0]
    assert info["data"]["splits"]["test"]["buildings"] == ["gamma"]
    assert info["config"]["model"]["image_size"] == 32


def test_finished_stages_are_skipped(run_copy: Path) -> None:
    before = load_checkpoint(RunLayout(run_copy).gan_checkpoint)
    for stage in ("gan", "invgen"):
        result = CliRunner().invoke(app, [stage, "--out", str(run_copy), *_tiny_args()])
        assert result.exit_code == 0, result.output
        assert "already trained" in result.output
    after = load_checkpoint(RunLayout(run_copy).gan_checkpoint)
    assert after.token == before.token and after.step == before.step


def test_gan_resumes_from_its_checkpoint(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    out = tmp_path / "run"
    base = ["gan", "--dataset", str(gonet_dataset.layout.root), "--out", str(out), *_tiny_args()]
    runner = CliRunner()
    assert runner.invoke(app, [*base, "--set", "gan.steps=3"]).exit_code == 0
    first = load_checkpoint(RunLayout(out).gan_checkpoint, "gan")
    assert first.step == 3 and first.done and len(first.history["loss_d"]) == 3
    result = runner.invoke(app, [*base, "--set", "gan.steps=5"])
    assert result.exit_code == 0, result.output
    second = load_checkpoint(RunLayout(out).gan_checkpoint, "gan")
    assert second.step == 5 and len(second.history["loss_d"]) == 5
    assert second.token != first.token  # new weights, so stages built on the old ones are detected
    assert second.history["loss_d"][:3] == first.history["loss_d"]
    # Adam's step counters continued from the saved optimiser state
    state = second.optimizers["discriminator"]["state"]
    assert int(next(iter(state.values()))["step"]) == 5
    assert not all(
        bool((first.modules["generator"][k] == v).all()) for k, v in second.modules["generator"].items()
        if v.is_floating_point())


def test_gan_budget_stops_training(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["gan", "--dataset", str(gonet_dataset.layout.root), "--out", str(out),
                                      *_tiny_args(), "--set", "gan.steps=100000", "--set", "gan.budget_s=0.5"])
    assert result.exit_code == 0, result.output
    ckpt = load_checkpoint(RunLayout(out).gan_checkpoint, "gan")
    assert ckpt.done and 0 < ckpt.step < 100000 and ckpt.elapsed_s >= 0.5
    # a schedule cut by the budget is said, with the way to the full one, now and whenever the stage is reused
    said = f"WARNING: gan: its 0.5 s budget stopped it at {ckpt.step:,} of 100,000 steps"
    assert said in " ".join(result.output.split()) and "gan.budget_s=0" in result.output
    again = CliRunner().invoke(app, ["gan", "--dataset", str(gonet_dataset.layout.root), "--out", str(out),
                                     *_tiny_args(), "--set", "gan.steps=100000", "--set", "gan.budget_s=0.5"])
    assert again.exit_code == 0 and "already trained" in again.output and said in " ".join(again.output.split())


def test_invgen_without_gan_is_one_error_line(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["invgen", "--dataset", str(gonet_dataset.layout.root),
                                      "--out", str(tmp_path / "run")])
    assert result.exit_code == 1
    assert result.output.strip().startswith("error: ") and "checkpoint not found" in result.output
    assert "Traceback" not in result.output


def test_gan_without_sets_is_one_error_line(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("a", "b"), frames_per_recording=24)
    result = CliRunner().invoke(app, ["gan", "--dataset", str(ds.layout.root), "--out", str(tmp_path / "run")])
    assert result.exit_code == 1
    assert "labeled set not found" in result.output and "gonogo-data sets" in result.output


def test_bad_override_is_one_error_line(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["gan", "--dataset", str(gonet_dataset.layout.root), "--out",
                                      str(tmp_path / "run"), "--set", "gan.stepz=3"])
    assert result.exit_code == 1 and "error: gan.stepz: unknown config key" in result.output


def test_other_architecture_in_same_run_is_refused(run_copy: Path, gonet_dataset: FactoryDataset) -> None:
    result = CliRunner().invoke(app, ["gan", "--dataset", str(gonet_dataset.layout.root), "--out", str(run_copy),
                                      "--profile", "cpu"])
    assert result.exit_code == 1 and "another architecture" in result.output


def test_evaluate_rereads_the_run(run_copy: Path) -> None:
    run = RunLayout(run_copy)
    run.metrics("fc-R").unlink()
    result = CliRunner().invoke(app, ["evaluate", "--model", str(run_copy), "--variants", "fc-R,unsup-RD",
                                      "--set", "eval.speed_seconds=0.02", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert run.metrics("fc-R").exists() and "fc-R" in result.output
    assert "deprecated" not in result.stderr


def test_evaluate_json_is_one_object_per_variant(run_copy: Path) -> None:
    result = CliRunner().invoke(app, ["evaluate", "--model", str(run_copy), "--variants", "fc-R", "--json",
                                      "--set", "eval.speed_seconds=0.02", "--no-figures"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["run"] == str(run_copy) and [v["variant"] for v in doc["variants"]] == ["fc-R"]
    assert 0.0 <= doc["variants"][0]["accuracy"] <= 1.0


def test_evaluate_hub_dataset_id_goes_into_the_cards_and_stays(run_copy: Path) -> None:
    from training.card import read_front_matter

    run = RunLayout(run_copy)
    args = ["evaluate", "--model", str(run_copy), "--variants", "fc-R", "--set", "eval.speed_seconds=0.02",
            "--no-figures"]
    result = CliRunner().invoke(app, [*args, "--hub-dataset-id", "my-lab/gonogo-office"])
    assert result.exit_code == 0, result.output
    assert read_front_matter(run.model_card("fc-R"))["datasets"] == ["my-lab/gonogo-office"]
    assert json.loads(run.config_json.read_text())["hub_dataset_id"] == "my-lab/gonogo-office"
    assert CliRunner().invoke(app, args).exit_code == 0  # a later evaluate keeps the run's id
    assert read_front_matter(run.model_card("fc-R"))["datasets"] == ["my-lab/gonogo-office"]
    bad = CliRunner().invoke(app, [*args, "--hub-dataset-id", "my lab/x"])
    assert bad.exit_code == 2 and "is not a Hugging Face dataset id; use OWNER/NAME" in bad.output


def test_evaluate_still_takes_the_old_out_spelling_with_a_warning(run_copy: Path) -> None:
    result = CliRunner().invoke(app, ["evaluate", "--out", str(run_copy), "--variants", "fc-R",
                                      "--set", "eval.speed_seconds=0.02", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "warning: --out on evaluate is deprecated (a run to read is --model); use --model RUN_DIR" in result.stderr
    assert "--out" not in CliRunner().invoke(app, ["evaluate", "-h"]).output  # hidden


def test_evaluate_needs_the_run_to_read() -> None:
    result = CliRunner().invoke(app, ["evaluate"])
    assert result.exit_code == 2 and "--model RUN_DIR" in result.output


def test_every_command_has_help() -> None:
    runner = CliRunner()
    for cmd in ("gan", "invgen", "fc", "evaluate", "all"):
        result = runner.invoke(app, [cmd, "--help"])
        assert result.exit_code == 0 and ("--model" if cmd == "evaluate" else "--out") in result.output
