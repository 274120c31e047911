"""The chance check: a model no better than a coin on a held-out building says so, in the log, card and table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
from typer.testing import CliRunner

from schemas.layout import RunLayout
from tests.training.gonet_fixtures import TINY
from training.chance import ChanceFlag, card_alert, check_building, check_split, flags_of, table_flag
from training.checkpoint import load_checkpoint, save_checkpoint
from training.cli import app

GO = np.array([True] * 10 + [False] * 10)


def test_a_building_ranked_backwards_is_flagged_with_its_auroc() -> None:
    score = np.where(GO, 0.2, 0.8) + np.linspace(0, 0.01, 20)
    pred = np.arange(20) % 2 == 0  # both classes called: only the AUROC rule fires
    flags = check_building("fc-RDF", "val", "building_d", GO, pred, score)
    assert [f.rule for f in flags] == ["auroc"]
    assert flags[0].figure == "AUROC 0.000"
    assert flags[0].line().startswith("WARNING: fc-RDF is no better than chance on validation building "
                                      "building_d: AUROC 0.000")


def test_one_class_for_95_percent_of_the_frames_is_flagged_even_with_a_good_ranking() -> None:
    score = np.where(GO, 0.4, 0.1)  # perfect ranking, cut above every frame
    pred = np.zeros(20, bool)
    pred[0] = True  # 19 of 20 NO GO = 95 %
    flags = check_building("fc-F", "test", "e", GO, pred, score)
    assert [f.rule for f in flags] == ["one_class"]
    assert flags[0].figure == "NO GO for 95% of 20 frames"
    pred[1] = True  # 90 %: not flagged
    assert check_building("fc-F", "test", "e", GO, pred, score) == []


def test_a_ranking_that_inverts_against_the_holdout_is_flagged_as_inverted() -> None:
    score = np.where(GO, 0.1, 0.9)
    pred = np.arange(20) % 2 == 0
    flags = check_building("fc-F", "test", "e", GO, pred, score, holdout_auroc=1.0)
    assert [f.rule for f in flags] == ["inverted", "auroc"]
    assert "hold-out recording AUROC 1.000 -> e AUROC 0.000" in flags[0].line()
    # a hold-out that was itself backwards is no inversion
    assert [f.rule for f in check_building("fc-F", "test", "e", GO, pred, score, holdout_auroc=0.3)] == ["auroc"]


def test_each_building_is_checked_on_its_own() -> None:
    """A pooled AUROC above 0.5 can hide one building scored backwards."""
    go = np.concatenate([GO, GO])
    score = np.concatenate([np.where(GO, 0.9, 0.1), np.where(GO, 0.45, 0.55)])
    pred = np.arange(40) % 2 == 0
    buildings = ["a"] * 20 + ["b"] * 20
    flags = check_split("fc-R", "val", buildings, go, pred, score)
    assert [(f.building, f.rule) for f in flags] == [("b", "auroc")]


def test_one_class_buildings_have_no_auroc_and_empty_buildings_no_flag() -> None:
    go = np.ones(10, bool)
    assert [f.rule for f in check_building("v", "test", "x", go, go, np.ones(10))] == ["one_class"]
    assert check_building("v", "test", "x", go[:0], go[:0], np.ones(0)) == []


def test_flags_round_trip_through_metrics_and_render_for_card_and_table() -> None:
    f = ChanceFlag("fc-RDF", "val", "building_d", "auroc", "AUROC 0.016")
    metrics = {"chance": {"flags": [f.to_dict()], "ok": False}}
    assert flags_of(metrics) == [f]
    assert flags_of({}) == []
    assert card_alert([f]).startswith("**WARNING: this model is no better than chance")
    assert card_alert([]) == ""
    assert table_flag([f]) == "CHANCE: val building_d AUROC 0.016"
    assert table_flag([]) is None


def _invert_head(run: Path, variant: str) -> None:
    """Negate the FC layer's final map: the logit changes sign, so the ranking and every call invert."""
    path = RunLayout(run).checkpoint(variant)
    ckpt = load_checkpoint(path)
    head = ckpt.modules["head"]
    head["combine.weight"] = -head["combine.weight"]
    head["combine.bias"] = -head["combine.bias"]
    ckpt.modules["head"] = {k: torch.as_tensor(v) for k, v in head.items()}
    save_checkpoint(path, ckpt)


def test_an_evaluation_warns_in_log_card_and_table_when_a_variant_is_no_better_than_chance(run_copy: Path) -> None:
    run = RunLayout(run_copy)
    auroc = json.loads(run.metrics("fc-RDF").read_text())["auroc"]
    if auroc >= 0.5:  # make it worse than a coin on the test building
        _invert_head(run_copy, "fc-RDF")
    result = CliRunner().invoke(app, ["evaluate", "--out", str(run_copy), "--no-figures", "--set", "threads=1"])
    assert result.exit_code == 0, result.output
    metrics = json.loads(run.metrics("fc-RDF").read_text())
    assert metrics["auroc"] < 0.5
    assert metrics["chance"]["checked"]["test"] == ["gamma"]
    assert not metrics["chance"]["ok"]
    assert f"WARNING: fc-RDF is no better than chance on test building gamma: AUROC {metrics['auroc']:.3f}" \
        in result.output
    body = run.model_card("fc-RDF").read_text().split("\n---\n", 1)[1].lstrip()
    assert body.startswith("**WARNING: this model is no better than chance on a held-out building (test building "
                           "gamma: AUROC")
    table = pq.read_table(run.table4_parquet).to_pylist()
    row = next(r for r in table if r["variant"] == "fc-RDF")
    assert row["chance_flag"].startswith("CHANCE: test gamma AUROC")
    md = run.table4_md.read_text()
    assert "**CHANCE: test gamma AUROC" in md
    assert "> **WARNING: no better than chance on a held-out building**" in md


def test_cut_run_says_so_on_card_table_title_and_last_line(gonet_dataset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "run"
    args = ["all", "--dataset", str(gonet_dataset.layout.root), "--out", str(out), "--profile", "cpu"]
    for item in [*TINY, "gan.steps=100000", "gan.budget_s=0.3", "fc.subsets=F", "eval.unsup_subsets=R"]:
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("WARNING: these figures come from a cut run (gan: ")
    run = RunLayout(out)
    body = run.model_card("fc-F").read_text().split("\n---\n", 1)[1].lstrip()
    assert body.startswith("**FIGURES FROM A CUT RUN: a wall-clock budget stopped gan: ")
    assert run.table4_md.read_text().startswith("# Table IV on this dataset (FIGURES FROM A CUT RUN: gan: ")
    assert json.loads(run.metrics("fc-F").read_text())["cut_run"][0].startswith("gan: ")


def test_a_full_schedule_is_no_cut_run(tiny_run: Path) -> None:
    run = RunLayout(tiny_run)
    assert json.loads(run.metrics("fc-RDF").read_text())["cut_run"] == []
    assert run.table4_md.read_text().startswith("# Table IV on this dataset\n")
    assert "CUT RUN" not in run.model_card("fc-RDF").read_text()
