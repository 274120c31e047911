"""Figures of a run, as PNG under ``RUN_DIR/figures/`` (the paper's Fig. 7-9 and training curves).

* ``training_curves``: GAN losses, Gen^-1 loss, FC hold-out losses.
* ``reconstruction_go`` / ``reconstruction_no_go``: rows of X over X' = Gen(Gen^-1(X)) for test GO and NO GO
  frames (Fig. 7-8), with each pair's residual R_s.
* ``saliency_go``: mean gradient saliency |d logit / d X| (max over colour) of fc-RDF over test GO frames (Fig. 9a).
* ``fc_weights_R``: the FC layer's weight image for R (Fig. 9b; mean over colour, diverging colours).
* ``anomaly_score``: histograms of A on test GO vs NO GO with a_th and the paper's 0.17.
* ``gan_samples``: Gen(z) for random z.

:func:`draw_run_figures` draws them all for an evaluated run; the other functions draw one each.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
import torch
from matplotlib.figure import Figure
from torch import Tensor

from schemas.io import temp_path
from schemas.layout import RunLayout
from training.checkpoint import Backbone, build_module, load_checkpoint
from training.config import TrainConfig
from training.data import LabeledSet
from training.features import ExtractedFeatures, FeatureStandardiser, GONetClassifier, anomaly_score, reconstruct
from training.model import FCHead, feature_shapes, from_model_output, to_model_input
from training.runtime import Runtime


def save_png(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG atomically (a temporary file beside ``path``, then a rename) and close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    tmp.replace(path)
    return path


def _smooth(values: Sequence[float], n: int = 25) -> npt.NDArray[np.float64]:
    v = np.asarray(values, dtype=np.float64)
    if v.size < 2 * n:
        return v
    kernel = np.ones(n) / n
    return np.convolve(v, kernel, mode="valid")


def training_curves(path: Path, gan: Mapping[str, Sequence[float]], invgen: Mapping[str, Sequence[float]],
                    fc: Mapping[str, Mapping[str, Sequence[float]]]) -> Path:
    """Three panels: GAN losses per step, Gen^-1 losses per step, FC hold-out loss per epoch and variant."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for key in ("loss_d", "loss_g"):
        if gan.get(key):
            axes[0].plot(_smooth(gan[key]), label=key)
    axes[0].set(title="DCGAN (eq. 1)", xlabel="step", ylabel="loss")
    for key in ("loss", "residual", "feature_residual"):
        if invgen.get(key):
            axes[1].plot(_smooth(invgen[key]), label=key)
    axes[1].set(title="Gen$^{-1}$ (eq. 2)", xlabel="step", ylabel="loss")
    for name, hist in fc.items():
        if hist.get("val_loss"):
            axes[2].plot(hist["val_loss"], label=name)
    axes[2].set(title="FC layer: hold-out loss", xlabel="epoch", ylabel="BCE")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return save_png(fig, path)


def _to_hwc(images: Tensor) -> npt.NDArray[np.uint8]:
    """N x 3 x H x W uint8 -> N x H x W x 3."""
    return images.permute(0, 2, 3, 1).contiguous().numpy()


def reconstruction_grid(path: Path, x_u8: Tensor, x_rec: Tensor, residuals: Sequence[float], title: str) -> Path:
    """Top row X, bottom row X' (Fig. 7-8), each column titled with R_s."""
    n = int(x_u8.shape[0])
    fig, axes = plt.subplots(2, max(n, 1), figsize=(1.6 * max(n, 1), 3.6), squeeze=False)
    top, bottom = _to_hwc(x_u8), _to_hwc(from_model_output(x_rec))
    for i in range(max(n, 1)):
        for r in range(2):
            axes[r][i].axis("off")
        if i >= n:
            continue
        axes[0][i].imshow(top[i])
        axes[1][i].imshow(bottom[i])
        axes[0][i].set_title(f"R_s {residuals[i]:.3f}", fontsize=7)
    axes[0][0].text(-0.1, 0.5, "X", transform=axes[0][0].transAxes, ha="right", va="center")
    axes[1][0].text(-0.1, 0.5, "X'", transform=axes[1][0].transAxes, ha="right", va="center")
    fig.suptitle(title, fontsize=10)
    return save_png(fig, path)


def gradient_saliency(model: GONetClassifier, x_u8: Tensor, device: torch.device,
                      batch_size: int = 32) -> npt.NDArray[np.float64]:
    """Mean over images of max over colour of |d logit / d X| (H x W), computed in float32."""
    model.eval()
    total: Tensor | None = None
    count = 0
    for start in range(0, int(x_u8.shape[0]), batch_size):
        x = to_model_input(x_u8[start:start + batch_size]).to(device).requires_grad_(True)
        logit = model(x)
        (grad,) = torch.autograd.grad(logit.sum(), x)
        sal = grad.abs().amax(dim=1).sum(0).detach().cpu()
        total = sal if total is None else total + sal
        count += int(x.shape[0])
    if total is None:
        return np.zeros((1, 1))
    return (total / max(count, 1)).double().numpy()  # type: ignore[no-any-return]


def saliency_figure(path: Path, saliency: npt.NDArray[np.float64], mean_image: npt.NDArray[np.uint8]) -> Path:
    """Fig. 9a: the mean GO image next to the mean gradient saliency map."""
    fig, axes = plt.subplots(1, 2, figsize=(7, 3.6))
    axes[0].imshow(mean_image)
    axes[0].set_title("mean test GO image", fontsize=9)
    im = axes[1].imshow(saliency, cmap="inferno")
    axes[1].set_title("mean |d logit / dX| (GO, fc-RDF)", fontsize=9)
    fig.colorbar(im, ax=axes[1], fraction=0.046)
    for ax in axes:
        ax.axis("off")
    return save_png(fig, path)


