"""Choose a setting among fold sweeps on their validation buildings: what `gonogo-train choose` prints.

Each fold sweep (`gonogo-train sweep --folds K`) trains one setting (its ``--set`` overrides) over folds of held-out
buildings. Two sweeps over the same folds and seeds, differing in a setting, are two candidates for it. The choice
reads the **validation** buildings only, by a rule fixed before any figure is read:

1. the primary variant's mean validation accuracy at the cut rule its own sweep chose on the same buildings
   (:func:`training.fold_table.choose_rules`), or with ``by="auroc"`` its mean validation AUROC (the primary
   figure of an unsupervised variant, since a cut cannot mend a ranking); every candidate within ``margin`` of
   the best one stays in;
2. among those, the tie variant's mean validation AUROC (a cut cannot mend a ranking); again within ``margin``;
3. among those, the first listed: list the current or simpler setting first.

The test buildings are then reported for every candidate, under its chosen rule, after the choice: a reader sees
what the choice cost or won, and no test figure took part in it.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from schemas.layout import RunLayout
from training.errors import RunError
from training.fold_record import FoldSweepJson, read_record
from training.fold_table import FLOOR, OWN_CUT, BuildingScore, choose_rules, read_scores

BY = ("accuracy", "auroc")  # the primary figure: validation accuracy at the sweep's cut, or validation AUROC


@dataclass(frozen=True)
class ChoiceRule:
    """How the candidates are compared (fixed before the figures are read)."""

    variant: str = "fc-RDF"
    tie_variant: str | None = "unsup-RD"  # None: the primary figure alone, then the order given
    margin: float = 0.005
    by: str = "accuracy"  # BY: the primary variant's validation accuracy at its sweep's cut, or its AUROC

    @property
    def figure(self) -> str:
        return "validation AUROC" if self.by == "auroc" else "validation accuracy"

    def describe(self) -> str:
        tie = (f"; within {self.margin:g}, `{self.tie_variant}`'s mean validation AUROC" if self.tie_variant
               else "")
        first = (f"`{self.variant}`'s mean validation AUROC (its test accuracy at the cut rule its sweep chose on "
                 "validation)" if self.by == "auroc" else
                 f"`{self.variant}`'s mean validation accuracy at the cut rule its sweep chose on validation")
        return f"{first}{tie}; within {self.margin:g} on {'both' if self.tie_variant else 'it'}, the first listed"


@dataclass(frozen=True)
class TestFigures:
    """One variant's test buildings at one cut rule, read after the choice."""

    n: int
    accuracy_mean: float
    accuracy_sd: float | None
    accuracy_min: float
    balanced_mean: float | None
    auroc_mean: float | None
    auroc_min: float | None
    below_floor: int

    def cell(self) -> str:
        sd = f" ± {self.accuracy_sd:.3f}" if self.accuracy_sd is not None else ""
        bal = f"{self.balanced_mean:.3f}" if self.balanced_mean is not None else "–"
        auroc = f"{self.auroc_mean:.3f} [{self.auroc_min:.3f}]" if self.auroc_mean is not None else "–"
        return (f"{self.accuracy_mean:.3f}{sd} [{self.accuracy_min:.3f}] | {bal} | {auroc} | "
                f"{self.below_floor} of {self.n}")


@dataclass(frozen=True)
class Candidate:
    """One sweep's figures for the choice."""

    sweep: Path
    overrides: tuple[str, ...]
    calibrations: tuple[str, ...]
    rule: str  # the primary variant's cut rule, chosen by its sweep on validation
    val_accuracy: float
    val_auroc: float | None  # the primary variant's mean validation AUROC
    tie_val_auroc: float | None
    test: TestFigures | None  # the primary variant's test buildings at ``rule`` (after the choice)
    tie_test_auroc: float | None

    @property
    def label(self) -> str:
        return self.sweep.name

    def figure(self, rule: ChoiceRule) -> float:
        """The figure the choice compares (``rule.by``)."""
        if rule.by == "auroc":
            assert self.val_auroc is not None  # _candidate refuses a sweep without one
            return self.val_auroc
        return self.val_accuracy


