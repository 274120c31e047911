"""Table IV over held-out buildings: what `gonogo-train sweep --folds K` writes.

Every fold's runs record each held-out building's figures (``per_building`` of every variant's ``metrics.json``:
the variant's own cut and, for an uncalibrated FC or unsupervised variant, the label-free percentile cuts of
:mod:`training.per_building`). :func:`collect` reads them into :class:`BuildingScore` records (one per variant,
cut rule, fold, seed and building), the rows of ``RUN_DIR/table4.parquet`` (the TABLE4_BUILDINGS schema).

:func:`choose_rules` picks each variant's cut rule on the **validation** buildings only (the mean validation
accuracy over folds, seeds and validation buildings; the variant's own cut wins a tie); the test buildings are
then reported under the variant's own cut and under the chosen rule. :func:`render_markdown` gives, per variant,
the mean, the sample standard deviation, the min and the max of the test accuracy over held-out buildings (and
seeds), its AUROC, both recalls and how many buildings the chance check flagged, then a table per building. No
building and no seed is singled out.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from schemas.io import read_parquet
from schemas.layout import RunLayout
from schemas.tables import TABLE4_BUILDINGS
from training.chance import flags_of
from training.cut_run import cuts_of
from training.variants import CANONICAL_VARIANTS

OWN_CUT = "own"  # the variant's own cut (the FC layer's 0.5, the unsupervised a_th)
FLOOR = 0.75  # the accuracy no held-out building should fall below (issue 23's bar); counted, never chosen on


@dataclass(frozen=True)
class BuildingScore:
    """One held-out building's figures for one variant, cut rule, fold and seed."""

    variant: str
    method: str
    rule: str  # OWN_CUT, a percentile rule (p01, p05, p10; pNN-down) or the two-mode rule (modes)
    fold: int
    seed: int  # the training seed; -1 for a seed ensemble (training.seed_ensemble)
    building: str
    split: str  # "test" or "val"
    n: int
    n_go: int
    n_no_go: int
    accuracy: float
    recall_go: float
    recall_no_go: float
    auroc: float | None
    chance_flagged: bool  # the chance check flagged this building for this variant (at its own cut)
    no_go_encounters: int | None = None  # the NO GO encounters of its NO GO frames (None: not counted)

    @property
    def balanced_accuracy(self) -> float | None:
        """The mean of the two recalls: the accuracy with as many NO GO as GO frames (None with one class). The
        held-out sets hold more GO than NO GO views (a building's NO GO views are fewer once near-duplicates are
        collapsed), so the plain accuracy leans towards GO recall."""
        if not self.n_go or not self.n_no_go:
            return None
        return (self.recall_go + self.recall_no_go) / 2.0


def _read(path: Path) -> dict[str, Any]:
    data = json.loads(path.read_text(encoding="utf-8"))
    return data if isinstance(data, dict) else {}


def collect(runs: Sequence[tuple[int, int, RunLayout]]) -> tuple[list[BuildingScore], list[str]]:
    """Every (fold, seed, run)'s per-building figures, and every cut recorded by those runs."""
    out: list[BuildingScore] = []
    raws: list[dict[str, Any]] = []
    for fold, seed, run in runs:
        if not run.root.is_dir():
            continue
        names = [v for v in CANONICAL_VARIANTS if run.metrics(v).is_file()]
        names += sorted(c.name for c in run.root.iterdir()
                        if c.is_dir() and c.name not in names and (c / "metrics.json").is_file())
        for variant in names:
            raw = _read(run.metrics(variant))
            raws.append(raw)
            flagged = {f.building for f in flags_of(raw)}
            for building, e in (raw.get("per_building") or {}).items():
                common = {"variant": variant, "method": str(raw.get("method", "")), "fold": fold, "seed": seed,
                          "building": building, "split": str(e["split"]), "n": int(e["n"]),
                          "n_go": int(e.get("n_go", 0)), "n_no_go": int(e.get("n_no_go", 0)),
                          "chance_flagged": building in flagged,
                          "no_go_encounters": e.get("no_go_encounters")}
                out.append(BuildingScore(rule=OWN_CUT, accuracy=float(e["accuracy"]),
                                         recall_go=float(e["recall_go"]), recall_no_go=float(e["recall_no_go"]),
                                         auroc=e.get("auroc"), **common))
                for rule, r in (e.get("cut_rules") or {}).items():
                    out.append(BuildingScore(rule=rule, accuracy=float(r["accuracy"]),
                                             recall_go=float(r["recall_go"]), recall_no_go=float(r["recall_no_go"]),
                                             auroc=e.get("auroc"), **common))
    return out, cuts_of(raws)


