"""`gonogo-train choose`: a setting chosen among fold sweeps on their validation buildings only."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from schemas.io import atomic_write_json, write_parquet
from schemas.layout import RunLayout
from schemas.tables import TABLE4_BUILDINGS
from training.choose import ChoiceRule, choose_setting
from training.cli import app
from training.errors import RunError
from training.fold_table import BuildingScore, score_rows

FOLDS = [{"index": 0, "test": ["b0", "b1"], "val": ["b2"], "train": ["b4", "b5"]},
         {"index": 1, "test": ["b2", "b3"], "val": ["b0"], "train": ["b4", "b5"]}]


def _score(variant: str, rule: str, fold: int, building: str, split: str, acc: float,
           auroc: float | None) -> BuildingScore:
    return BuildingScore(variant=variant, method="m", rule=rule, fold=fold, seed=0, building=building, split=split,
                         n=10, n_go=5, n_no_go=5, accuracy=acc, recall_go=acc, recall_no_go=acc, auroc=auroc,
                         chance_flagged=False)


def _sweep(root: Path, name: str, *, val: dict[str, float], unsup_val: float, test: float,
           overrides: tuple[str, ...] = (), folds: list[dict[str, object]] | None = None,
           seeds: tuple[int, ...] = (0,), val_auroc: float = 0.9) -> Path:
    """A fold sweep's record and table: fc-RDF's validation accuracy per cut rule, unsup-RD's validation AUROC
    and a test accuracy (building b1 of fold 0 scores 0.2 lower)."""
    out = root / name
    out.mkdir()
    scores: list[BuildingScore] = []
    for fold, vb in ((0, "b2"), (1, "b0")):
        for rule, acc in val.items():
            scores.append(_score("fc-RDF", rule, fold, vb, "val", acc, val_auroc))
        scores.append(_score("unsup-RD", "own", fold, vb, "val", 0.5, unsup_val))
        for b in ([] if fold else ["b0", "b1"]) + (["b2", "b3"] if fold else []):
            for rule in val:
                low = 0.2 if (b == "b1" and rule != "own") else 0.0
                scores.append(_score("fc-RDF", rule, fold, b, "test", test - low - (0.05 if rule == "own" else 0),
                                     0.95))
            scores.append(_score("unsup-RD", "own", fold, b, "test", 0.5, 0.6))
    layout = RunLayout(out)
    write_parquet(TABLE4_BUILDINGS, TABLE4_BUILDINGS.from_rows(score_rows(scores), layout.table4_parquet),
                  layout.table4_parquet)
    atomic_write_json(layout.sweep_json, {"format_version": 1, "kind": "folds", "dataset": "DS",
                                          "overrides": list(overrides), "seeds": list(seeds),
                                          "calibrations": [], "folds": folds or FOLDS, "runs": {}})
    return out


def test_the_best_validation_accuracy_at_each_sweep_s_chosen_cut_wins_and_test_figures_follow_it(
        tmp_path: Path) -> None:
    a = _sweep(tmp_path, "cv", val={"own": 0.80, "p01": 0.85}, unsup_val=0.7, test=0.9)
    b = _sweep(tmp_path, "cv-2x", val={"own": 0.86, "p01": 0.84}, unsup_val=0.6, test=0.8,
               overrides=("gan.steps=2400",))
    choice = choose_setting([a, b])
    assert choice.winner.sweep == b
    assert [c.rule for c in choice.candidates] == ["p01", "own"]  # each sweep's own choice on validation
    assert choice.candidates[0].val_accuracy == pytest.approx(0.85)
    assert choice.candidates[1].val_accuracy == pytest.approx(0.86)
    fig_a = choice.candidates[0].test
    assert fig_a is not None
    assert fig_a.n == 4  # the test buildings of both folds, at its chosen cut p01
    assert fig_a.accuracy_min == pytest.approx(0.7)  # b1 at p01
    assert fig_a.accuracy_mean == pytest.approx((0.9 + 0.7 + 0.9 + 0.9) / 4)
    assert fig_a.below_floor == 1
    fig_b = choice.candidates[1].test
    assert fig_b is not None and fig_b.accuracy_mean == pytest.approx(0.75)  # own cut: 0.8 - 0.05
    assert fig_b.below_floor == 0
    text = choice.render()
    assert "Chosen: **`cv-2x`**" in text
    assert "`gan.steps=2400`" in text
    assert text.index("read after the choice") > text.index("Chosen:")


def test_within_the_margin_the_tie_variant_s_validation_auroc_decides(tmp_path: Path) -> None:
    a = _sweep(tmp_path, "cv", val={"own": 0.870}, unsup_val=0.65, test=0.9)
    b = _sweep(tmp_path, "cv-aug", val={"own": 0.873}, unsup_val=0.58, test=0.9)
    choice = choose_setting([a, b])
    assert choice.winner.sweep == a
    assert "unsup-RD" in choice.reason and "0.6500" in choice.reason
    # without a tie variant the order given decides within the margin
    assert choose_setting([a, b], ChoiceRule(tie_variant=None)).winner.sweep == a
    assert choose_setting([b, a], ChoiceRule(tie_variant=None)).winner.sweep == b
    # a margin of 0 lets the higher accuracy win outright
    assert choose_setting([a, b], ChoiceRule(margin=0.0)).winner.sweep == b


def test_within_the_margin_on_both_figures_the_first_listed_stays(tmp_path: Path) -> None:
    a = _sweep(tmp_path, "cv", val={"own": 0.870}, unsup_val=0.650, test=0.9)
    b = _sweep(tmp_path, "cv-aug", val={"own": 0.872}, unsup_val=0.652, test=0.9)
    c = _sweep(tmp_path, "cv-low", val={"own": 0.800}, unsup_val=0.9, test=0.9)
    choice = choose_setting([a, b, c])
    assert choice.winner.sweep == a
    assert "first listed" in choice.reason
    assert choose_setting([b, a, c]).winner.sweep == b  # c's higher AUROC never counts: its accuracy is out


def test_by_auroc_the_variant_s_validation_auroc_decides_and_its_cut_still_gives_the_test_figures(
        tmp_path: Path) -> None:
    a = _sweep(tmp_path, "cv", val={"own": 0.86, "p01": 0.80}, unsup_val=0.7, test=0.9, val_auroc=0.78)
    b = _sweep(tmp_path, "cv-2x", val={"own": 0.70, "p01": 0.75}, unsup_val=0.6, test=0.8, val_auroc=0.81)
    by_acc = choose_setting([a, b], ChoiceRule(tie_variant=None))
    assert by_acc.winner.sweep == a
    choice = choose_setting([a, b], ChoiceRule(tie_variant=None, by="auroc"))
    assert choice.winner.sweep == b
    assert [c.val_auroc for c in choice.candidates] == [pytest.approx(0.78), pytest.approx(0.81)]
    assert "validation AUROC (0.8100, cut p01)" in choice.reason
    fig = choice.winner.test
    assert fig is not None and fig.accuracy_mean == pytest.approx(0.75)  # b's test buildings at its cut p01
    text = choice.render()
    assert "mean validation AUROC (its test accuracy" in text and "| 0.7800 |" in text
    # within the margin the first listed stays, as by accuracy
    c = _sweep(tmp_path, "cv-4x", val={"own": 0.5}, unsup_val=0.6, test=0.8, val_auroc=0.812)
    assert choose_setting([b, c], ChoiceRule(tie_variant=None, by="auroc")).winner.sweep == b
    with pytest.raises(RunError, match="not a figure to choose by"):
        choose_setting([a, b], ChoiceRule(by="f1"))


def test_sweeps_over_other_folds_or_seeds_or_not_fold_sweeps_are_refused(tmp_path: Path) -> None:
    a = _sweep(tmp_path, "cv", val={"own": 0.8}, unsup_val=0.6, test=0.9)
    other = [dict(FOLDS[0], val=["b3"]), FOLDS[1]]
    b = _sweep(tmp_path, "cv-other", val={"own": 0.8}, unsup_val=0.6, test=0.9, folds=other)
    with pytest.raises(RunError, match="folds differ"):
        choose_setting([a, b])
    c = _sweep(tmp_path, "cv-seeds", val={"own": 0.8}, unsup_val=0.6, test=0.9, seeds=(0, 1))
    with pytest.raises(RunError, match="seeds"):
        choose_setting([a, c])
    with pytest.raises(RunError, match="two sweeps"):
        choose_setting([a])
    plain = tmp_path / "plain"
    plain.mkdir()
    with pytest.raises(RunError, match="no sweep record"):
        choose_setting([a, plain])
    (plain / "sweep.json").write_text(json.dumps({"kind": "seeds"}), encoding="utf-8")
    with pytest.raises(RunError, match="not a fold sweep"):
        choose_setting([a, plain])
    with pytest.raises(RunError, match="named twice"):
        choose_setting([a, tmp_path / "." / "cv"])
    d = _sweep(tmp_path, "cv-2", val={"own": 0.8}, unsup_val=0.6, test=0.9)
    with pytest.raises(RunError, match="no validation building scored for fc-RF"):
        choose_setting([a, d], ChoiceRule(variant="fc-RF"))
    with pytest.raises(RunError, match="no unsup-R AUROC"):
        choose_setting([a, d], ChoiceRule(tie_variant="unsup-R"))


def test_the_command_prints_the_choice_writes_it_and_gives_json(tmp_path: Path) -> None:
    a = _sweep(tmp_path, "cv", val={"own": 0.80}, unsup_val=0.7, test=0.9)
    b = _sweep(tmp_path, "cv-2x", val={"own": 0.86}, unsup_val=0.6, test=0.8)
    report = tmp_path / "choice.md"
    runner = CliRunner()
    result = runner.invoke(app, ["choose", "--sweeps", f"{a},{b}", "--report", str(report)])
    assert result.exit_code == 0, result.output
    assert "Chosen: **`cv-2x`**" in result.output
    assert report.read_text(encoding="utf-8") == result.output
    result = runner.invoke(app, ["choose", "--sweeps", str(a), "--sweeps", str(b), "--tie-variant", "none",
                                 "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert doc["chosen"] == 1 and doc["rule"]["tie_variant"] is None
    # by AUROC both sweeps' fc-RDF validation AUROC is 0.9: a tie, so the first listed stays
    result = runner.invoke(app, ["choose", "--sweeps", f"{a},{b}", "--by", "auroc", "--tie-variant", "none",
                                 "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert doc["chosen"] == 0 and doc["rule"]["by"] == "auroc"
    result = runner.invoke(app, ["choose", "--sweeps", f"{a},{b}", "--by", "f1"])
    assert result.exit_code == 1 and "not a figure to choose by" in result.output
    result = runner.invoke(app, ["choose", "--sweeps", str(a)])
    assert result.exit_code == 1
    assert "two sweeps" in result.output