@dataclass(frozen=True)
class Choice:
    """The candidates, the rule, and the one it chose (an index into ``candidates``)."""

    rule: ChoiceRule
    candidates: tuple[Candidate, ...]
    chosen: int
    reason: str

    @property
    def winner(self) -> Candidate:
        return self.candidates[self.chosen]

    def render(self) -> str:
        """Markdown: the rule, the validation figures, the choice, then the test figures read after it."""
        r = self.rule
        tie = r.tie_variant
        lines = [f"# Setting chosen on the validation buildings ({len(self.candidates)} sweeps)", "",
                 f"Rule (fixed before the figures were read): {r.describe()}.", "",
                 f"| sweep | overrides | `{r.variant}` cut | `{r.variant}` validation accuracy | "
                 f"`{r.variant}` validation AUROC | " + (f"`{tie}` validation AUROC | " if tie else "") + "chosen |",
                 "|---|---|---|---:|---:|" + ("---:|" if tie else "") + "---|"]
        for i, c in enumerate(self.candidates):
            au = "–" if c.tie_val_auroc is None else f"{c.tie_val_auroc:.4f}"
            own_au = "–" if c.val_auroc is None else f"{c.val_auroc:.4f}"
            lines.append(f"| `{c.label}` | {', '.join(f'`{o}`' for o in c.overrides) or 'none'} | {c.rule} | "
                         f"{c.val_accuracy:.4f} | {own_au} | " + (f"{au} | " if tie else "")
                         + ("**chosen**" if i == self.chosen else "") + " |")
        lines += ["", f"Chosen: **`{self.winner.label}`**. {self.reason}", "",
                  f"## Test buildings, read after the choice (`{r.variant}` at each sweep's chosen cut)", "",
                  f"| sweep | accuracy mean ± sd [min] | balanced accuracy | AUROC mean [min] | below {FLOOR} | "
                  + (f"`{tie}` test AUROC |" if tie else ""),
                  "|---|---:|---:|---:|---:|" + ("---:|" if tie else "")]
        for c in self.candidates:
            fig = c.test.cell() if c.test is not None else "– | – | – | –"
            au = "–" if c.tie_test_auroc is None else f"{c.tie_test_auroc:.3f}"
            lines.append(f"| `{c.label}` | {fig} |" + (f" {au} |" if tie else ""))
        return "\n".join(lines) + "\n"


def _record(sweep: Path) -> FoldSweepJson:
    layout = RunLayout(sweep)
    record = read_record(layout, hint="run `gonogo-train sweep --folds K --val-per-fold N` (a choice needs "
                                      "validation buildings)")
    if record is None:
        raise RunError(layout.sweep_json, "no sweep record here", "give the folder of a `gonogo-train sweep --folds K`")
    return record


def _folds_of(doc: FoldSweepJson) -> list[tuple[int, tuple[str, ...], tuple[str, ...]]]:
    return sorted((int(f["index"]), tuple(sorted(f["test"])), tuple(sorted(f["val"]))) for f in doc["folds"])


def _mean(values: Sequence[float]) -> float | None:
    return statistics.fmean(values) if values else None


def _test_figures(scores: Sequence[BuildingScore]) -> TestFigures | None:
    if not scores:
        return None
    acc = [s.accuracy for s in scores]
    bal = [b for s in scores if (b := s.balanced_accuracy) is not None]
    auroc = [float(s.auroc) for s in scores if s.auroc is not None]
    return TestFigures(n=len(acc), accuracy_mean=statistics.fmean(acc),
                       accuracy_sd=statistics.stdev(acc) if len(acc) >= 2 else None, accuracy_min=min(acc),
                       balanced_mean=_mean(bal), auroc_mean=_mean(auroc), auroc_min=min(auroc) if auroc else None,
                       below_floor=sum(a < FLOOR for a in acc))


def _candidate(sweep: Path, doc: FoldSweepJson, rule: ChoiceRule) -> Candidate:
    scores = read_scores(RunLayout(sweep))
    mine = [s for s in scores if s.variant == rule.variant]
    if not any(s.split == "val" for s in mine):
        raise RunError(RunLayout(sweep).table4_parquet, f"no validation building scored for {rule.variant}",
                       "run the sweep with --val-per-fold 1 or more, and a variant it trains (--variant)")
    cut, means = choose_rules(mine)[rule.variant]
    val_auroc = _mean([float(s.auroc) for s in mine if s.split == "val" and s.rule == OWN_CUT and s.auroc is not None])
    if rule.by == "auroc" and val_auroc is None:
        raise RunError(RunLayout(sweep).table4_parquet, f"no validation AUROC of {rule.variant} in the table",
                       "choose --by accuracy, or a variant whose validation buildings have both classes")
    tie_val = tie_test = None
    if rule.tie_variant:
        tie = [s for s in scores if s.variant == rule.tie_variant and s.rule == OWN_CUT and s.auroc is not None]
        if not tie:
            raise RunError(RunLayout(sweep).table4_parquet, f"no {rule.tie_variant} AUROC in the table",
                           "name a variant the sweep trains with --tie-variant, or --tie-variant none")
        tie_val = _mean([float(s.auroc) for s in tie if s.split == "val" and s.auroc is not None])
        tie_test = _mean([float(s.auroc) for s in tie if s.split == "test" and s.auroc is not None])
    return Candidate(sweep=sweep, overrides=tuple(doc.get("overrides") or ()),
                     calibrations=tuple(doc.get("calibrations") or ()), rule=cut, val_accuracy=means[cut],
                     val_auroc=val_auroc, tie_val_auroc=tie_val,
                     test=_test_figures([s for s in mine if s.split == "test" and s.rule == cut]),
                     tie_test_auroc=tie_test)