def _mean(values: Sequence[float]) -> float | None:
    return statistics.fmean(values) if values else None


def choose_rules(scores: Sequence[BuildingScore]) -> dict[str, tuple[str, dict[str, float]]]:
    """Per variant: the cut rule with the best mean validation accuracy (own cut on a tie; own cut without
    validation buildings), and every rule's mean validation accuracy."""
    out: dict[str, tuple[str, dict[str, float]]] = {}
    for variant in dict.fromkeys(s.variant for s in scores):
        val = [s for s in scores if s.variant == variant and s.split == "val"]
        means = {r: m for r in dict.fromkeys(s.rule for s in val)
                 if (m := _mean([s.accuracy for s in val if s.rule == r])) is not None}
        best = OWN_CUT
        for r, m in means.items():
            if m > means.get(best, float("-inf")) + 1e-12:
                best = r
        out[variant] = (best, means)
    return out


@dataclass(frozen=True)
class Spread:
    """A metric over held-out buildings (and seeds)."""

    n: int
    mean: float
    sd: float | None
    min: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread | None:
        if not values:
            return None
        return cls(len(values), statistics.fmean(values), statistics.stdev(values) if len(values) >= 2 else None,
                   min(values), max(values))

    def cell(self) -> str:
        if self.n == 1:
            return f"{self.mean:.3f}"
        sd = f" ± {self.sd:.3f}" if self.sd is not None else ""
        return f"{self.mean:.3f}{sd} [{self.min:.3f}, {self.max:.3f}]"


def _spread(scores: Sequence[BuildingScore], attr: str) -> Spread | None:
    return Spread.of([float(v) for s in scores if (v := getattr(s, attr)) is not None])


def _cell(sp: Spread | None) -> str:
    return "–" if sp is None else sp.cell()


def _summary_rows(scores: Sequence[BuildingScore], chosen: dict[str, tuple[str, dict[str, float]]]) -> list[str]:
    rows = []
    for variant, (rule, _means) in chosen.items():
        for r in dict.fromkeys([OWN_CUT, rule]):
            test = [s for s in scores if s.variant == variant and s.rule == r and s.split == "test"]
            if not test:
                continue
            flagged = len({(s.fold, s.seed, s.building) for s in test if s.chance_flagged})
            label = f"{r}{' (chosen on validation)' if r == rule and r != OWN_CUT else ''}"
            rows.append(f"| `{variant}` | {label} | {len(test)} | {_cell(_spread(test, 'accuracy'))} | "
                        f"{_cell(_spread(test, 'balanced_accuracy'))} | {_cell(_spread(test, 'auroc'))} | "
                        f"{_cell(_spread(test, 'recall_go'))} | "
                        f"{_cell(_spread(test, 'recall_no_go'))} | {flagged} |")
    return rows


def _building_rows(scores: Sequence[BuildingScore], chosen: dict[str, tuple[str, dict[str, float]]]) -> list[str]:
    rows = []
    for variant, (rule, _means) in chosen.items():
        test = [s for s in scores if s.variant == variant and s.split == "test"]
        for b in sorted({s.building for s in test}):
            own = [s for s in test if s.building == b and s.rule == OWN_CUT]
            alt = [s for s in test if s.building == b and s.rule == rule]
            flags = sum(s.chance_flagged for s in own)
            enc = sorted({s.no_go_encounters for s in own if s.no_go_encounters is not None})
            rows.append(f"| `{variant}` | {b} | {own[0].fold if own else '–'} | {'/'.join(map(str, enc)) or '–'} | "
                        f"{_cell(_spread(own, 'accuracy'))} | {_cell(_spread(own, 'auroc'))} | "
                        f"{_cell(_spread(own, 'recall_go'))} | {_cell(_spread(own, 'recall_no_go'))} | "
                        f"{_cell(_spread(alt, 'accuracy')) if rule != OWN_CUT else '–'} | "
                        f"{'**flagged**' if flags else ''} |")
    return rows


