"""A held-out building's figure from more of its driving: how much of a per-building accuracy is two encounters?

    python scripts/more_driving.py SWEEP_DIR --extra DATASET --world SIM_DIR --rule RULE \
        [--variant fc-RDF|trivial] [--seed 0 | --seeds 0,1,2] [--json OUT]

A fold sweep (``gonogo-train sweep --folds K``) scores each held-out building on one evaluated recording: about
80 frames, in which a robot meets a median of two obstacles. This script scores the same fold models on ``--extra``,
a dataset of other recordings of the same buildings that no model trained on (the simulator's ``--recordings-per-
building`` beyond those in the sweep's dataset), and gives each validation and test building's accuracy on:

- **sweep**: the sweep's own evaluated frames (read from the variant's ``predictions.parquet``: the sweep's figure);
- **extra**: the other recordings' frames, chosen as a split's sets choose them: the distinct views (one per
  near-duplicate group, unflipped) that are auto-positives (GO) or, among the rest, truly NO GO by the simulator's
  truth (``--world``); the unlabelled frames that are truly GO are left out, as the sets leave them out;
- **pooled**: both together.

A variant without ``predictions.parquet`` (``trivial``, the baseline a fold sweep fits beside GONet) is scored
on the sweep's evaluated frames too, taken with their labels from fc-RDF's predictions (the same sets), at its
own cut only.

Every cut is the one the sweep used: ``RULE`` (``own``, ``pNN`` or ``pNN-down``, :mod:`training.per_building`)
fitted on the building's calibration part, so no frame of ``--extra`` sets a cut and no label is read but to score.
With ``--seeds``, it scores each seed's fold models in turn and then the seed ensemble as the sweep's ``ens-``
rows make it (:mod:`training.seed_ensemble`: the mean logit over the seeds, cut at a logit of 0, the own cut;
``--rule own`` only). Its sweep rows reproduce the sweep's ``ens-`` figures.

It also counts the obstacle **encounters** behind each figure: runs of consecutive truly NO GO frames of a
recording that hold an evaluated frame. docs/crossval.md gives the figures.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow.parquet as pq
import torch

from pipeline.dataset.manifest import read_frames, read_recordings
from schemas.layout import DatasetLayout, RunLayout, SimLayout
from training.data import load_images
from training.inference import load_classifier
from training.metrics import auroc, binary_metrics
from training.per_building import CUT_PERCENTILES, DOWN_SUFFIX, label_free_cuts, rule_name

BELOW = 0.75
PARTS = ("sweep", "extra", "pooled")


FRAMES_OF = "fc-RDF"  # whose predictions give the evaluated frames of a variant that stores none


def _sigmoid(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    out: npt.NDArray[np.float64] = 1.0 / (1.0 + np.exp(-x))
    return out


def truth_events(world: SimLayout, recordings: pd.DataFrame) -> dict[tuple[str, int], tuple[bool, int]]:
    """``(recording_id, stamp_ns) -> (traversable, encounter)``: an encounter is a run of consecutive truly NO GO
    frames of one recording (numbered within the recording)."""
    out: dict[tuple[str, int], tuple[bool, int]] = {}
    for rid, building, name in zip(recordings.recording_id, recordings.building, recordings.name, strict=True):
        t = pq.read_table(world.truth(str(building), Path(str(name)).stem),
                          columns=["stamp_ns", "traversable"]).to_pandas().sort_values("stamp_ns")
        run = (t.traversable != t.traversable.shift()).cumsum()
        for s, tr, e in zip(t.stamp_ns, t.traversable, run, strict=True):
            out[(str(rid), int(s))] = (bool(tr), int(e))
    return out


def _key(frame_id: str) -> tuple[str, int]:
    rid, stamp = frame_id.split(":")[:2]
    return rid, int(stamp)


def extra_frames(extra: DatasetLayout, truth: dict[tuple[str, int], tuple[bool, int]]) -> pd.DataFrame:
    """The extra dataset's evaluable frames, as a split's sets would hold them, with their truth."""
    fx = read_frames(extra, columns=["frame_id", "building", "image_path", "flipped", "auto_label", "sample_index",
                                     "view_group"]).to_pandas()
    fx = fx[~fx.flipped & (fx.view_group.isna() | (fx.view_group == fx.sample_index))].copy()
    fx["go"] = [truth[_key(f)][0] for f in fx.frame_id]
    keep = (fx.auto_label == "positive") & fx.go | (fx.auto_label != "positive") & ~fx.go
    out: pd.DataFrame = fx[keep]
    return out


def encounters(frame_ids: list[str], go: npt.NDArray[np.bool_],
               truth: dict[tuple[str, int], tuple[bool, int]]) -> int:
    """How many NO GO encounters the NO GO frames among ``frame_ids`` come from."""
    return len({(_key(f)[0], truth[_key(f)][1]) for f, g in zip(frame_ids, go, strict=True) if not g})


def part_metrics(name: str, go: npt.NDArray[np.bool_], score: npt.NDArray[np.float64],
                 cut: float) -> dict[str, Any]:
    """One part's figures, keyed ``<name>_<figure>``: frames, GO share, accuracy, balanced accuracy and AUROC of a
    score called GO at or above ``cut`` (NaN where the part is empty or holds one class)."""
    m = binary_metrics(go, score >= cut)
    n, both = len(go), bool(go.any() and (~go).any())
    return {f"{name}_n": n, f"{name}_go_share": float(go.mean()) if n else float("nan"),
            f"{name}_accuracy": m.accuracy if n else float("nan"),
            f"{name}_balanced": 0.5 * (m.recall_go + m.recall_no_go) if both else float("nan"),
            f"{name}_auroc": auroc(go, score) if both else float("nan")}


def building_rows(sweep: Path, extra: DatasetLayout, world: SimLayout, rule: str, variant: str,
                  seeds: Sequence[int], frames: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """One row per (seed, fold run, held-out building): accuracy, AUROC and encounters of each part; each scored
    frame of the sweep and extra parts is appended to ``frames`` when given. The extra recordings' truth and
    images are read once for all seeds."""
    truth = truth_events(world, read_recordings(extra).to_pandas())
    fx = extra_frames(extra, truth)
    extra_images: dict[tuple[str, int], torch.Tensor] = {}
    rows: list[dict[str, Any]] = []
    for seed, run_dir in ((s, d) for s in seeds for d in sorted(sweep.glob(f"fold-*/seed-{s}"))):
        source = DatasetLayout(run_dir.parent / "dataset")
        truth.update(truth_events(world, read_recordings(source).to_pandas()))  # the same recordings every fold
        stored = RunLayout(run_dir).predictions(variant)
        direct = not stored.is_file()  # no scores of its own: score the sweep's frames here
        preds = pq.read_table(stored if not direct else RunLayout(run_dir).predictions(FRAMES_OF)).to_pandas()
        clf = load_classifier(run_dir, variant, device="cpu")
        own = float(clf.threshold)
        if direct:
            if rule != "own":
                raise SystemExit(f"{variant} has no predictions.parquet: only --rule own scores it")
            paths = read_frames(source).to_pandas().set_index("frame_id").image_path
            ev_all = preds[preds.split != "calibration"]
            imgs = load_images(source, list(paths.loc[ev_all.frame_id]), [False] * len(ev_all), clf.image_size,
                               f"{run_dir.parent.name}: evaluated frames")
            p = clf.prob_from_tensor(imgs).double().numpy()
            preds = preds.copy()
            preds.loc[ev_all.index, "score"] = np.log(np.clip(p, 1e-12, 1)) - np.log(np.clip(1 - p, 1e-12, 1))
        for b in sorted(set(preds.loc[preds.split != "calibration", "building"])):
            ev = preds[(preds.building == b) & (preds.split != "calibration")]
            cal = preds[(preds.building == b) & (preds.split == "calibration") & preds.auto_positive.astype(bool)
                        & ~preds.frame_id.str.endswith(":flip")]
            logits = cal.score.to_numpy(np.float64)
            cuts = label_free_cuts(_sigmoid(logits), logits, own)
            cut = own if rule == "own" else cuts[rule]  # main() refused `modes`
            xb = fx[fx.building == b]
            if (b, clf.image_size) not in extra_images:
                extra_images[(b, clf.image_size)] = load_images(extra, list(xb.image_path), [False] * len(xb),
                                                                clf.image_size, f"{b}: other recordings")
            imgs = extra_images[(b, clf.image_size)]
            sweep_part = (list(ev.frame_id), ev.go.to_numpy(bool), _sigmoid(ev.score.to_numpy(np.float64)))
            extra_part = (list(xb.frame_id), xb.go.to_numpy(bool), clf.prob_from_tensor(imgs).double().numpy())
            pooled = (sweep_part[0] + extra_part[0], np.concatenate([sweep_part[1], extra_part[1]]),
                      np.concatenate([sweep_part[2], extra_part[2]]))
            row: dict[str, Any] = {"run": str(run_dir.relative_to(sweep)), "seed": seed, "building": b,
                                   "split": str(ev.split.iloc[0])}
            if frames is not None:
                for name, (ids, go, prob) in (("sweep", sweep_part), ("extra", extra_part)):
                    frames.extend({"run": row["run"], "seed": seed, "building": b, "split": row["split"],
                                   "part": name, "frame_id": f, "go": bool(g), "p_go": float(q), "cut": float(cut)}
                                  for f, g, q in zip(ids, go, prob, strict=True))
            for name, (ids, go, prob) in zip(PARTS, (sweep_part, extra_part, pooled), strict=True):
                row.update(part_metrics(name, go, prob, cut))
                row[f"{name}_encounters"] = encounters(ids, go, truth)
            rows.append(row)
            print(f"{row['run']} {b} ({row['split']}): " + ", ".join(
                f"{p} {row[p + '_accuracy']:.3f} ({row[p + '_n']} frames, {row[p + '_encounters']} encounters)"
                for p in PARTS), flush=True)
    return rows


def summary(rows: list[dict[str, Any]]) -> list[str]:
    """Per split and part: accuracy mean, sample sd, min and buildings below 0.75; AUROC mean and min; the median
    count of encounters a building."""
    lines: list[str] = []
    for split in ("val", "test"):
        rs = [r for r in rows if r["split"] == split]
        if not rs:
            continue
        lines.append(f"{split}: {len(rs)} buildings")
        for p in PARTS:
            acc = np.array([r[f"{p}_accuracy"] for r in rs], np.float64)
            bal = np.array([r[f"{p}_balanced"] for r in rs], np.float64)
            share = np.array([r[f"{p}_go_share"] for r in rs], np.float64)
            roc = np.array([r[f"{p}_auroc"] for r in rs], np.float64)
            enc = np.array([r.get(f"{p}_encounters", np.nan) for r in rs], np.float64)
            sd = float(acc.std(ddof=1)) if len(acc) > 1 else float("nan")
            low = [str(r["building"]) for r, a in zip(rs, acc, strict=True) if a < BELOW]
            named = f" ({', '.join(low)})" if low else ""
            lines.append(f"  {p:7s} accuracy {np.nanmean(acc):.3f} ± {sd:.3f} [min {np.nanmin(acc):.3f}], "
                         f"{len(low)} below {BELOW}{named}; balanced {np.nanmean(bal):.3f} "
                         f"[min {np.nanmin(bal):.3f}]; GO share {np.nanmean(share):.2f}; AUROC {np.nanmean(roc):.3f} "
                         f"[min {np.nanmin(roc):.3f}]" + ("" if np.isnan(enc).all() else
                         f"; NO GO encounters a building: median {np.nanmedian(enc):.0f} "
                         f"[{np.nanmin(enc):.0f}-{np.nanmax(enc):.0f}]"))
    return lines


def ensemble_rows(frames: pd.DataFrame, seed_rows: Sequence[dict[str, Any]] = ()) -> list[dict[str, Any]]:
    """The seed ensemble's rows from every seed's scored ``frames`` (as :func:`building_rows` writes them): per
    fold, building and part, the mean logit over the seeds cut at 0. The encounters are the seeds' own rows'
    (``seed_rows``; the same frames under every seed), where given."""
    p = frames.p_go.clip(1e-12, 1 - 1e-12)
    frames = frames.assign(fold=frames.run.str.split("/").str[0], logit=np.log(p) - np.log(1 - p))
    seeds = frames.seed.nunique()
    e = frames.groupby(["fold", "building", "split", "part", "frame_id"]).agg(
        go=("go", "first"), logit=("logit", "mean"), n=("seed", "size")).reset_index()
    if (e.n != seeds).any():
        raise SystemExit("not every seed scored the same frames: no ensemble")
    counted = {(str(r["run"]).split("/")[0], str(r["building"])): r for r in seed_rows}
    rows: list[dict[str, Any]] = []
    for (fold, b, split), g in e.groupby(["fold", "building", "split"]):
        row: dict[str, Any] = {"run": f"{fold}/ensemble", "building": b, "split": split}
        parts = {"sweep": g[g.part == "sweep"], "extra": g[g.part == "extra"], "pooled": g}
        seed_row = counted.get((str(fold), str(b)))
        for name in PARTS:
            x = parts[name]
            row.update(part_metrics(name, x.go.to_numpy(bool), x.logit.to_numpy(np.float64), 0.0))
            if seed_row is not None:
                row[f"{name}_encounters"] = seed_row[f"{name}_encounters"]
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("sweep", type=Path, help="a finished fold sweep (gonogo-train sweep --folds K)")
    ap.add_argument("--extra", type=Path, required=True, help="a dataset of other recordings of the same buildings")
    ap.add_argument("--world", type=Path, required=True, help="the simulator output both datasets came from")
    ap.add_argument("--rule", required=True, help="the cut rule the sweep chose (own, pNN, pNN-down)")
    ap.add_argument("--variant", default="fc-RDF")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", help="comma-separated seeds: each seed's figures, then their ensemble's")
    ap.add_argument("--json", type=Path, help="write every building's row here")
    ap.add_argument("--frames", type=Path, help="write every scored frame here (Parquet)")
    args = ap.parse_args()
    rules = ["own"] + [rule_name(p) + d for p in CUT_PERCENTILES for d in ("", DOWN_SUFFIX)]
    if args.rule not in rules:  # not `modes`: it reads every frame of the part, which the sweep alone has
        ap.error(f"--rule {args.rule}: use one of {', '.join(rules)} (the sweep's table names its chosen rule)")
    seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else [args.seed]
    if len(seeds) > 1 and args.rule != "own":
        ap.error("--seeds: the ensemble is scored at its own cut only (--rule own)")
    frames: list[dict[str, Any]] = []
    rows = building_rows(args.sweep, DatasetLayout(args.extra), SimLayout(args.world), args.rule, args.variant,
                         seeds, frames)
    for seed in seeds:
        print(f"seed {seed}:")
        for line in summary([r for r in rows if r["seed"] == seed]):
            print(line)
    if len(seeds) > 1:
        ens = ensemble_rows(pd.DataFrame(frames), rows)
        print(f"ensemble of seeds {args.seeds} (mean logit, own cut):")
        for line in summary(ens):
            print(line)
        rows.extend(ens)
    if args.frames:
        pd.DataFrame(frames).to_parquet(args.frames, index=False)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
