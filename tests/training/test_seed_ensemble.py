"""A fold's seed ensemble: the mean logit of every seed's model, scored per building from the predictions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from schemas.layout import RunLayout
from schemas.tables import EVAL_PREDICTIONS
from training.predictions import read_predictions, write_predictions
from training.seed_ensemble import ENSEMBLE_SEED, ensemble_scores, mean_logits

RNG = np.random.default_rng(3)


def _predictions(run: RunLayout, logit_test: np.ndarray, logit_cal: np.ndarray, go: np.ndarray,
                 reverse: bool = False) -> None:
    """A run's fc-RDF predictions: building t is a test building (with a calibration part), v a val one."""
    n, m = len(go), len(logit_cal)
    rows = [{"frame_id": f"t{i}", "split": "test", "building": "t", "go": bool(go[i]), "auto_positive": bool(go[i]),
             "score": float(logit_test[i]), "pred": bool(logit_test[i] >= 0)} for i in range(n)]
    rows += [{"frame_id": f"v{i}", "split": "val", "building": "v", "go": bool(go[i]), "auto_positive": False,
              "score": float(-logit_test[i]), "pred": bool(-logit_test[i] >= 0)} for i in range(n)]
    rows += [{"frame_id": f"c{i}", "split": "calibration", "building": "t", "go": None, "auto_positive": i < m // 2,
              "score": float(logit_cal[i]), "pred": None} for i in range(m)]
    if reverse:  # another run may write its rows in another order
        rows = rows[::-1]
    run.variant_dir("fc-RDF").mkdir(parents=True, exist_ok=True)
    write_predictions(run, "fc-RDF", EVAL_PREDICTIONS.from_rows(rows))


def test_the_ensemble_is_the_mean_logit_of_the_seeds_scored_per_building_under_every_rule(tmp_path: Path) -> None:
    go = np.r_[np.ones(30, bool), np.zeros(30, bool)]
    a, b = RNG.normal(0, 2, 60) + 2 * go - 1, RNG.normal(0, 2, 60) + 2 * go - 1
    ca, cb = RNG.normal(0, 1, 40), RNG.normal(0, 1, 40)
    runs = [(0, RunLayout(tmp_path / "seed-0")), (1, RunLayout(tmp_path / "seed-1"))]
    _predictions(runs[0][1], a, ca, go)
    _predictions(runs[1][1], b, cb, go, reverse=True)
    rows, note = ensemble_scores(2, "fc-RDF", "near-unsupervised", runs)
    assert note is None
    own_t = next(r for r in rows if r.building == "t" and r.rule == "own")
    mean = (a + b) / 2
    assert own_t.accuracy == float(((mean >= 0) == go).mean())
    assert (own_t.variant, own_t.seed, own_t.fold, own_t.split, own_t.n) == ("ens-fc-RDF", ENSEMBLE_SEED, 2, "test",
                                                                             60)
    assert {r.rule for r in rows if r.building == "t"} >= {"own", "p05", "p05-down", "modes"}
    p05 = next(r for r in rows if r.building == "t" and r.rule == "p05")
    cut = np.percentile(1 / (1 + np.exp(-(ca + cb)[:20] / 2)), 5)
    assert p05.accuracy == float(((1 / (1 + np.exp(-mean)) >= cut) == go).mean())
    val = [r for r in rows if r.building == "v"]
    assert [r.rule for r in val] == ["own"] and val[0].split == "val"  # no calibration part: own cut only
    assert val[0].chance_flagged and own_t.auroc is not None and val[0].auroc == pytest.approx(1 - own_t.auroc)


def test_no_ensemble_without_every_seed_s_predictions_or_over_different_frames(tmp_path: Path) -> None:
    go = np.r_[np.ones(5, bool), np.zeros(5, bool)]
    runs = [(0, RunLayout(tmp_path / "seed-0")), (1, RunLayout(tmp_path / "seed-1"))]
    _predictions(runs[0][1], RNG.normal(0, 1, 10), RNG.normal(0, 1, 12), go)
    assert ensemble_scores(0, "fc-RDF", "", runs[:1]) == ([], None)  # one seed: nothing to ensemble
    rows, note = ensemble_scores(0, "fc-RDF", "", runs)
    assert rows == [] and note is not None and "1 of 2 runs have no predictions.parquet" in note
    _predictions(runs[1][1], RNG.normal(0, 1, 10), RNG.normal(0, 1, 14), go)  # a larger calibration part
    rows, note = ensemble_scores(0, "fc-RDF", "", runs)
    assert rows == [] and note is not None and "different frames" in note
    t0 = read_predictions(runs[0][1], "fc-RDF")
    assert t0 is not None and mean_logits([t0, t0]) is not None