def weight_image_figure(path: Path, weights: Tensor, title: str) -> Path:
    """Fig. 9b: the FC layer's weights for R (3 x H x W) as mean-over-colour image, diverging colours."""
    w = weights.float().mean(0).numpy()
    lim = float(np.abs(w).max()) or 1.0
    fig, ax = plt.subplots(figsize=(4, 4))
    im = ax.imshow(w, cmap="RdBu_r", vmin=-lim, vmax=lim)
    ax.set_title(title, fontsize=9)
    ax.axis("off")
    fig.colorbar(im, ax=ax, fraction=0.046)
    return save_png(fig, path)


def anomaly_histogram(path: Path, a_go: npt.NDArray[np.float64], a_no_go: npt.NDArray[np.float64],
                      thresholds: Mapping[str, float]) -> Path:
    """Histograms of A (eq. 5) on test GO vs NO GO frames, with the thresholds as vertical lines."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    both = np.concatenate([a_go, a_no_go]) if a_go.size + a_no_go.size else np.zeros(1)
    bins = np.linspace(float(both.min()), float(both.max()) + 1e-9, 40).tolist()
    ax.hist(a_go, bins=bins, alpha=0.6, label=f"GO (n={a_go.size})")
    ax.hist(a_no_go, bins=bins, alpha=0.6, label=f"NO GO (n={a_no_go.size})")
    for (name, th), style in zip(thresholds.items(), ("-", "--", ":"), strict=False):
        ax.axvline(th, color="k", linestyle=style, label=f"{name} = {th:.3f}")
    ax.set(xlabel="A = (1 - λ) R_s + λ D_s", ylabel="frames", title="Anomaly score on the test split")
    ax.legend(fontsize=8)
    return save_png(fig, path)


def sample_grid(path: Path, samples: Tensor, title: str = "Gen(z)") -> Path:
    """A grid of generated images (float in [-1, 1])."""
    imgs = _to_hwc(from_model_output(samples))
    n = imgs.shape[0]
    cols = min(8, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(1.5 * cols, 1.5 * rows), squeeze=False)
    for i, ax in enumerate(axes.flat):
        ax.axis("off")
        if i < n:
            ax.imshow(imgs[i])
    fig.suptitle(title, fontsize=10)
    return save_png(fig, path)


def draw_run_figures(run: RunLayout, cfg: TrainConfig, backbone: Backbone, test: LabeledSet,
                     feats: ExtractedFeatures, rt: Runtime, fc_histories: dict[str, dict[str, list[float]]],
                     rows: list[dict[str, Any]],
                     calibration: tuple[str, FeatureStandardiser] | None = None) -> list[Path]:
    """Write every figure of an evaluated run (see the module docstring).

    Args:
        run: the run directory.
        cfg: the run's resolved config.
        backbone: the run's GAN and Gen^-1.
        test: the test split's labeled set.
        feats: the backbone's features of ``test``.
        rt: where to compute.
        fc_histories: the FC layers' training curves by variant.
        rows: the evaluation's metrics rows (for the thresholds drawn).
        calibration: a calibrated fc-RDF's test building and its standardiser: the saliency is then that of the
            calibrated pipeline, on that building's GO frames.

    Returns:
        The paths written.
    """
    out: list[Path] = []
    out.append(training_curves(run.figure("training_curves"), backbone.gan.history, backbone.invgen.history,
                               fc_histories))
    go = test.go.numpy()
    n = cfg.eval.n_grid
    for label, mask in (("go", go), ("no_go", ~go)):
        idx = np.flatnonzero(mask)[:n]
        if idx.size:
            sel = test.images[torch.as_tensor(idx)]
            rec = reconstruct(backbone.module, sel, rt)
            out.append(reconstruction_grid(run.figure(f"reconstruction_{label}"), sel, rec, feats.r_s[idx].tolist(),
                                           f"test {'GO' if label == 'go' else 'NO GO'}: X (top) and X' (bottom)"))
    a = anomaly_score(feats.r_s, feats.d_s, cfg.features.lam)
    ths = {r["variant"]: float(r["threshold"]) for r in rows if r["variant"] == "unsup-RD"}
    ths["paper 0.17"] = cfg.eval.paper_threshold
    out.append(anomaly_histogram(run.figure("anomaly_score"), a[go], a[~go], ths))
    with torch.no_grad():
        z = torch.randn(16, cfg.model.nz, generator=torch.Generator().manual_seed(cfg.seed)).to(rt.device)
        with rt.autocast():
            samples = backbone.module.generator(z).float().cpu()
    out.append(sample_grid(run.figure("gan_samples"), samples))
    rdf = run.checkpoint("fc-RDF")
    if rdf.exists():
        head = build_module(load_checkpoint(rdf, "fc"), "head")
        assert isinstance(head, FCHead)
        standardiser = calibration[1] if calibration is not None else None
        model = GONetClassifier(backbone.module, head, standardiser).to(rt.device).float()
        mask = go if calibration is None else go & (np.asarray(test.buildings, dtype=object) == calibration[0])
        go_imgs = test.images[torch.as_tensor(np.flatnonzero(mask)[:64])]
        if go_imgs.shape[0]:
            sal = gradient_saliency(model, go_imgs, rt.device)
            mean_img = go_imgs.float().mean(0).permute(1, 2, 0).round().to(torch.uint8).numpy()
            out.append(saliency_figure(run.figure("saliency_go"), sal, mean_img))
        shapes = feature_shapes(cfg.model)
        out.append(weight_image_figure(run.figure("fc_weights_R"), head.weight_image("R", shapes["R"]),
                                       "fc-RDF: weights of the linear map of R (Fig. 9b)"))
    return out
