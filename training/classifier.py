"""The classifier every variant is served as: uint8 RGB images in, probability of GO out.

GONet's variants (:mod:`training.inference`) and the baselines (:mod:`training.baselines`) each build a
:class:`GoNoGoClassifier` from their networks and a forward function; the evaluation, the speed measurement
(:func:`training.throughput.measure_classifier`) and the costmap use nothing else of them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from training.data import images_to_tensor
from training.model import to_model_input
from training.runtime import Runtime, module_bytes


class GoNoGoClassifier:
    """A trained GO / NO GO classifier: uint8 RGB images in, probability of GO out.

    Args:
        variant: the variant's name (e.g. ``fc-RDF``).
        forward: float input N x 3 x S x S in [-1, 1] (on the runtime's device) -> N probabilities of GO.
        modules: the networks ``forward`` runs, and only those (for the memory figures).
        image_size: the model's input side S.
        runtime: where it computes.
        threshold: the probability above which a frame is GO (0.5 for every variant here).
    """

    def __init__(self, variant: str, forward: Callable[[Tensor], Tensor], modules: list[nn.Module],
                 image_size: int, runtime: Runtime, threshold: float = 0.5) -> None:
        self.variant = variant
        self._forward = forward
        self.modules = modules
        self.image_size = image_size
        self.runtime = runtime
        self.threshold = threshold
        self.calibration = "none"  # a calibrated variant: the building statistics it standardises with

    @property
    def param_bytes(self) -> int:
        """Bytes of the parameters and buffers of the networks this variant runs."""
        return module_bytes(*self.modules)

    def model_forward(self, x: Tensor) -> Tensor:
        """The variant's forward function alone: model input (float N x 3 x S x S in [-1, 1], on the runtime's
        device) -> N probabilities of GO, no autocast or no-grad around it (for ``torch.export``)."""
        return self._forward(x)

    def prob_from_tensor(self, images_u8: Tensor) -> Tensor:
        """GO probabilities (float32, on the CPU) of uint8 N x 3 x S x S images."""
        with torch.inference_mode():
            x = self.runtime.batch(to_model_input(images_u8))
            with self.runtime.autocast():
                p = self._forward(x)
            return p.float().cpu()

    def predict_go(self, images: npt.NDArray[np.uint8], batch_size: int = 64) -> npt.NDArray[np.float64]:
        """Probability of GO for each image (N x H x W x 3 uint8 RGB), in batches of ``batch_size``."""
        imgs = np.asarray(images)
        if imgs.ndim == 3:
            imgs = imgs[None]
        out = np.empty(imgs.shape[0], np.float64)
        for start in range(0, imgs.shape[0], batch_size):
            t = images_to_tensor(imgs[start:start + batch_size], self.image_size)
            out[start:start + t.shape[0]] = self.prob_from_tensor(t).double().numpy()
        return out

    def compile(self) -> None:
        """``torch.compile`` the forward function (slow to start, faster after)."""
        self._forward = torch.compile(self._forward)  # type: ignore[assignment]