def _pick(cands: Sequence[Candidate], rule: ChoiceRule) -> tuple[int, str]:
    best = max(c.figure(rule) for c in cands)
    keep = [i for i, c in enumerate(cands) if c.figure(rule) >= best - rule.margin - 1e-12]
    top = max(keep, key=lambda i: (cands[i].figure(rule), -i))
    reason = (f"`{cands[top].label}` has the highest `{rule.variant}` {rule.figure} "
              f"({cands[top].figure(rule):.4f}, cut {cands[top].rule}).")
    if len(keep) == 1:
        return keep[0], reason
    others = ", ".join(f"`{cands[i].label}` ({cands[i].figure(rule):.4f})" for i in keep if i != top)
    reason += f" Within {rule.margin:g} of it: {others}."
    if rule.tie_variant:
        aurocs = {i: a for i in keep if (a := cands[i].tie_val_auroc) is not None}
        best_au = max(aurocs.values())
        keep = [i for i in keep if aurocs.get(i, float("-inf")) >= best_au - rule.margin - 1e-12]
        lead = max(keep, key=lambda i: (aurocs[i], -i))
        reason += (f" Among them `{cands[lead].label}` has the highest `{rule.tie_variant}` validation AUROC "
                   f"({best_au:.4f}).")
        if len(keep) == 1:
            return keep[0], reason
        reason += (" Within " + f"{rule.margin:g} of it: "
                   + ", ".join(f"`{cands[i].label}` ({aurocs[i]:.4f})" for i in keep if i != lead) + ".")
    reason += f" So the first listed of these stays: `{cands[keep[0]].label}`."
    return keep[0], reason


def choose_setting(sweeps: Sequence[Path], rule: ChoiceRule | None = None) -> Choice:
    """Compare fold sweeps of the same folds and seeds on their validation buildings (see the module docstring).

    Raises:
        RunError: fewer than two sweeps, one named twice, a folder that is not a finished fold sweep, sweeps
            over other folds or seeds, or a variant the sweeps do not score.
    """
    rule = rule or ChoiceRule()
    if len(sweeps) < 2:
        raise RunError(Path(sweeps[0]) if sweeps else Path(), "a choice needs two sweeps or more",
                       "give every candidate's sweep folder, the current setting first")
    if rule.margin < 0:
        raise RunError(Path(), f"margin {rule.margin} < 0", "use e.g. 0.005")
    if rule.by not in BY:
        raise RunError(Path(), f"--by {rule.by!r} is not a figure to choose by", f"use one of {', '.join(BY)}")
    resolved = [Path(s).resolve() for s in sweeps]
    for i, s in enumerate(resolved):
        if s in resolved[:i]:
            raise RunError(Path(sweeps[i]), "a sweep is named twice", "name each candidate's sweep once")
    docs = [_record(Path(s)) for s in sweeps]
    first = docs[0]
    for s, d in zip(sweeps[1:], docs[1:], strict=True):
        if _folds_of(d) != _folds_of(first):
            raise RunError(Path(s), f"its folds differ from those of {sweeps[0]}",
                           "compare sweeps of the same dataset, --folds, --val-per-fold and --split-seed")
        if sorted(d.get("seeds") or []) != sorted(first.get("seeds") or []):
            raise RunError(Path(s), f"its seeds {d.get('seeds')} differ from {first.get('seeds')} of {sweeps[0]}",
                           "compare sweeps of the same --seeds")
    cands = tuple(_candidate(Path(s), d, rule) for s, d in zip(sweeps, docs, strict=True))
    chosen, reason = _pick(cands, rule)
    return Choice(rule=rule, candidates=cands, chosen=chosen, reason=reason)
