"""Unsupervised GONet against the trivial reconstructors, per held-out building, with and without adaptation.

    python scripts/unsup_buildings.py --dataset DS RUN_DIR [--adapt-steps 300] [--json OUT.json]

For a finished, evaluated run (``gonogo-train all``: its ``unsup-RD`` and ``recon-*`` metrics fix each row's a_th
and the rule that gave it, chosen on the validation buildings) this scores every validation and test building's
labeled frames on its own: the AUROC of -A (the primary figure), the accuracy and both recalls at the row's
a_th; for ``unsup-RD`` also with Gen^-1 fine-tuned on the building's calibration part (:mod:`training.adapt`,
its a_th from the held half of that part). Prints one table per split and the mean, spread (standard deviation)
and minimum over its buildings. Labels are read only to score.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np
import torch

from schemas.layout import RunLayout
from training.adapt import AdaptConfig, compare_adaptation
from training.baselines.reconstructors import PCA, MeanImage, NearestFrame, Reconstructor
from training.checkpoint import load_backbone
from training.config import TrainConfig
from training.data import LabeledSet, gan_training_pool, load_labeled
from training.features import anomaly_score, extract_features
from training.metrics import auroc, binary_metrics
from training.run import read_run_info
from training.runtime import make_runtime

ROWS = ("unsup-RD", "recon-mean", "recon-pca", "recon-nn")


def _metrics(run: RunLayout, variant: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(run.metrics(variant).read_text())
    return data


def _block(go: np.ndarray, anomaly: np.ndarray, th: float) -> dict[str, Any]:
    m = binary_metrics(go, anomaly < th)
    return {"auroc": auroc(go, -anomaly), "accuracy": m.accuracy, "recall_go": m.recall_go,
            "recall_no_go": m.recall_no_go}


def score_buildings(run_dir: Path, dataset: Path, adapt_steps: int) -> dict[str, dict[str, dict[str, Any]]]:
    """split -> building -> row -> figures."""
    run = RunLayout(run_dir)
    cfg = TrainConfig.from_dict(read_run_info(run)["config"])
    rt = make_runtime(cfg.device, cfg.precision, cfg.threads)
    backbone = load_backbone(run, cfg.features)
    rt.prepare(backbone.module)
    size = cfg.model.image_size
    pool = gan_training_pool(dataset, size, cfg.gan, cfg.seed).pool.images
    k = int(_metrics(run, "recon-pca")["pca_k"])
    models: dict[str, Reconstructor] = {"recon-mean": MeanImage().fit(pool), "recon-pca": PCA(k).fit(pool),
                                        "recon-nn": NearestFrame().fit(pool)}
    th = {v: float(_metrics(run, v)["threshold"]) for v in ROWS}
    e = _metrics(run, "unsup-RD")
    lam = cfg.features.lam
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for split in ("val", "test"):
        data: LabeledSet = load_labeled(dataset, split, size)
        out[split] = {}
        for b in sorted(set(data.buildings)):
            idx = torch.as_tensor([i for i, x in enumerate(data.buildings) if x == b])
            images, go = data.images[idx], data.go.numpy()[idx.numpy()]
            f = extract_features(backbone.module, images, rt, keep="")
            rows = {"unsup-RD": _block(go, anomaly_score(f.r_s, f.d_s, lam, "RD"), th["unsup-RD"])}
            for v, model in models.items():
                rows[v] = _block(go, model.residuals(images, cfg.features), th[v])
            if adapt_steps > 0:
                cmp = compare_adaptation(backbone, rt, data_layout(dataset), b, images, go, size,
                                         AdaptConfig(steps=adapt_steps, lam=cfg.invgen.lam, seed=cfg.seed),
                                         subset="RD", lam=lam, percentile=float(e.get("percentile", 95.0)))
                rows["unsup-RD adapted"] = cmp.with_adaptation
                rows["unsup-RD (a_th of the held half)"] = cmp.without
            out[split][b] = rows
            print(f"{split} {b}: " + "; ".join(f"{v} AUROC {r['auroc']:.3f} acc {r['accuracy']:.3f}"
                                             for v, r in rows.items()), flush=True)
    return out


def data_layout(dataset: Path) -> Any:
    from pipeline.dataset.directory import open_dataset

    return open_dataset(dataset)


def summary(scores: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """Markdown: per split, each row's mean / spread / min over buildings of AUROC, accuracy and both recalls."""
    lines = []
    for split, buildings in scores.items():
        names = list(next(iter(buildings.values())))
        lines += [f"### {split}: {len(buildings)} buildings ({', '.join(buildings)})", "",
                  "| row | AUROC mean ± sd (min) | accuracy mean ± sd (min) | recall GO mean | recall NO GO mean |",
                  "|---|---:|---:|---:|---:|"]
        for v in names:
            def stat(key: str, v: str = v, buildings: dict[str, dict[str, Any]] = buildings) -> str:
                vals = [r[v][key] for r in buildings.values() if r[v][key] is not None]
                if not vals:
                    return "n/a"
                sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
                return f"{statistics.mean(vals):.3f} ± {sd:.3f} ({min(vals):.3f})"

            rgo = statistics.mean(r[v]["recall_go"] for r in buildings.values())
            rng = statistics.mean(r[v]["recall_no_go"] for r in buildings.values())
            lines.append(f"| {v} | {stat('auroc')} | {stat('accuracy')} | {rgo:.3f} | {rng:.3f} |")
        lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--adapt-steps", type=int, default=300)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    scores = score_buildings(args.run, args.dataset, args.adapt_steps)
    print("\n".join(summary(scores)))
    if args.json:
        args.json.write_text(json.dumps(scores, indent=1))


if __name__ == "__main__":
    main()
