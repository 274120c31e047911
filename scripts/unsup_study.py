"""The unsupervised variant's settings, chosen on the validation building of finished runs (docs/unsupervised.md).

    python scripts/unsup_study.py --dataset DS RUN_DIR [RUN_DIR ...]    # e.g. a sweep's seed-0 seed-1 seed-2
    python scripts/unsup_study.py --dataset DS RUN_DIR --figures DIR    # and X / X' grids of the first run

For each run it scores the train positives kept out of the GAN pool, the validation and test labeled sets and
each held-out building's calibration part (auto-positives, no label) with the run's backbone, then, for every
lambda of A = (1 - lambda) R_s + lambda D_s, percentile and source of a_th (the train positives, or the
building's own calibration part), prints the validation accuracy and AUROC of -A beside the test figures, mean
over the runs. A setting is to be chosen on the validation columns alone; the test columns are for the report.
With ``--figures DIR`` it also draws, for the first run, X above X' = Gen(Gen^-1(X)) for the first GO and NO GO
frames of each held-out labeled set (``DIR/reconstruction_<split>_<go|no_go>.png``), titled with R_s.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch

from schemas.layout import DatasetLayout, RunLayout
from training.calibration import part_stats
from training.checkpoint import Backbone, load_backbone
from training.config import TrainConfig
from training.data import load_labeled
from training.features import anomaly_score, extract_features, reconstruct
from training.figures import reconstruction_grid
from training.metrics import auroc, binary_metrics, percentile_threshold
from training.run import read_run_info
from training.runtime import Runtime, make_runtime
from training.train_fc import unseen_positives

LAMBDAS = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0)
PERCENTILES = (90.0, 95.0, 99.0)
SOURCES = ("train", "building")
Scalars = tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]  # R_s, D_s


@dataclass(frozen=True)
class HeldOut:
    """A validation or test building's labeled set and calibration part, scored."""

    building: str
    go: npt.NDArray[np.bool_]
    rd: Scalars  # of the labeled set
    cal: Scalars  # of the calibration part's auto-positives


@dataclass(frozen=True)
class ScoredRun:
    train: Scalars  # the train positives the run's a_th comes from
    held_out: dict[str, HeldOut]  # val, test


def open_backbone(run: RunLayout) -> tuple[TrainConfig, Runtime, Backbone]:
    """A finished run's config, a runtime for it and its GAN and Gen^-1, prepared on that runtime."""
    cfg = TrainConfig.from_dict(read_run_info(run)["config"])
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    backbone = load_backbone(run, cfg.features)
    rt.prepare(backbone.module)
    return cfg, rt, backbone


def score_run(run_dir: Path, dataset: Path) -> ScoredRun:
    """R_s and D_s of the run's a_th positives and, per held-out split, of its labeled set and calibration part."""
    run, ds = RunLayout(run_dir), DatasetLayout(dataset)
    cfg, rt, backbone = open_backbone(run)
    size = cfg.model.image_size
    train = load_labeled(ds, "train", size)
    feats = extract_features(backbone.module, train.images, rt, keep="")
    pos = unseen_positives(run, backbone, train)
    held_out = {}
    for split in ("val", "test"):
        data = load_labeled(ds, split, size)
        f = extract_features(backbone.module, data.images, rt, keep="")
        stats = part_stats(ds, backbone, rt, data.buildings[0], size, "shift")
        held_out[split] = HeldOut(data.buildings[0], data.go.numpy(), (f.r_s, f.d_s), (stats.r_s, stats.d_s))
    return ScoredRun((feats.r_s[pos], feats.d_s[pos]), held_out)


def draw_reconstructions(run_dir: Path, dataset: Path, out: Path, n: int = 8) -> list[Path]:
    """X above X' for the first ``n`` GO and NO GO frames of each held-out labeled set, titled with R_s."""
    run, ds = RunLayout(run_dir), DatasetLayout(dataset)
    cfg, rt, backbone = open_backbone(run)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for split in ("val", "test"):
        data = load_labeled(ds, split, cfg.model.image_size)
        go = data.go.numpy()
        for label, mask in (("go", go), ("no_go", ~go)):
            idx = torch.as_tensor(np.flatnonzero(mask)[:n])
            sel = data.images[idx]
            rec = reconstruct(backbone.module, sel, rt)
            r_s = extract_features(backbone.module, sel, rt, keep="").r_s
            title = f"{split} {data.buildings[0]} {'GO' if label == 'go' else 'NO GO'}: X (top) and X' (bottom)"
            written.append(reconstruction_grid(out / f"reconstruction_{split}_{label}.png", sel, rec,
                                               r_s.tolist(), title))
    return written


def evaluate(runs: list[ScoredRun], lam: float, pct: float, source: str,
             split: str) -> tuple[float, float, float, float]:
    """Mean accuracy, min accuracy, mean AUROC of -A and mean recall of GO over the runs."""
    acc, aur, rec = [], [], []
    for r in runs:
        block = r.held_out[split]
        ref = r.train if source == "train" else block.cal
        a = anomaly_score(block.rd[0], block.rd[1], lam)
        th = percentile_threshold(anomaly_score(ref[0], ref[1], lam), pct)
        m = binary_metrics(block.go, a < th)
        area = auroc(block.go, -a)
        acc.append(m.accuracy)
        aur.append(float("nan") if area is None else area)
        rec.append(m.recall_go)
    return float(np.mean(acc)), float(np.min(acc)), float(np.mean(aur)), float(np.mean(rec))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+", help="finished run directories (e.g. a sweep's seed-K)")
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--figures", type=Path, help="also write X / X' grids of the first run here")
    args = ap.parse_args()
    if args.figures is not None:
        for path in draw_reconstructions(args.runs[0], args.dataset, args.figures):
            print(f"wrote {path}")
    runs = [score_run(run, args.dataset) for run in args.runs]
    for split in ("val", "test"):
        b = runs[0].held_out[split]
        go, rd, cal = b.go, b.rd, b.cal
        print(f"{split} {b.building}: R_s GO {rd[0][go].mean():.3f} / NO GO {rd[0][~go].mean():.3f}, D_s GO "
              f"{rd[1][go].mean():.3f} / NO GO {rd[1][~go].mean():.3f}; calibration part R_s {cal[0].mean():.3f} "
              f"D_s {cal[1].mean():.3f} (run 1)")
    train_rd = runs[0].train
    print(f"train positives kept out of the pool: R_s {train_rd[0].mean():.3f}, D_s {train_rd[1].mean():.3f} (run 1)")
    print("| lambda | pct | a_th from | val accuracy (mean, min) | val AUROC | test accuracy (mean, min) | test AUROC "
          "| test recall GO |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|")
    for lam in LAMBDAS:
        for pct in PERCENTILES:
            for source in SOURCES:
                v = evaluate(runs, lam, pct, source, "val")
                t = evaluate(runs, lam, pct, source, "test")
                print(f"| {lam:.1f} | {pct:g} | {source} | {v[0]:.3f}, {v[1]:.3f} | {v[2]:.3f} | {t[0]:.3f}, "
                      f"{t[1]:.3f} | {t[2]:.3f} | {t[3]:.2f} |")


if __name__ == "__main__":
    main()
