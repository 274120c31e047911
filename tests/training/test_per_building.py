"""Per-building figures and the label-free percentile cut."""

from __future__ import annotations

import numpy as np

from training.per_building import CUT_PERCENTILES, building_figures, rule_name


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


def test_rule_names() -> None:
    assert [rule_name(p) for p in CUT_PERCENTILES] == ["p01", "p05", "p10"]
