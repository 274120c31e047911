"""The a_th rules: ours (percentile), the paper's fixed 0.17, and the choice between them on validation."""

from __future__ import annotations

import numpy as np
import pytest

from training.config import resolve_config
from training.errors import ConfigError
from training.threshold_rule import choose_rule


def test_fixed_rules_and_the_validation_choice() -> None:
    assert choose_rule("paper", 0.3, 0.17, 95).threshold == 0.17
    ours = choose_rule("percentile", 0.3, 0.17, 95)
    assert ours.threshold == 0.3 and "ours" in ours.why
    score = np.array([0.1, 0.15, 0.2, 0.25])  # GO below 0.17, NO GO above: the paper's cut is right here
    go = np.array([True, True, False, False])
    pick = choose_rule("val", 0.3, 0.17, 95, score, go)
    assert pick.rule == "paper" and pick.val_accuracy == {"percentile": 0.5, "paper": 1.0}
    assert "chosen on the validation buildings" in pick.why
    tie = choose_rule("val", 0.17, 0.17, 95, score, go)
    assert tie.rule == "percentile"  # ties stay with ours
    none = choose_rule("val", 0.3, 0.17, 95)
    assert none.rule == "percentile" and "no validation set" in none.why
    with pytest.raises(ValueError, match="unknown a_th rule"):
        choose_rule("median", 0.3, 0.17, 95)


def test_config_offers_the_rules() -> None:
    assert resolve_config("cpu").eval.unsup_threshold == "val"
    assert resolve_config("cpu", ["eval.unsup_threshold=paper"]).eval.unsup_threshold == "paper"
    with pytest.raises(ConfigError, match="unsup_threshold"):
        resolve_config("cpu", ["eval.unsup_threshold=median"])
