"""`gonogo-train sweep`: seeds into RUN_DIR/seed-K/, Table IV over seeds, resumption, and its errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from schemas.io import read_parquet
from schemas.layout import RunLayout
from schemas.tables import SWEEP_METRICS, TABLE4_SWEEP
from tests.factories import FactoryDataset
from tests.training.gonet_fixtures import TINY
from training.checkpoint import load_checkpoint, save_checkpoint
from training.cli import app
from training.errors import ConfigError
from training.sweep import aggregate, parse_seeds, schedule_lines, seed_config

# the tiny trainer settings plus fewer variants: two FC subsets and one unsupervised one
SWEEP_SETS = [*TINY, "fc.subsets=R,RDF", "eval.unsup_subsets=RD"]
VARIANTS = ("fc-R", "fc-RDF", "unsup-RD")


def _args(dataset: FactoryDataset, out: Path, *seeds: str) -> list[str]:
    args = ["sweep", "--dataset", str(dataset.layout.root), "--out", str(out), "--profile", "cpu"]
    for s in seeds:
        args += ["--seeds", s]
    for item in SWEEP_SETS:
        args += ["--set", item]
    return args


@pytest.fixture(scope="module")
def sweep_run(gonet_dataset: FactoryDataset, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A two-seed tiny sweep, made once through the CLI; returns RUN_DIR and the command's output."""
    out = tmp_path_factory.mktemp("sweep") / "sweep"
    result = CliRunner().invoke(app, _args(gonet_dataset, out, "0,1"))
    assert result.exit_code == 0, result.output
    return out, _text(result.output)


def _text(output: str) -> str:
    """The command's output with the console's line wrapping undone."""
    return " ".join(output.split())


