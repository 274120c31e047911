"""A linear probe: logistic regression on fixed features, with early stopping on a hold-out of whole recordings.

The ResNet baselines train only this layer on their global-pool features, the trivial baseline on 16x16
thumbnails. Features are standardised with the mean and standard deviation of the fitting part (stored in
the probe, so it applies to raw features); the loss is the mean binary cross-entropy of GO plus an L2 penalty,
minimised full-batch with Adam; the epoch with the lowest validation loss is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from training.baselines.errors import BaselineError


@dataclass(frozen=True)
class ProbeConfig:
    """Training of the linear probe."""

    epochs: int = 1000  # full-batch Adam steps (upper bound; early stopping usually ends sooner)
    lr: float = 1e-2  # Adam learning rate
    weight_decay: float = 1e-3  # L2 penalty on the weights (not the bias), on standardised features
    patience: int = 100  # steps without a better validation loss before stopping


@dataclass(frozen=True)
class ProbeFit:
    """How the probe's training went."""

    steps: int
    best_step: int
    train_loss: float
    val_loss: float
    val_accuracy: float
    n_fit: int
    n_val: int


class LinearProbe(nn.Module):
    """``sigmoid(w · (x - mean) / std + b)`` is the probability of GO; ``forward`` gives the logit."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.linear = nn.Linear(dim, 1)
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, x: Tensor) -> Tensor:
        mean: Tensor = self.mean  # type: ignore[assignment]
        std: Tensor = self.std  # type: ignore[assignment]
        out: Tensor = self.linear((x.float().flatten(1) - mean) / std).squeeze(1)
        return out


def fit_probe(x_fit: Tensor, y_fit: Tensor, x_val: Tensor, y_val: Tensor, cfg: ProbeConfig, seed: int,
              ) -> tuple[LinearProbe, ProbeFit]:
    """Fit a :class:`LinearProbe` on (``x_fit``, ``y_fit``), early-stopped on (``x_val``, ``y_val``).

    Args:
        x_fit: features of the fitting rows (N x d, float).
        y_fit: their GO labels (N, bool).
        x_val: features of the held-out rows (:func:`training.holdout.holdout_split`).
        y_val: their labels.
        cfg: training settings.
        seed: seed of the optimiser.

    Raises:
        BaselineError: fewer than two fitting rows of a class.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # thousands of tiny steps: thread wake-ups would dominate (7x slower on 2 cores)
    try:
        return _fit(x_fit, y_fit, x_val, y_val, cfg, seed)
    finally:
        torch.set_num_threads(threads)


def _fit(x_fit: Tensor, y_fit: Tensor, x_val: Tensor, y_val: Tensor, cfg: ProbeConfig, seed: int,
         ) -> tuple[LinearProbe, ProbeFit]:
    xf, yb = x_fit.float().flatten(1), y_fit.bool()
    if int(yb.sum()) < 2 or int((~yb).sum()) < 2:
        raise BaselineError("labeled set", f"{int(yb.sum())} GO and {int((~yb).sum())} NO GO training images",
                            "label at least two frames of each class, then re-run `gonogo-data sets`")
    yf = yb.float()
    xv, yv = x_val.float().flatten(1), y_val.bool().float()
    probe = LinearProbe(xf.shape[1])
    probe.mean.copy_(xf.mean(0))  # type: ignore[operator]
    probe.std.copy_(xf.std(0, unbiased=False).clamp_min(1e-6))  # type: ignore[operator]
    torch.manual_seed(seed)
    opt = torch.optim.Adam(probe.parameters(), lr=cfg.lr)
    # balance the classes in the loss, as the labeled set may not be 50/50
    pos_weight = torch.tensor((yf.numel() - yf.sum()).item() / max(yf.sum().item(), 1.0))
    best_loss, best_step = math.inf, 0
    best_state = {k: t.clone() for k, t in probe.state_dict().items()}
    train_loss = math.inf
    step = 0
    for step in range(1, cfg.epochs + 1):
        opt.zero_grad(set_to_none=True)
        loss = F.binary_cross_entropy_with_logits(probe(xf), yf, pos_weight=pos_weight)
        total = loss + cfg.weight_decay * probe.linear.weight.pow(2).sum()
        total.backward()  # type: ignore[no-untyped-call]
        opt.step()
        train_loss = float(loss.detach())
        with torch.no_grad():
            v = float(F.binary_cross_entropy_with_logits(probe(xv), yv, pos_weight=pos_weight)) if len(yv) \
                else train_loss
        if v < best_loss - 1e-4:
            best_loss, best_step = v, step
            best_state = {k: t.clone() for k, t in probe.state_dict().items()}
        elif step - best_step >= cfg.patience:
            break
    probe.load_state_dict(best_state)
    with torch.no_grad():
        val_acc = float(((probe(xv) > 0).float() == yv).float().mean()) if len(yv) else math.nan
    return probe, ProbeFit(steps=step, best_step=best_step, train_loss=train_loss, val_loss=best_loss,
                           val_accuracy=val_acc, n_fit=len(yf), n_val=len(yv))
