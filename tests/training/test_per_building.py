"""Per-building figures and the label-free percentile cut."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from training.checkpoint import Checkpoint
from training.features import ExtractedFeatures
from training.per_building import (
    CUT_PERCENTILES,
    CalibrationFeatures,
    building_encounters,
    building_figures,
    encounters_line,
    label_free_cuts,
    rule_name,
    two_mode_cut,
    unsup_cuts,
    unsup_part_scores,
)


def test_each_building_gets_its_own_figures_and_the_rates_at_each_percentile_cut() -> None:
    go = np.array([True, True, False, False, True, False])
    score = np.array([0.9, 0.2, 0.1, 0.3, 0.6, 0.7])
    pred = score >= 0.5
    out = building_figures("test", ["a", "a", "a", "a", "b", "b"], go, pred, score,
                           cuts={"a": {"p05": 0.15}})
    assert set(out) == {"a", "b"}
    a, b = out["a"], out["b"]
    assert (a["n"], a["n_go"], a["n_no_go"], a["split"]) == (4, 2, 2, "test")
    assert a["accuracy"] == 0.75 and a["auroc"] == 0.75
    assert a["cut_rules"]["p05"] == {"cut": 0.15, "accuracy": 0.75, "recall_go": 1.0, "recall_no_go": 0.5}
    assert "cut_rules" not in b and b["auroc"] == 0.0  # ranked backwards


def test_each_building_counts_the_no_go_encounters_of_its_own_no_go_frames() -> None:
    # recording r of building a: NO GO at 1-2, a drive on at 3, NO GO at 4; recording q of building b: NO GO at 0
    frames = pa.Table.from_pylist([
        {"frame_id": f"{r}:{i}", "recording_id": r, "sample_index": i, "auto_label": lab}
        for r, labels in (("r", "uuupu"), ("q", "upu")) for i, lab in enumerate(
            {"u": "unlabeled", "p": "positive"}[c] for c in labels)])
    ids = ["r:1", "r:2", "r:3", "r:4", "q:0", "q:2"]
    go = np.array([False, False, True, False, False, True])
    enc = building_encounters(frames, ids, ["a", "a", "a", "a", "b", "b"], go)
    assert enc == {"a": 2, "b": 1}
    out = building_figures("test", ["a", "a", "a", "a", "b", "b"], go, ~go, np.zeros(6), encounters=enc)
    assert out["a"]["no_go_encounters"] == 2 and out["b"]["no_go_encounters"] == 1
    assert "test median 1.5 [1-2] of 2 buildings" in encounters_line({"test": enc})


def test_rule_names() -> None:
    assert [rule_name(p) for p in CUT_PERCENTILES] == ["p01", "p05", "p10"]


def test_the_two_mode_cut_follows_a_building_s_offset_into_the_valley() -> None:
    rng = np.random.default_rng(0)
    no_go, go = rng.normal(-4.0, 0.8, 40), rng.normal(3.0, 0.8, 60)
    for offset in (0.0, 5.0, -6.0):  # the whole building shifted, as a new building's logits are
        logit = np.concatenate([no_go, go]) + offset
        cut = two_mode_cut(logit)
        cut_logit = np.log(cut / (1 - cut))
        assert (no_go + offset).max() < cut_logit < (go + offset).min()
    # the 0.5 cut of the train buildings would call every frame of the shifted building one class
    assert (np.concatenate([no_go, go]) + 5.0 > 0).mean() > 0.95


def test_the_two_mode_cut_of_degenerate_logits_is_one_half() -> None:
    assert two_mode_cut(np.array([])) == 0.5
    assert two_mode_cut(np.array([1.0])) == 0.5
    assert two_mode_cut(np.full(10, 2.0)) == 0.5
    cut = two_mode_cut(np.array([0.0, 0.0, 0.0, 4.0]))  # ties: the cut falls between the distinct values
    assert 0.5 < cut < 1 / (1 + np.exp(-4.0))


def test_every_label_free_cut_from_the_scores_and_the_down_rule_only_ever_lowers_the_own_cut() -> None:
    low = np.linspace(0.05, 0.45, 41)  # a building whose GO views all score under the own cut
    high = np.linspace(0.60, 0.99, 40)  # one whose GO views score over it
    part = np.log(np.r_[low, 0.01 * np.ones(20)] / (1 - np.r_[low, 0.01 * np.ones(20)]))
    cuts = label_free_cuts(low, part, own=0.5)
    assert set(cuts) == {"p01", "p05", "p10", "p01-down", "p05-down", "p10-down", "modes"}
    assert cuts["p05"] == float(np.percentile(low, 5)) and cuts["p05-down"] == cuts["p05"] < 0.5
    up = label_free_cuts(high, part, own=0.5)
    assert up["p05"] > 0.5 and up["p05-down"] == 0.5  # the positives alone never raise the cut
    assert up["modes"] == two_mode_cut(part)


def _part(a: np.ndarray, positive: np.ndarray) -> CalibrationFeatures:
    """A calibration part whose residuals give A = a (lambda 0: A is R_s)."""
    feats = ExtractedFeatures({}, np.asarray(a, np.float64), np.zeros(len(a)))
    return CalibrationFeatures(feats, tuple(f"f{i}" for i in range(len(a))), positive)


def test_an_unsupervised_variant_s_cuts_follow_the_new_building_s_own_scale_of_a() -> None:
    rng = np.random.default_rng(1)
    a_th = 0.30  # fixed on the train buildings' positives
    go_a, no_go_a = rng.uniform(0.35, 0.45, 60), rng.uniform(0.55, 0.70, 30)  # every A above the train a_th
    part = _part(np.r_[go_a, no_go_a], np.r_[np.ones(60, bool), np.zeros(30, bool)])
    ckpt = Checkpoint(kind="unsup", config={}, model_args={}, extra={"lam": 0.0, "subset": "R", "threshold": a_th})
    scores = unsup_part_scores(ckpt, {"b": part})
    assert np.allclose(scores["b"], -np.r_[go_a, no_go_a])
    cuts = unsup_cuts(a_th, {"b": part}, scores)["b"]
    assert cuts["p05"] == pytest.approx(-float(np.percentile(go_a, 95)))  # the a_th rule on the building's GO views
    assert cuts["p05-down"] == cuts["p05"] < -a_th  # lowered on -A: a_th raised to the building's scale
    assert no_go_a.min() > -cuts["modes"] > go_a.max()  # Otsu on -A, not squashed into a probability
    calls_go = -go_a >= cuts["p05"]
    assert calls_go.mean() >= 0.95 and not (-go_a > -a_th).any()  # the train a_th calls every GO view NO GO
    assert not (-no_go_a >= cuts["p05"]).any()
    low = _part(np.r_[go_a, no_go_a] - 0.3, part.positive)  # a building scored below the train scale
    down = unsup_cuts(a_th, {"b": low}, unsup_part_scores(ckpt, {"b": low}))["b"]
    assert down["p05"] > -a_th and down["p05-down"] == -a_th  # the GO views alone never lower a_th
