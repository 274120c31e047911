"""Cohen's kappa against hand-computed values."""

from __future__ import annotations

import pytest

from pipeline.labels.agreement import agreement, cohen_kappa


def test_cohen_kappa_matches_hand_computed_three_categories() -> None:
    a = ["go", "go", "no_go", "no_go", "go", "unsure", "go", "no_go", "go", "go"]
    b = ["go", "no_go", "no_go", "no_go", "go", "go", "go", "go", "go", "no_go"]
    # p_o = 6/10; p_e = (6*6 + 3*4 + 1*0) / 100 = 0.48; kappa = 0.12 / 0.52 = 3/13
    assert cohen_kappa(a, b) == pytest.approx(3 / 13)


def test_cohen_kappa_matches_textbook_two_by_two() -> None:
    # 20 yes/yes, 5 yes/no, 10 no/yes, 15 no/no: p_o = 0.7, p_e = 0.5*0.6 + 0.5*0.4 = 0.5, kappa = 0.4
    a = ["go"] * 25 + ["no_go"] * 25
    b = ["go"] * 20 + ["no_go"] * 5 + ["go"] * 10 + ["no_go"] * 15
    assert cohen_kappa(a, b) == pytest.approx(0.4)
    assert cohen_kappa(b, a) == pytest.approx(0.4)  # symmetric


def test_cohen_kappa_edge_cases() -> None:
    assert cohen_kappa([], []) is None
    assert cohen_kappa(["go", "no_go"], ["go", "no_go"]) == pytest.approx(1.0)
    assert cohen_kappa(["go", "no_go"], ["no_go", "go"]) == pytest.approx(-1.0)
    assert cohen_kappa(["go"] * 4, ["go"] * 4) == 1.0  # one label throughout, full agreement
    with pytest.raises(ValueError, match="3 labels against 2"):
        cohen_kappa(["go"] * 3, ["go"] * 2)


def test_agreement_compares_only_common_frames() -> None:
    ann = {"f1": "go", "f2": "no_go", "f3": "go", "f4": "no_go"}
    bob = {"f2": "no_go", "f3": "no_go", "f4": "no_go", "f9": "go"}
    agr = agreement("ann", ann, "bob", bob)
    assert (agr.overlap, agr.agreed) == (3, 2)
    assert agr.observed == pytest.approx(2 / 3)
    assert agr.disagreements == (("f3", "go", "no_go"),)
    assert agr.kappa == pytest.approx(cohen_kappa(["no_go", "go", "no_go"], ["no_go", "no_go", "no_go"]))
    none = agreement("ann", ann, "zoe", {"x": "go"})
    assert none.overlap == 0 and none.kappa is None and none.observed is None
