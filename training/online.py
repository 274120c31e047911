"""Online per-building calibration for a robot in a building the run never saw (``gonogo-map live``).

A calibrated variant (:mod:`training.calibration`) standardises the features with a building's statistics, taken
from that building's auto-positives. A live runner sees auto-positives as it drives (Algorithm 1 on its own
odometry), so it can calibrate the building it is in: until ``frames`` of them (with their flipped twins) were
seen it scores with the train buildings' pooled statistics, as :func:`~training.inference.load_classifier` does
without a building; then it computes the building's statistics on them exactly as training does
(:func:`~training.calibration.stats_from_features`, the run's calibration mode) and rebuilds the classifier with
them (:func:`~training.inference.classifier_from_checkpoint`, split ``live``: an unsupervised variant takes the
building's own a_th). The statistics are computed once and then kept.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch

from schemas.layout import RunLayout
from training.calibration import MAX_FRAMES, MIN_FRAMES, CalibrationWarning, load_calibration, stats_from_features
from training.checkpoint import load_backbone, load_checkpoint
from training.classifier import GoNoGoClassifier
from training.data import images_to_tensor
from training.errors import CalibrationError
from training.features import extract_features
from training.inference import classifier_from_checkpoint, is_calibrated, load_classifier

SOURCE = "auto-positives seen live (Algorithm 1 on the robot's odometry), no label read"


class OnlineCalibration:
    """A run's variant that calibrates itself on the auto-positives it is given (see the module docstring).

    Args:
        run_dir: the training run.
        variant: a trained variant (uncalibrated ones simply never change).
        frames: auto-positive frames to collect before calibrating (at least MIN_FRAMES, at most MAX_FRAMES).
        building: the name the statistics are given (the source's).

    Raises:
        CalibrationError: ``frames`` out of range.
    """

    def __init__(self, run_dir: Path, variant: str, frames: int = 30, building: str = "live") -> None:
        if not MIN_FRAMES <= frames <= MAX_FRAMES:
            raise CalibrationError(frames, f"calibration frames must lie in {MIN_FRAMES}..{MAX_FRAMES}",
                                   "fix --calibration-frames")
        self.run = RunLayout(Path(run_dir))
        self.variant = variant
        self.frames = frames
        self.building = building
        self.ckpt = load_checkpoint(self.run.checkpoint(variant))
        self.needed = is_calibrated(self.ckpt)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationWarning)
            self.classifier: GoNoGoClassifier = load_classifier(self.run.root, variant, device="cpu",
                                                                precision="fp32")
        self.calibrated = False
        self._images: list[npt.NDArray[np.uint8]] = []
        self._ids: list[str] = []

    @property
    def collected(self) -> int:
        return len(self._ids)

    def add(self, image: npt.NDArray[np.uint8], frame_id: str) -> bool:
        """Offer one auto-positive frame (H x W x 3 uint8 RGB); returns True when this one completed the
        calibration (the classifier now uses the building's statistics)."""
        if not self.needed or self.calibrated:
            return False
        self._images.append(np.ascontiguousarray(image))
        self._ids.append(frame_id)
        if len(self._ids) < self.frames:
            return False
        self._calibrate()
        return True

    def _calibrate(self) -> None:
        ckpt, cfg = self.ckpt, self.ckpt.train_config
        backbone = load_backbone(self.run, cfg.features)
        cal = load_calibration(self.run, backbone)
        size = backbone.module.generator.cfg.image_size
        imgs = images_to_tensor(self._images, size)
        both = torch.cat([imgs, torch.flip(imgs, dims=[3])])  # flipped twins, as training's statistics include
        rt = self.classifier.runtime
        feats = extract_features(backbone.module, both, rt, batch_size=100)
        ids = [*self._ids, *(f"{f}:flip" for f in self._ids)]
        stats = stats_from_features(feats, building=self.building, split="live", source=SOURCE, frame_ids=ids,
                                    mode=cal.mode)
        self.classifier = classifier_from_checkpoint(self.variant, ckpt, backbone, rt, self.run.checkpoint(
            self.variant), stats)
        self.calibrated = True
        self._images = []

    def describe(self) -> str:
        """What the calibration is now."""
        if not self.needed:
            return "none (an uncalibrated variant)"
        if self.calibrated:
            return f"{self.ckpt.extra.get('calibration')} on {self.frames} auto-positive frames seen live"
        return (f"{self.ckpt.extra.get('calibration')}: the train buildings' pooled statistics until "
                f"{self.frames} auto-positive frames are seen ({self.collected} so far)")
