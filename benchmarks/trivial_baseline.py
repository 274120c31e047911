"""The colour-shortcut check: can a trivial classifier tell GO from NO GO in the simulator's data?

Reproduces the demo's simulated frames (``gonogo-data simulate --buildings 4 --minutes 4 --seed 0`` by default:
same buildings, same drives, same renderer), samples them at 3 fps like ingest, takes the 128x128 front-lens crop
exactly as ingest does, and trains an L2-regularised logistic regression (numpy, full-batch gradient descent) on
16x16 RGB thumbnails of the crops of the train buildings, testing on a held-out building. Classes are balanced
per building by subsampling, so chance is 50%. Each held-out building is tried in turn (the demo's test
building is the last one); the figure reported is the best test accuracy over the regularisation grid, which
flatters the baseline. The simulator is meant to keep it at or below about 75%: colour and brightness alone
must not solve the task. ``--cnn`` also trains a small convolutional net on standardised 64x64 grey crops,
held out on the demo's test building, for contrast: a model that sees shape should do clearly better.

    .venv/bin/python -m benchmarks.trivial_baseline [--buildings 4] [--minutes 4] [--seed 0] [--cnn]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from simulator.camera import Renderer, camera_profile, front_crop
from simulator.floorplan import generate_building
from simulator.simulate import SimConfig, _plan, _seed, building_names

F64 = npt.NDArray[np.float64]


def sample_crops(config: SimConfig) -> dict[str, tuple[npt.NDArray[np.uint8], npt.NDArray[np.bool_],
                                                        npt.NDArray[np.bool_]]]:
    """Per building: front crops at 3 fps (N x 128 x 128 x 3 BGR), true traversability, auto-positive flags."""
    profile = camera_profile(config.camera)
    out = {}
    for bi, name in enumerate(building_names(config.buildings)):
        bseed = _seed(config.seed, 1, bi)
        building = generate_building(name, bseed)
        renderer = Renderer(building, profile, lens_px=config.lens_px, noise_seed=bseed)
        crops, trav, pos = [], [], []
        for ri in range(config.recordings_per_building):
            plan = _plan(building, bi, ri, config)
            t = (plan.truth.stamp_ns - plan.truth.stamp_ns[0]) / 1e9
            grid = np.arange(0.0, t[-1], 1.0 / 3.0)
            idx = np.unique(np.clip(np.searchsorted(t, grid), 0, t.size - 1))
            fast = plan.truth.speed[idx] > 0.3
            auto = np.zeros(idx.size, bool)
            for i in range(5, idx.size - 3):
                auto[i] = bool(fast[i - 5:i + 4].all())
            for j, i in enumerate(idx):
                small = renderer.render_small(float(plan.truth.x[i]), float(plan.truth.y[i]),
                                              float(plan.truth.yaw[i]), (plan.seed + int(i) * 7) % 4)
                frame = renderer.compose(small)
                _, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, config.jpeg_quality])
                crops.append(front_crop(cv2.imdecode(buf, cv2.IMREAD_COLOR), profile))
                trav.append(bool(plan.truth.traversable[i]))
                pos.append(bool(auto[j]))
        out[name] = (np.stack(crops), np.array(trav), np.array(pos))
    return out


def balanced(labels: npt.NDArray[np.bool_], rng: np.random.Generator) -> npt.NDArray[np.int64]:
    """Indices with as many positives as negatives (the majority class subsampled)."""
    a, b = np.flatnonzero(labels), np.flatnonzero(~labels)
    n = min(a.size, b.size)
    return np.sort(np.concatenate([rng.choice(a, n, replace=False), rng.choice(b, n, replace=False)]))


def thumbnails(crops: npt.NDArray[np.uint8]) -> F64:
    """16x16 RGB thumbnails, flattened, in [0, 1]."""
    return np.stack([cv2.resize(c, (16, 16), interpolation=cv2.INTER_AREA) for c in crops]).reshape(
        len(crops), -1).astype(np.float64) / 255.0


def logistic_fit(X: F64, y: F64, lam: float, steps: int = 400, lr: float = 0.5) -> tuple[F64, float]:
    """L2-regularised logistic regression by full-batch gradient descent with momentum."""
    w = np.zeros(X.shape[1], X.dtype)
    b = 0.0
    vw, vb = np.zeros_like(w), 0.0
    for _ in range(steps):
        p = 1.0 / (1.0 + np.exp(-np.clip(X @ w + b, -30, 30)))
        gw = X.T @ (p - y) / len(y) + lam * w
        gb = float(np.mean(p - y))
        vw = 0.9 * vw + gw
        vb = 0.9 * vb + gb
        w -= lr * vw
        b -= lr * vb
    return w, b


def trivial_accuracy(train: tuple[F64, F64], test: tuple[F64, F64]) -> dict[float, float]:
    """Test accuracy per regularisation strength."""
    Xtr, ytr = train
    Xte, yte = test
    mu, sd = Xtr.mean(axis=0), Xtr.std(axis=0) + 1e-6
    Xtr, Xte = ((Xtr - mu) / sd).astype(np.float32), ((Xte - mu) / sd).astype(np.float32)
    out = {}
    for lam in (1e-4, 1e-3, 1e-2, 1e-1, 1.0):
        w, b = logistic_fit(Xtr, ytr, lam)
        out[lam] = float((((Xte @ w + b) > 0) == (yte > 0.5)).mean())
    return out


def cnn_accuracy(train: tuple[npt.NDArray[np.uint8], F64], test: tuple[npt.NDArray[np.uint8], F64],
                 epochs: int = 20, seed: int = 0) -> tuple[float, float]:
    """A small CNN (torch, CPU) on 64x64 grey crops, each standardised, with horizontal flips.

    Returns:
        ``(test accuracy, test AUROC)`` after ``epochs``.
    """
    import torch
    from torch import nn

    torch.manual_seed(seed)

    def prep(c: npt.NDArray[np.uint8]) -> torch.Tensor:
        x = np.stack([cv2.resize(i, (64, 64), interpolation=cv2.INTER_AREA) for i in c]).astype(np.float32)
        x = x.mean(axis=3, keepdims=True)
        x = (x - x.mean(axis=(1, 2, 3), keepdims=True)) / (x.std(axis=(1, 2, 3), keepdims=True) + 1e-3)
        return torch.from_numpy(x).permute(0, 3, 1, 2).contiguous()

    xtr, ytr = prep(train[0]), torch.from_numpy(train[1].astype(np.float32))
    xte, yte = prep(test[0]), torch.from_numpy(test[1].astype(np.float32))
    model = nn.Sequential(
        nn.Conv2d(1, 16, 3, padding=1), nn.BatchNorm2d(16), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(16, 32, 3, padding=1), nn.BatchNorm2d(32), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(32, 64, 3, padding=1), nn.BatchNorm2d(64), nn.ReLU(), nn.MaxPool2d(2),
        nn.Conv2d(64, 64, 3, padding=1), nn.BatchNorm2d(64), nn.ReLU(), nn.AdaptiveAvgPool2d(1),
        nn.Flatten(), nn.Dropout(0.3), nn.Linear(64, 1),
    )
    opt = torch.optim.Adam(model.parameters(), lr=2e-3, weight_decay=1e-4)
    loss_fn = nn.BCEWithLogitsLoss()
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        model.train()
        perm = torch.randperm(len(xtr), generator=gen)
        for s in range(0, len(xtr), 64):
            bi = perm[s:s + 64]
            xb = xtr[bi].clone()
            flip = torch.rand(len(bi), generator=gen) < 0.5
            xb[flip] = xb[flip].flip(-1)
            opt.zero_grad()
            loss = loss_fn(model(xb).squeeze(1), ytr[bi])
            loss.backward()
            opt.step()
    model.eval()
    with torch.no_grad():
        logit = model(xte).squeeze(1)
    acc = float(((logit > 0) == (yte > 0.5)).float().mean())
    rank = torch.argsort(torch.argsort(logit)).double() + 1
    pos = yte > 0.5
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    auroc = float((rank[pos].sum() - n_pos * (n_pos + 1) / 2) / max(n_pos * n_neg, 1))
    return acc, auroc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buildings", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cnn", action="store_true", help="also train a small CNN for contrast")
    ap.add_argument("--cache", type=Path, default=None, help="npz file to keep the rendered crops in (reused)")
    args = ap.parse_args()
    config = SimConfig(buildings=args.buildings, minutes=args.minutes, seed=args.seed)
    t0 = time.perf_counter()
    if args.cache is not None and args.cache.exists():
        with np.load(args.cache) as z:
            data = {n: (z[f"{n}/crops"], z[f"{n}/trav"], z[f"{n}/pos"]) for n in building_names(args.buildings)}
    else:
        data = sample_crops(config)
        if args.cache is not None:
            np.savez(args.cache, **{f"{n}/{k}": v for n, d in data.items() for k, v in zip(("crops", "trav", "pos"), d,
                                                                                           strict=True)})
    print(f"front crops at 3 fps: {sum(len(v[1]) for v in data.values())} ({time.perf_counter() - t0:.0f} s)",
          flush=True)
    rng = np.random.default_rng(0)
    names = list(data)
    for name in names:
        _, trav, pos = data[name]
        print(f"  {name}: {trav.size} samples, GO {int(trav.sum())}, NO GO {int((~trav).sum())}, "
              f"auto-positive {int(pos.sum())} (of which true GO {int((pos & trav).sum())})")
    for task in ("all frames: GO vs NO GO", "demo sets: auto-positive GO vs NO GO"):
        accs, cnn_accs = [], []
        for test_name in names:
            sets = {}
            for name in names:
                crops, trav, pos = data[name]
                keep = np.ones(trav.size, bool) if task.startswith("all") else (pos | ~trav)
                sel = np.flatnonzero(keep)[balanced(trav[keep], rng)]
                sets[name] = (crops[sel], trav[sel].astype(np.float64))
            train_names = [n for n in names if n != test_name]
            Xtr = np.concatenate([thumbnails(sets[n][0]) for n in train_names])
            ytr = np.concatenate([sets[n][1] for n in train_names])
            Xte, yte = thumbnails(sets[test_name][0]), sets[test_name][1]
            per_lam = trivial_accuracy((Xtr, ytr), (Xte, yte))
            best = max(per_lam.values())
            accs.append(best)
            line = (f"  test {test_name}: logistic regression on 16x16 = {best:.1%} "
                    f"(best over L2 grid; n_test={len(yte)})")
            if args.cnn and test_name == names[-1] and task.startswith("all"):
                ctr = np.concatenate([sets[n][0] for n in train_names])
                acc, auroc = cnn_accuracy((ctr, ytr), (sets[test_name][0], yte))
                cnn_accs.append(acc)
                line += f"; small CNN on 64x64 grey = {acc:.1%} (AUROC {auroc:.3f})"
            print(line, flush=True)
        summary = f"{task}: trivial baseline mean {np.mean(accs):.1%}, max {np.max(accs):.1%}, " \
                  f"demo test building ({names[-1]}) {accs[-1]:.1%} (target: at most about 75%)"
        if cnn_accs:
            summary += f"; small CNN on the demo test building {cnn_accs[-1]:.1%}"
        print(summary)


if __name__ == "__main__":
    main()
