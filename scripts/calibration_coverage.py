"""The label-free cut from more of a building's driving: does calibration coverage mend the cut?

    python scripts/calibration_coverage.py SWEEP_DIR --extra DATASET [--variant fc-RDF] [--seed 0] [--json OUT]

For every fold run of a finished fold sweep (``gonogo-train sweep --folds K``, its ``seed-S`` runs), this compares
the label-free cut rules (``pNN`` and ``pNN-down``, :mod:`training.per_building`) fitted on two calibration sets of
each validation and test building:

- **(a)** the unflipped auto-positives of the split's calibration part, as the sweep itself does (read from the
  variant's ``predictions.parquet``: the figures of (a) are the sweep's own);
- **(b)** those plus the unflipped auto-positives of the same building in ``--extra``, a dataset of other
  recordings of the same buildings that no model trained on, scored by the fold run's own model.

It prints, per split, each rule's mean, sample sd and minimum accuracy over the buildings, the buildings below
0.75, and the count of buildings whose calibration auto-positives' median logit lies more than half the evaluated
GO / NO GO gap away from the evaluated GO median. No label is read but to score the evaluated frames, and no
evaluated frame is in either calibration set. docs/crossval.md gives the plan and the figures.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow.parquet as pq

from pipeline.dataset.manifest import read_frames
from schemas.layout import DatasetLayout, RunLayout
from training.data import load_images
from training.inference import load_classifier
from training.metrics import auroc, binary_metrics
from training.per_building import CUT_PERCENTILES, DOWN_SUFFIX, TWO_MODE_RULE, label_free_cuts, rule_name

SETS = ("a", "b")
BELOW = 0.75


def _sigmoid(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    out: npt.NDArray[np.float64] = 1.0 / (1.0 + np.exp(-x))
    return out


def _logit(p: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    q = np.clip(p, 1e-12, 1 - 1e-12)
    out: npt.NDArray[np.float64] = np.log(q / (1 - q))
    return out


def building_rows(sweep: Path, extra: DatasetLayout, variant: str, seed: int) -> list[dict[str, Any]]:
    """One row per (fold run, held-out building): AUROC, the own cut's accuracy, and every rule on both sets."""
    fx = read_frames(extra, columns=["frame_id", "building", "image_path", "flipped", "auto_label"]).to_pandas()
    fx = fx[(~fx.flipped) & (fx.auto_label == "positive")]
    rows: list[dict[str, Any]] = []
    for run_dir in sorted(sweep.glob(f"fold-*/seed-{seed}")):
        preds = pq.read_table(RunLayout(run_dir).predictions(variant)).to_pandas()
        clf = load_classifier(run_dir, variant, device="cpu")
        own = float(clf.threshold)
        for b in sorted(set(preds.loc[preds.split != "calibration", "building"])):
            ev = preds[(preds.building == b) & (preds.split != "calibration")]
            cal = preds[(preds.building == b) & (preds.split == "calibration") & preds.auto_positive.astype(bool)
                        & ~preds.frame_id.str.endswith(":flip")]
            xb = fx[fx.building == b]
            imgs = load_images(extra, list(xb.image_path), [False] * len(xb), clf.image_size, f"{b}: other recordings")
            extra_logit = _logit(clf.prob_from_tensor(imgs).double().numpy())
            go = ev.go.to_numpy(bool)
            score = ev.score.to_numpy(np.float64)
            prob = _sigmoid(score)
            go_med, no_go_med = float(np.median(score[go])), float(np.median(score[~go]))
            row: dict[str, Any] = {"run": str(run_dir.relative_to(sweep)), "building": b,
                                   "split": str(ev.split.iloc[0]), "auroc": auroc(go, prob),
                                   "own": binary_metrics(go, prob >= own).accuracy,
                                   "eval_go_median": go_med, "eval_no_go_median": no_go_med}
            part = cal.score.to_numpy(np.float64)
            for name, logits in (("a", part), ("b", np.concatenate([part, extra_logit]))):
                med = float(np.median(logits))
                row[f"n_{name}"], row[f"median_{name}"] = len(logits), med
                row[f"gap_{name}"] = bool(abs(med - go_med) > 0.5 * abs(go_med - no_go_med))
                # the sweep's own rules (the part's auto-positives stand in for its frames: `modes` is not read)
                cuts = label_free_cuts(_sigmoid(logits), logits, own)
                for rule, c in cuts.items():
                    if rule == TWO_MODE_RULE:
                        continue
                    m = binary_metrics(go, prob >= c)
                    row[f"{name}:{rule}"] = m.accuracy
                    row[f"{name}:{rule}:recall_go"] = m.recall_go
                    row[f"{name}:{rule}:recall_no_go"] = m.recall_no_go
            rows.append(row)
            print(f"{row['run']} {b} ({row['split']}): AUROC {row['auroc']:.3f}, own {row['own']:.3f}, "
                  f"calibration median (a) {row['median_a']:.1f} / (b) {row['median_b']:.1f}, "
                  f"evaluated GO {go_med:.1f} / NO GO {no_go_med:.1f}", flush=True)
    return rows


def summary(rows: list[dict[str, Any]]) -> list[str]:
    """Per split: each rule's mean, sample sd, min and buildings below 0.75; the gap count of each set."""
    rules = ["own"] + [f"{s}:{rule_name(p)}{d}" for s in SETS for p in CUT_PERCENTILES for d in ("", DOWN_SUFFIX)]
    lines: list[str] = []
    for split in ("val", "test"):
        rs = [r for r in rows if r["split"] == split]
        if not rs:
            continue
        lines.append(f"{split}: {len(rs)} buildings")
        for rule in rules:
            v = np.array([r[rule] for r in rs], np.float64)
            sd = float(v.std(ddof=1)) if len(v) > 1 else float("nan")
            lines.append(f"  {rule:12s} {v.mean():.3f} ± {sd:.3f} [min {v.min():.3f}], "
                         f"{int((v < BELOW).sum())} below {BELOW}")
        for s in SETS:
            lines.append(f"  gap count ({s}): {sum(bool(r[f'gap_{s}']) for r in rs)} of {len(rs)}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("sweep", type=Path, help="a finished fold sweep (gonogo-train sweep --folds K)")
    ap.add_argument("--extra", type=Path, required=True, help="a dataset of other recordings of the same buildings")
    ap.add_argument("--variant", default="fc-RDF")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write every building's row here")
    args = ap.parse_args()
    rows = building_rows(args.sweep, DatasetLayout(args.extra), args.variant, args.seed)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    for line in summary(rows):
        print(line)


if __name__ == "__main__":
    main()
