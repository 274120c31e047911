"""How an unsupervised score becomes GO / NO GO: the a_th rule, labelled by whose rule it is.

* ``paper``: the paper's fixed a_th = 0.17 ("The threshold value a_th is set to 0.17", section III). It holds on
  the paper's scale of scores (its networks, 128 px, its data); ours are on another scale (the cpu profile's R_s
  of unseen train positives is about 0.1-0.25), so on our runs it can call every frame GO or every frame NO GO.
* ``percentile``: **ours**, not the paper's: a_th is the ``eval.unsup_percentile`` percentile of the score on
  train positives kept out of the GAN and Gen^-1 pool (no negatives read). It follows the scale of each run.
* ``val``: the choice between the two made on the validation buildings: the rule with the higher accuracy on the
  validation labeled set (ties: ``percentile``); with no validation set, ``percentile``, and the note says so.

The AUROC of the score is the primary figure of an unsupervised variant (a cut cannot mend a ranking); the
accuracy is reported at the a_th this rule gives. Used by GONet's ``unsup-*`` variants and by the trivial
reconstructors (:mod:`training.baselines.reconstructor_rows`), so both meet the same rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from training.metrics import binary_metrics

THRESHOLD_RULES = ("percentile", "paper", "val")
RULE_LABELS = {
    "percentile": "ours: the {pct:g}th percentile of the score on train positives kept out of the GAN pool",
    "paper": "the paper's fixed a_th = {paper:g} (section III)",
}


@dataclass(frozen=True)
class RuleChoice:
    """The a_th used, which rule gave it, and why."""

    rule: str  # "percentile" or "paper": the rule applied
    threshold: float
    configured: str  # the configured rule (THRESHOLD_RULES)
    why: str
    val_accuracy: dict[str, float]  # rule -> accuracy on the validation set (empty without one)

    def to_dict(self) -> dict[str, Any]:
        return {"rule": self.rule, "threshold": self.threshold, "configured": self.configured, "why": self.why,
                "val_accuracy": self.val_accuracy}


def rule_label(rule: str, percentile: float, paper: float) -> str:
    return RULE_LABELS[rule].format(pct=percentile, paper=paper)


def choose_rule(configured: str, percentile_th: float, paper_th: float, percentile: float,
                val_score: npt.NDArray[np.float64] | None = None,
                val_go: npt.NDArray[np.bool_] | None = None) -> RuleChoice:
    """Apply the configured rule; ``val`` compares both cuts on the validation anomaly scores ``val_score``
    (higher = more anomalous, GO where below a_th) with the validation labels ``val_go``.

    Raises:
        ValueError: an unknown rule.
    """
    if configured not in THRESHOLD_RULES:
        raise ValueError(f"unknown a_th rule {configured!r}: use one of {THRESHOLD_RULES}")
    cuts = {"percentile": percentile_th, "paper": paper_th}
    if configured != "val":
        return RuleChoice(configured, cuts[configured], configured,
                          f"configured: {rule_label(configured, percentile, paper_th)}", {})
    if val_score is None or val_go is None or len(val_go) == 0:
        return RuleChoice("percentile", percentile_th, configured,
                          f"no validation set to choose on, so {rule_label('percentile', percentile, paper_th)}", {})
    acc = {r: binary_metrics(val_go, val_score < th).accuracy for r, th in cuts.items()}
    pick = "paper" if acc["paper"] > acc["percentile"] else "percentile"
    why = (f"chosen on the validation buildings: accuracy {acc['percentile']:.3f} with ours (percentile) against "
           f"{acc['paper']:.3f} with the paper's fixed a_th, so {rule_label(pick, percentile, paper_th)}")
    return RuleChoice(pick, cuts[pick], configured, why, acc)
