"""The FC layer's GO examples resampled so that one view statistic is distributed as in its NO GO examples.

The statistic is r, the mean luminance of a crop's upper half over its lower half. Walls are the largest kind of
NO GO view, and a wall ahead fills the upper half. On the 36-building world (docs/crossval.md), r of a building's
GO views and their fc-RDF logit correlate at -0.65 over the validation buildings: GO views that look like a
wall ahead (corridors, a distant wall) score lower. Where r is a shortcut, the FC layer can be kept from it
without a new label. ``fc.go_resample=view`` sorts the fit examples into ``bins`` quantile bins of r, then draws
the GO examples again, with replacement and as many as before, with weights ``p_NOGO(bin) / p_GO(bin)`` clipped to
``[1 / clip, clip]``. The NO GO examples and the early-stopping hold-out stay as they are. The draw is seeded.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import torch

BINS = 10
CLIP = 5.0


def upper_lower_ratio(images_u8: torch.Tensor) -> npt.NDArray[np.float64]:
    """r of each image (N x 3 x S x S): the mean of its upper half over the mean of its lower half, channels
    averaged."""
    grey = images_u8.float().mean(dim=1)
    half = grey.shape[1] // 2
    upper, lower = grey[:, :half].mean(dim=(1, 2)), grey[:, half:].mean(dim=(1, 2)).clamp_min(1e-6)
    return np.asarray((upper / lower).double().numpy(), np.float64)


def resample_go(r: npt.NDArray[np.float64], go: npt.NDArray[np.bool_], seed: int, bins: int = BINS,
                clip: float = CLIP) -> npt.NDArray[np.int64]:
    """Indices of the resampled fit set: every NO GO example once, then as many GO examples as there were, drawn
    with replacement so that their r follows the NO GO examples' bins (see the module's text).

    Raises:
        ValueError: ``r`` and ``go`` differ in length, or one class is missing.
    """
    r, go = np.asarray(r, np.float64), np.asarray(go, bool)
    if r.shape != go.shape:
        raise ValueError(f"{r.shape[0]} ratios for {go.shape[0]} labels")
    if go.all() or not go.any():
        raise ValueError("both classes are needed to resample GO to NO GO's views")
    edges = np.quantile(r, np.linspace(0.0, 1.0, bins + 1))[1:-1]
    b = np.searchsorted(edges, r)
    p_go = np.bincount(b[go], minlength=bins) / go.sum()
    p_no_go = np.bincount(b[~go], minlength=bins) / (~go).sum()
    w = np.clip(p_no_go[b] / np.maximum(p_go[b], 1e-12), 1.0 / clip, clip)
    go_idx = np.flatnonzero(go)
    pick = np.random.default_rng(seed).choice(go_idx, size=go_idx.size, replace=True,
                                              p=w[go_idx] / w[go_idx].sum())
    return np.concatenate([np.flatnonzero(~go), pick]).astype(np.int64)
