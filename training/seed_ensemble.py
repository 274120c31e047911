"""A fold's seed ensemble: the mean logit of the FC variant's models trained with each seed, scored per building.

Models trained on the same buildings with other seeds disagree most on the frames of a new building (the spread
over seeds is part of every figure a fold sweep reports), and the mean of their logits is the usual way to spend
that spread: a deep ensemble of the same architecture. ``gonogo-train sweep --folds K --seeds 0,1,...`` reports
it as the variant ``ens-<variant>`` (for example ``ens-fc-RDF``) beside the single models, with seed
:data:`ENSEMBLE_SEED` in ``table4.parquet``; it costs the training of every seed, and nothing else, since it is
computed from each run's ``predictions.parquet`` (:mod:`training.predictions`).

An FC ensemble is scored like a single FC variant: its own cut (the FC layer's 0.5, a logit of 0), and every
label-free cut of :func:`training.per_building.label_free_cuts` computed from the mean logits of the building's
calibration part. An unsupervised ensemble (``ens-unsup-RD``) scores -A averaged over the seeds, so its AUROC (the
primary figure of an unsupervised variant) is that of the mean anomaly score; its cut is the mean of the seeds'
a_th (each run's ``threshold`` in ``metrics.json``), and every label-free cut on the mean -A of the building's
calibration part (:func:`training.per_building.unsup_cuts`' rules). An ensemble of ``-own`` twins
(:mod:`training.own_maps`) averages -A_own, and its own cut on each building is the a_th rule applied to the mean
-A_own of that building's calibration auto-positives, as for one twin. A calibrated variant (a per-building a_th or
standardised features) has no ensemble here. The chance check is the same (:func:`training.chance.check_building`,
without the hold-out rule, since the ensemble has no early-stopping hold-out of its own). A variant enters the
ensemble only where every seed's run has scored the same frames; otherwise the fold has no ensemble row for it, and
the note says why.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from schemas.layout import RunLayout
from training.chance import check_building
from training.fold_table import OWN_CUT, BuildingScore
from training.metrics import auroc, binary_metrics
from training.own_maps import is_own, own_a_th
from training.per_building import MIN_CALIBRATION_FRAMES, label_free_cuts
from training.predictions import read_predictions

ENSEMBLE_PREFIX = "ens-"
ENSEMBLE_SEED = -1  # the seed column of an ensemble's rows: every seed of the fold
OWN_PROB = 0.5  # the FC layer's own cut


def _sigmoid(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    out: npt.NDArray[np.float64] = 1.0 / (1.0 + np.exp(-x))
    return out


def _keyed(t: pa.Table) -> dict[tuple[str, str], int]:
    return {(s, f): i for i, (s, f) in enumerate(zip(t.column("split").to_pylist(), t.column("frame_id").to_pylist(),
                                                     strict=True))}


def mean_logits(tables: Sequence[pa.Table]) -> tuple[pa.Table, npt.NDArray[np.float64]] | None:
    """The first table (its frames, splits, buildings and labels) and the mean score of every table over its
    rows; None where the tables do not hold the same (split, frame) rows."""
    first = tables[0]
    keys = _keyed(first)
    total = np.asarray(first.column("score").to_numpy(), np.float64).copy()
    for t in tables[1:]:
        other = _keyed(t)
        if other.keys() != keys.keys():
            return None
        order = np.asarray([other[k] for k in keys], np.int64)
        total += np.asarray(t.column("score").to_numpy(), np.float64)[order]
    return first, total / len(tables)


def _unsup_cut(variant: str, runs: Sequence[tuple[int, RunLayout]]) -> float | None:
    """The mean of the seeds' a_th as a cut on -A, or None where a run has none or is calibrated."""
    ths = _seed_values(variant, runs, "threshold")
    return None if ths is None else -float(np.mean(ths))


def _own_percentile(variant: str, runs: Sequence[tuple[int, RunLayout]]) -> float | None:
    """An ``-own`` twin's a_th percentile (the seeds' mean), which each building's own GO views turn into its cut;
    None where a run has none."""
    pcts = _seed_values(variant, runs, "percentile")
    return None if pcts is None else float(np.mean(pcts))