def render_markdown(scores: Sequence[BuildingScore], *, folds: Sequence[str], seeds: Sequence[int], dataset: str,
                    profile: str, overrides: Sequence[str], cuts: Sequence[str], notes: Sequence[str] = ()) -> str:
    """``RUN_DIR/table4.md`` of a fold sweep (see the module docstring)."""
    chosen = choose_rules(scores)
    cut = f" (FIGURES FROM A CUT RUN: {'; '.join(cuts)})" if cuts else ""
    smoke = " (SMOKE PROFILE: THESE FIGURES MEAN NOTHING)" if profile == "smoke" else ""
    lines = [f"# Table IV over held-out buildings ({len(folds)} folds, seeds {', '.join(map(str, seeds))}){cut}{smoke}",
             "", f"Dataset: `{dataset}`. Profile `{profile}`; overrides: "
             f"{', '.join(f'`{o}`' for o in overrides) or 'none'}.", "", "Folds:", "",
             *(f"- {f}" for f in folds), "",
             "Each cell is **mean ± sample sd [min, max]** over the held-out test buildings of every fold (and the "
             "seeds): each building is scored on its own, by the models of the one fold that never saw it. GO is "
             "the positive class. `own` is the variant's own cut; a percentile rule `pNN` cuts each building at the "
             "NN-th percentile of p(GO) over the auto-positives of its calibration part, `pNN-down` at that "
             "percentile only where it is below the own cut, and `modes` between the "
             "two modes of the logits of every frame of that part (Otsu's rule); no label, no evaluated frame. The "
             "rule is chosen per variant on the validation buildings only. `flagged` counts the "
             "(building, seed) pairs the chance check flagged (AUROC < 0.5, one class for >= 95 %, or a ranking "
             "inverted against the hold-out). `ens-<variant>` is the fold's seed ensemble: the mean logit of the "
             "variant's models of every seed, one score per building (n counts buildings, not seeds). The held-out "
             "sets hold more GO than NO GO views, so beside the accuracy stands the balanced accuracy (the mean of "
             "the two recalls).", "",
             *([*(f"- {n}" for n in notes), ""] if notes else []),
             "| Variant | cut | n | Accuracy | Balanced accuracy | AUROC | Recall GO | Recall NO GO | flagged |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|", *_summary_rows(scores, chosen), "",
             "## Cut rule chosen on the validation buildings", "",
             "| Variant | chosen | mean validation accuracy per rule |", "|---|---|---|"]
    for variant, (rule, means) in chosen.items():
        lines.append(f"| `{variant}` | {rule} | "
                     f"{', '.join(f'{r} {m:.3f}' for r, m in means.items()) or 'no validation building'} |")
    lines += ["", "## Per building (test)", "",
              "`NO GO encounters`: the runs of the building's NO GO frames with no auto-positive between them "
              "(pipeline.dataset.encounters). A building whose figure rests on one or two of them turns on each: "
              "read its accuracy as that many pieces of evidence, not as many frames.", "",
              "| Variant | building | fold | NO GO encounters | accuracy | AUROC | recall GO | recall NO GO | accuracy "
              "at the chosen rule | chance check |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---|",
              *_building_rows(scores, chosen),
              ""]
    return "\n".join(lines)


def score_rows(scores: Sequence[BuildingScore]) -> list[dict[str, Any]]:
    """The TABLE4_BUILDINGS rows."""
    return [asdict(s) | {"balanced_accuracy": s.balanced_accuracy} for s in scores]


def read_scores(layout: RunLayout) -> list[BuildingScore]:
    """The records of a fold sweep's ``RUN_DIR/table4.parquet`` (what :func:`score_rows` wrote).

    Raises:
        SchemaError: the table is missing, unreadable or of a newer version.
    """
    table = read_parquet(TABLE4_BUILDINGS, layout.table4_parquet)
    fields = list(BuildingScore.__dataclass_fields__)
    return [BuildingScore(**{k: row.get(k) for k in fields}) for row in table.to_pylist()]  # version 2: no counts