def test_an_unsupervised_ensemble_averages_minus_a_and_cuts_at_the_mean_a_th(tmp_path: Path) -> None:
    go = np.r_[np.ones(20, bool), np.zeros(20, bool)]
    a0, a1 = RNG.uniform(0.1, 0.3, 40) + 0.1 * ~go, RNG.uniform(0.1, 0.3, 40) + 0.1 * ~go  # A: NO GO higher
    runs = [(0, RunLayout(tmp_path / "seed-0")), (1, RunLayout(tmp_path / "seed-1"))]
    for (_, run), a, th in zip(runs, (a0, a1), (0.25, 0.31), strict=True):
        preds = [{"frame_id": f"t{i}", "split": "test", "building": "t", "go": bool(go[i]), "auto_positive": False,
                  "score": float(-a[i]), "pred": bool(a[i] < th)} for i in range(40)]
        run.variant_dir("unsup-RD").mkdir(parents=True)
        write_predictions(run, "unsup-RD", EVAL_PREDICTIONS.from_rows(preds))
        run.metrics("unsup-RD").write_text(json.dumps({"threshold": th, "calibration": {"mode": "none"}}))
    rows, note = ensemble_scores(0, "unsup-RD", "unsupervised", runs)
    assert note is None and [r.rule for r in rows] == ["own"]
    mean_a = (a0 + a1) / 2
    assert rows[0].accuracy == float(((mean_a < 0.28) == go).mean())
    assert rows[0].auroc == pytest.approx(float(np.mean([x > y for x in -mean_a[go] for y in -mean_a[~go]])))
    runs[1][1].metrics("unsup-RD").write_text(json.dumps({"threshold": 0.3, "calibration": {"mode": "shift"}}))
    rows, note = ensemble_scores(0, "unsup-RD", "unsupervised", runs)  # a per-building a_th: no ensemble
    assert rows == [] and note is not None and "calibrated" in note


def test_an_unsupervised_ensemble_gets_the_label_free_cuts_on_the_mean_minus_a_of_the_calibration_part(
        tmp_path: Path) -> None:
    go = np.r_[np.ones(20, bool), np.zeros(20, bool)]
    runs = [(0, RunLayout(tmp_path / "seed-0")), (1, RunLayout(tmp_path / "seed-1"))]
    cal_a = [RNG.uniform(0.5, 0.6, 30), RNG.uniform(0.5, 0.6, 30)]  # the new building's GO views: above a_th
    for (_, run), ca, th in zip(runs, cal_a, (0.25, 0.31), strict=True):
        a = np.r_[RNG.uniform(0.5, 0.6, 20), RNG.uniform(0.8, 0.9, 20)]
        preds = [{"frame_id": f"t{i}", "split": "test", "building": "t", "go": bool(go[i]), "auto_positive": False,
                  "score": float(-a[i]), "pred": bool(a[i] < th)} for i in range(40)]
        preds += [{"frame_id": f"c{i}", "split": "calibration", "building": "t", "go": None, "auto_positive": True,
                   "score": float(-ca[i]), "pred": None} for i in range(30)]
        run.variant_dir("unsup-RD").mkdir(parents=True)
        write_predictions(run, "unsup-RD", EVAL_PREDICTIONS.from_rows(preds))
        run.metrics("unsup-RD").write_text(json.dumps({"threshold": th, "calibration": {"mode": "none"}}))
    rows, note = ensemble_scores(0, "unsup-RD", "unsupervised", runs)
    by_rule = {r.rule: r for r in rows}
    assert note is None and set(by_rule) >= {"own", "p05", "p05-down", "modes"}
    assert by_rule["own"].recall_go == 0.0  # the mean a_th (0.28) calls every GO view of this building NO GO
    assert by_rule["p05"].recall_go > 0.9 and by_rule["p05"].recall_no_go == 1.0  # its own GO views' 95th pct