def _seed_values(variant: str, runs: Sequence[tuple[int, RunLayout]], key: str) -> list[float] | None:
    """``key`` of each seed's ``metrics.json`` for ``variant``; None where a run lacks it or is calibrated."""
    out = []
    for _, run in runs:
        try:
            m = json.loads(run.metrics(variant).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None
        calibrated = (m.get("calibration") or {}).get("mode", "none") != "none" if isinstance(m, dict) else True
        if not isinstance(m, dict) or key not in m or calibrated:
            return None
        out.append(float(m[key]))
    return out


def ensemble_scores(fold: int, variant: str, method: str, runs: Sequence[tuple[int, RunLayout]]
                    ) -> tuple[list[BuildingScore], str | None]:
    """A fold's ``ens-<variant>`` figures per validation and test building and rule (empty, with a note, where
    fewer than two seeds have predictions or they scored different frames)."""
    tables = [t for _, run in runs if (t := read_predictions(run, variant)) is not None]
    name = ENSEMBLE_PREFIX + variant
    if len(runs) < 2:
        return [], None
    unsup = variant.startswith("unsup-")
    unsup_cut = own_pct = None  # eq. 5: the seeds' mean a_th on -A; a twin: the percentile of its a_th rule
    if unsup:
        if is_own(variant):
            own_pct = _own_percentile(variant, runs)
        else:
            unsup_cut = _unsup_cut(variant, runs)
        if unsup_cut is None and own_pct is None:
            return [], f"fold {fold}: no {name} (a run's a_th is missing or calibrated per building)"
    if len(tables) < len(runs):
        return [], (f"fold {fold}: no {name} ({len(runs) - len(tables)} of {len(runs)} runs have no "
                    f"predictions.parquet; re-run `gonogo-train evaluate` on them)")
    merged = mean_logits(tables)
    if merged is None:
        return [], f"fold {fold}: no {name} (the seeds' runs scored different frames)"
    table, logit = merged
    split = np.asarray(table.column("split").to_pylist(), dtype=object)
    building = np.asarray(table.column("building").to_pylist(), dtype=object)
    auto = np.asarray(table.column("auto_positive").to_pylist(), bool)
    go_col = table.column("go").to_pylist()
    out: list[BuildingScore] = []
    for s in ("val", "test"):
        for b in sorted(set(building[split == s])):
            m = (split == s) & (building == b)
            go = np.asarray([go_col[i] for i in np.flatnonzero(m)], bool)
            lg = logit[m]
            a = auroc(go, lg)
            cal = (split == "calibration") & (building == b)
            if unsup:  # -A against the mean a_th, and the label-free cuts on -A
                enough = int((cal & auto).sum()) >= MIN_CALIBRATION_FRAMES
                if own_pct is not None:  # the a_th rule on the building's own mean -A_own
                    if not enough:
                        continue
                    cut = -own_a_th(-logit[cal & auto], own_pct)
                else:
                    assert unsup_cut is not None
                    cut = unsup_cut
                calls = {OWN_CUT: lg > cut}
                if enough:
                    calls |= {rule: lg >= c for rule, c in label_free_cuts(
                        logit[cal & auto], logit[cal], cut, probability=False).items()}
            else:
                cuts = {OWN_CUT: OWN_PROB}
                if int((cal & auto).sum()) >= MIN_CALIBRATION_FRAMES:
                    cuts |= label_free_cuts(_sigmoid(logit[cal & auto]), logit[cal], OWN_PROB)
                prob = _sigmoid(lg)
                calls = {rule: prob >= cut for rule, cut in cuts.items()}
            flagged = bool(check_building(name, s, b, go, calls[OWN_CUT], lg))
            for rule, pred in calls.items():
                r = binary_metrics(go, pred)
                out.append(BuildingScore(variant=name, method=method, rule=rule, fold=fold, seed=ENSEMBLE_SEED,
                                         building=str(b), split=s, n=int(m.sum()), n_go=int(go.sum()),
                                         n_no_go=int((~go).sum()), accuracy=r.accuracy,
                                         recall_go=r.recall_go, recall_no_go=r.recall_no_go, auroc=a,
                                         chance_flagged=flagged))
    return out, None


def fold_ensembles(fold: int, runs: Sequence[tuple[int, RunLayout]], scores: Sequence[BuildingScore]
                   ) -> tuple[list[BuildingScore], list[str]]:
    """Every FC and unsupervised variant's seed ensemble of one fold (the variants and methods are those of
    ``scores``, the single runs' figures of the fold)."""
    out: list[BuildingScore] = []
    notes: list[str] = []
    methods = {s.variant: s.method for s in scores
               if s.fold == fold and s.variant.startswith(("fc-", "unsup-")) and s.seed != ENSEMBLE_SEED}
    encounters = {(s.building, s.split): s.no_go_encounters for s in scores
                  if s.fold == fold and s.no_go_encounters is not None}  # the same frames for every seed
    for variant, method in methods.items():
        rows, note = ensemble_scores(fold, variant, f"seed ensemble of {method}" if method else "seed ensemble",
                                     runs)
        out += [replace(r, no_go_encounters=encounters.get((r.building, r.split))) for r in rows]
        if note:
            notes.append(note)
    return out, notes
