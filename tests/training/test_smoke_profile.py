"""`--profile smoke`: `gonogo-train all` end to end as a set-up check, whose cards say its figures mean nothing."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.cli import app
from training.config import resolve_config


def test_smoke_profile_is_small_and_has_no_budget() -> None:
    cfg = resolve_config("smoke")
    assert cfg.profile == "smoke"
    assert cfg.model.image_size == 32
    assert cfg.gan.steps <= 50 and cfg.invgen.steps <= 50
    assert cfg.gan.budget_s == cfg.invgen.budget_s == cfg.fc.budget_s == 0


def test_cpu_profile_runs_its_schedule_in_steps_without_a_budget() -> None:
    cfg = resolve_config("cpu")
    assert (cfg.gan.steps, cfg.invgen.steps) == (1200, 1100)
    assert cfg.gan.budget_s == cfg.invgen.budget_s == cfg.fc.budget_s == 0


def test_smoke_run_ends_to_end_and_every_card_says_its_figures_mean_nothing(gonet_dataset: FactoryDataset,
                                                                          tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["all", "--dataset", str(gonet_dataset.layout.root), "--out", str(out),
                                      "--profile", "smoke", "--set", "threads=1", "--set", "fc.subsets=F,RDF",
                                      "--set", "eval.unsup_subsets=RD"])
    assert result.exit_code == 0, result.output
    assert "WARNING: smoke profile: a set-up check; these figures mean nothing" in result.output
    run = RunLayout(out)
    for variant in ("fc-F", "fc-RDF", "unsup-RD"):
        body = run.model_card(variant).read_text().split("\n---\n", 1)[1].lstrip()
        assert body.startswith("**SMOKE PROFILE: a set-up check"), variant
    assert "(SMOKE PROFILE: THESE FIGURES MEAN NOTHING)" in run.table4_md.read_text().splitlines()[0]
