from __future__ import annotations

import numpy as np
import pytest

from training.metrics import auroc, binary_metrics, percentile_threshold


def test_binary_metrics_counts_go_as_the_positive_class() -> None:
    # 4 GO (3 found, 1 missed) and 2 NO GO (1 called GO): tp 3, fn 1, fp 1, tn 1
    truth = [True, True, True, True, False, False]
    pred = [True, True, True, False, True, False]
    m = binary_metrics(truth, pred)
    assert m.accuracy == pytest.approx(4 / 6)
    assert (m.precision, m.recall, m.recall_go, m.f1) == pytest.approx((3 / 4, 3 / 4, 3 / 4, 3 / 4))
    assert m.recall_no_go == pytest.approx(1 / 2)
    assert (m.n, m.n_go, m.n_no_go) == (6, 4, 2)
    # with NO GO as the positive class every per-class figure changes: the example tells the classes apart
    swapped = binary_metrics([not t for t in truth], [not p for p in pred])
    assert swapped.accuracy == m.accuracy
    assert (swapped.precision, swapped.recall, swapped.recall_no_go) == pytest.approx((1 / 2, 1 / 2, 3 / 4))
    assert (swapped.n_go, swapped.n_no_go) == (2, 4)


def test_auroc_matches_pairwise_definition() -> None:
    rng = np.random.default_rng(0)
    t = rng.random(200) < 0.5
    s = rng.normal(size=200) + t
    pairs = [(a > b) + 0.5 * (a == b) for a in s[t] for b in s[~t]]
    assert auroc(t, s) == pytest.approx(np.mean(pairs))
    assert auroc([True, True], [0.1, 0.2]) is None


def test_percentile_threshold() -> None:
    assert percentile_threshold(np.arange(101), 95) == pytest.approx(95.0)