def _metrics(run: RunLayout, variant: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(run.metrics(variant).read_text())
    return data


def test_sweep_writes_one_complete_run_folder_per_seed(sweep_run: tuple[Path, str]) -> None:
    out, output = sweep_run
    layout = RunLayout(out)
    assert not layout.config_json.exists()  # the sweep folder is not itself a run
    for seed in (0, 1):
        run = layout.seed_run(seed)
        assert run.root == out / f"seed-{seed}"
        info = json.loads(run.config_json.read_text())
        assert info["config"]["seed"] == seed and info["config"]["fc"]["subsets"] == ["R", "RDF"]
        assert run.gan_checkpoint.is_file() and run.invgen_checkpoint.is_file()
        for variant in VARIANTS:
            assert run.checkpoint(variant).is_file() and run.model_card(variant).is_file(), (seed, variant)
            assert _metrics(run, variant)["variant"] == variant
        assert run.table4_md.is_file() and run.table4_parquet.is_file()
    configs = [json.loads(layout.seed_run(s).config_json.read_text())["config"] for s in (0, 1)]
    assert {k: v for k, v in configs[0].items() if k != "seed"} == {k: v for k, v in configs[1].items() if k != "seed"}
    state = json.loads(layout.sweep_json.read_text())
    assert state["seeds_requested"] == [0, 1] and {state["seeds"][k]["status"] for k in ("0", "1")} == {"done"}
    # progress: which seed runs, out of how many, and an ETA once a seed has finished
    assert "seed 0 [1/2] running" in output and "ETA known once one has finished" in output
    assert "seed 1 [2/2] running" in output and "ETA" in output.split("seed 1 [2/2] running", 1)[1]
    assert "seed 1 [2/2] gan:" in output  # the stages' own lines say which seed they belong to


def test_sweep_table_matches_the_seeds_metrics(sweep_run: tuple[Path, str]) -> None:
    out, _ = sweep_run
    layout = RunLayout(out)
    rows = read_parquet(TABLE4_SWEEP, layout.table4_parquet).to_pylist()
    # the trivial reconstructors' rows come with every evaluation (training.baselines.reconstructor_rows)
    assert sorted({r["variant"] for r in rows}) == sorted([*VARIANTS, "recon-mean", "recon-nn", "recon-pca"])
    seen = set()
    for row in rows:
        values = [_metrics(layout.seed_run(s), row["variant"])[row["metric"]] for s in (0, 1)]
        assert row["n"] == 2 and row["seeds"] == "0,1"
        assert row["mean"] == pytest.approx(np.mean(values))
        assert row["std"] == pytest.approx(np.std(values, ddof=1))  # the sample standard deviation
        assert (row["min"], row["max"]) == (min(values), max(values))
        seen.add((row["variant"], row["metric"]))
    recon = {v for v in seen if v[0].startswith("recon-")}  # no speed is measured for them: no Hz / MB rows
    assert seen - recon == {(v, m) for v in VARIANTS for m in SWEEP_METRICS}  # every metric the runs record
    assert {m for _, m in recon} >= {"accuracy", "auroc", "recall_go", "recall_no_go"}
    by = {(r["variant"], r["metric"]): r for r in rows}
    assert by[("fc-RDF", "accuracy")]["paper_value"] == 0.9425  # Table IV, R+D+F
    assert by[("fc-RDF", "f1")]["paper_value"] == 0.9433 and by[("fc-RDF", "hz_batch1")]["paper_value"] == 89.69
    assert by[("unsup-RD", "recall_go")]["paper_value"] == 0.685
    assert by[("fc-R", "recall_no_go")]["paper_value"] is None and by[("fc-R", "auroc")]["paper_value"] is None
    assert by[("fc-RDF", "accuracy")]["paper_row"] == "GONet near-unsupervised: R+D+F"
    md = layout.table4_md.read_text()
    header = next(line for line in md.splitlines() if line.startswith("| Variant"))
    assert "best" not in header.lower() and "| n |" in header and "Accuracy | paper" in header
    assert "ddof = 1" in md and "on its own data" in md
    acc = by[("fc-RDF", "accuracy")]
    rdf_line = next(line for line in md.splitlines() if line.startswith("| `fc-RDF`"))
    assert f"{acc['mean']:.3f} ± {acc['std']:.3f} [{acc['min']:.3f}, {acc['max']:.3f}] | 0.9425" in rdf_line
    # each seed's schedule is in the table; no budget cut these (the tiny settings have none)
    for seed in (0, 1):
        gan = load_checkpoint(layout.seed_run(seed).gan_checkpoint)
        assert f"- seed {seed}: GAN {gan.step:,} of {gan.train_config.gan.steps:,} steps, Gen^-1 " in md
    assert "## Schedule per seed" in md and "stopped by" not in md


def test_schedule_lines_say_where_a_budget_cut_a_seed(sweep_run: tuple[Path, str], tmp_path: Path) -> None:
    out, _ = sweep_run
    run = RunLayout(tmp_path / "seed-7")
    run.gan_checkpoint.parent.mkdir(parents=True)
    ckpt = load_checkpoint(RunLayout(out).seed_run(0).gan_checkpoint)
    ckpt.config["gan"].update(steps=ckpt.step + 1000, budget_s=1.5)
    ckpt.elapsed_s = 1.6
    save_checkpoint(run.gan_checkpoint, ckpt)
    (line,) = schedule_lines([(7, run)])
    assert line == f"- seed 7: GAN {ckpt.step:,} of {ckpt.step + 1000:,} steps (**stopped by its 1.5 s budget**)"


def test_sweep_second_call_trains_nothing_and_a_half_seed_resumes(sweep_run: tuple[Path, str],
                                                                   gonet_dataset: FactoryDataset,
                                                                   tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    shutil.copytree(sweep_run[0], out)
    layout = RunLayout(out)
    files = [p for p in out.rglob("*") if p.is_file() and p.parent != out]
    before = {p: p.stat().st_mtime_ns for p in files}
    runner = CliRunner()
    result = runner.invoke(app, _args(gonet_dataset, out, "0", "1"))  # the seeds as a repeated option
    assert result.exit_code == 0, result.output
    assert "to train: none" in _text(result.output) and "trained now: none" in _text(result.output)
    assert {p: p.stat().st_mtime_ns for p in files} == before  # not one seed file touched
    assert layout.table4_parquet.is_file()

    # seed 1 left half-evaluated: the sweep hands it to `all`, which skips the finished GAN and Gen^-1 stages
    gan_token = load_checkpoint(layout.seed_run(1).gan_checkpoint).token
    layout.seed_run(1).metrics("unsup-RD").unlink()
    result = runner.invoke(app, _args(gonet_dataset, out, "0,1"))
    assert result.exit_code == 0, result.output
    assert "to train: 1;" in _text(result.output) and "seed 0 [1/2] finished earlier" in _text(result.output)
    assert "seed 1 [2/2] gan: already trained" in _text(result.output)
    assert load_checkpoint(layout.seed_run(1).gan_checkpoint).token == gan_token
    assert layout.seed_run(1).metrics("unsup-RD").is_file()
    assert all(p.stat().st_mtime_ns == t for p, t in before.items() if p.is_relative_to(layout.seed_dir(0)))

    # other settings: the finished seeds no longer match and are brought to them as `all` would (FC refit)
    result = runner.invoke(app, [*_args(gonet_dataset, out, "0"), "--set", "fc.epochs=4"])
    assert result.exit_code == 0, result.output
    assert "to train: 0;" in _text(result.output) and "seed 0 [1/1] gan: already trained" in _text(result.output)
    assert json.loads(layout.seed_run(0).config_json.read_text())["config"]["fc"]["epochs"] == 4
    rows = read_parquet(TABLE4_SWEEP, layout.table4_parquet).to_pylist()
    assert {r["seeds"] for r in rows} == {"0"} and {r["std"] for r in rows} == {None}  # one seed: no spread


def test_sweep_errors_are_one_line(gonet_dataset: FactoryDataset, tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, [*_args(gonet_dataset, tmp_path / "s", "0,1"), "--set", "seed=3"])
    assert result.exit_code == 1
    assert "error: --set seed: conflicts with --seeds" in _text(result.output)
    result = runner.invoke(app, _args(gonet_dataset, tmp_path / "s", "0,x"))
    assert result.exit_code == 2 and "'x' is not an integer seed" in _text(result.output)
    single = tmp_path / "single"
    single.mkdir()
    RunLayout(single).config_json.write_text("{}")
    result = runner.invoke(app, _args(gonet_dataset, single, "0"))
    assert result.exit_code == 1
    assert "holds a single training run (config.json), not a sweep; give the sweep another --out" in \
        _text(result.output)
    result = runner.invoke(app, ["sweep", "--out", str(tmp_path / "new"), "--seeds", "0"])
    assert result.exit_code == 1
    assert "no dataset given and no sweep there yet; pass --dataset DIR" in _text(result.output)
    assert not (tmp_path / "s").exists()


def test_parse_seeds_accepts_lists_and_repeats() -> None:
    assert parse_seeds(["0,1", "2"]) == (0, 1, 2)
    assert parse_seeds([" 4 , 7 "]) == (4, 7)
    for bad, match in ((["1,1"], "given twice"), (["-1"], "negative"), ([""], "no seed"), (["a"], "'a'")):
        with pytest.raises(ConfigError, match=match):
            parse_seeds(bad)
    assert seed_config("cpu", ["gan.steps=3"], 5).seed == 5


def _write(run: RunLayout, variant: str, **values: Any) -> None:
    base = {"variant": variant, "accuracy": 0.5, "precision": 0.5, "recall": 0.5, "f1": 0.5, "recall_go": 0.5,
            "recall_no_go": 0.5, "auroc": None, "hz_batch1": 10.0, "hz_batched": 20.0, "peak_mem_mb": 5.0,
            "n_test": 10}
    run.metrics(variant).parent.mkdir(parents=True, exist_ok=True)
    run.metrics(variant).write_text(json.dumps({**base, **values}))


def test_aggregate_counts_each_metric_over_the_seeds_that_have_it(tmp_path: Path) -> None:
    layout = RunLayout(tmp_path)
    _write(layout.seed_run(3), "fc-RDF", accuracy=0.9, auroc=0.95)
    _write(layout.seed_run(3), "trivial", accuracy=0.6)
    _write(layout.seed_run(5), "fc-RDF", accuracy=0.7)
    _write(layout.seed_run(8), "fc-RDF", accuracy=0.8, auroc=0.85)
    out = {v.variant: v for v in aggregate([(s, layout.seed_run(s)) for s in (3, 5, 8)])}
    assert list(out) == ["fc-RDF", "trivial"]
    acc = out["fc-RDF"].metric("accuracy")
    assert acc is not None and acc.seeds == (3, 5, 8) and acc.n == 3
    assert acc.mean == pytest.approx(0.8) and acc.std == pytest.approx(0.1) and (acc.min, acc.max) == (0.7, 0.9)
    auroc = out["fc-RDF"].metric("auroc")
    assert auroc is not None and auroc.seeds == (3, 8) and auroc.std == pytest.approx(np.std([0.95, 0.85], ddof=1))
    triv = out["trivial"]
    assert triv.paper_row is None and triv.metric("auroc") is None
    t_acc = triv.metric("accuracy")
    assert t_acc is not None and t_acc.n == 1 and t_acc.std is None and t_acc.paper is None
