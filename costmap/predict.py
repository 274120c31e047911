"""Run a GO / NO GO classifier over a recording's frames, streaming: images are loaded and scored in chunks.

Memory stays at one chunk of 128x128 images (``chunk_size`` x 48 KiB) whatever the length of the log. The
classifier is anything with ``predict_go(images uint8 [N, H, W, 3] RGB, batch_size) -> [N] probability of GO``;
:func:`load_model` loads a trained variant of a training run (``training.inference.load_classifier``), or of
several runs as a seed ensemble (``training.inference.load_ensemble``: the mean logit of each run's model), imported
only when needed so the rest of the costmap package works without torch.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt

from costmap.build import Trajectory
from costmap.errors import CostmapError
from pipeline.dataset.images import load_frame_image
from schemas.layout import DatasetLayout


class GoClassifier(Protocol):
    """What the costmap needs from a model."""

    def predict_go(self, images: npt.NDArray[np.uint8], batch_size: int = 64) -> npt.NDArray[np.float64]: ...


def model_runs(model_run: Path | Sequence[Path]) -> tuple[Path, ...]:
    """The run folders of ``--model``: one run, or two or more for a seed ensemble."""
    return (Path(model_run),) if isinstance(model_run, (str, Path)) else tuple(Path(p) for p in model_run)


def load_model(model_run: Path | Sequence[Path], variant: str = "fc-RDF", device: str | None = None,
               building: str | None = None) -> GoClassifier:
    """Load a trained variant of a training run, served for ``building`` (the building the recording was made in:
    a variant trained with a per-building calibration then uses that building's statistics; others ignore it).
    Two or more runs give their seed ensemble (``ens-<variant>``, an uncalibrated fc-* variant only).

    Raises:
        CostmapError: a run folder is missing, or the training package is not installed.
        GoNoGoError: the run or variant is missing or broken (the training package's own error).
    """
    runs = model_runs(model_run)
    if not runs:
        raise CostmapError("model", "no model given", "pass --model RUN_DIR")
    for run in runs:
        if not run.is_dir():
            raise CostmapError(run, "training run folder not found", "pass the --out folder of `gonogo-train all`")
    try:
        inference: Any = importlib.import_module("training.inference")
    except ImportError as err:
        raise CostmapError("training.inference", f"cannot import the model loader ({err})",
                           "install gonogo-data with its training dependencies (torch)") from err
    if len(runs) > 1:
        return cast(GoClassifier, inference.load_ensemble(list(runs), variant=variant, device=device))
    return cast(GoClassifier, inference.load_classifier(runs[0], variant=variant, device=device,
                                                        building=building))


def predict_trajectory(layout: DatasetLayout, trajectory: Trajectory, classifier: GoClassifier,
                       chunk_size: int = 256, batch_size: int = 64,
                       on_chunk: Callable[[int], None] | None = None) -> npt.NDArray[np.float64]:
    """Probability of GO for every frame of ``trajectory``, loading its images ``chunk_size`` at a time.

    Args:
        layout: the dataset the frames belong to.
        trajectory: frames with ``image_path`` (from :meth:`Trajectory.from_frames`).
        classifier: the model.
        chunk_size: frames loaded into memory at once.
        batch_size: frames per forward pass.
        on_chunk: called with the number of frames scored after each chunk (progress).

    Raises:
        CostmapError: the trajectory has no image paths, or the model returned bad scores.
        GoNoGoError: an image is missing or unreadable (the pipeline's DatasetError).
    """
    if len(trajectory) and len(trajectory.image_path) != len(trajectory):
        raise CostmapError("trajectory", "frames have no image paths", "build it with Trajectory.from_frames")
    if chunk_size < 1 or batch_size < 1:
        raise CostmapError("chunk/batch size", "must be >= 1", "fix --chunk-size / --batch-size")
    out = np.empty(len(trajectory), np.float64)
    for start in range(0, len(trajectory), chunk_size):
        paths = trajectory.image_path[start:start + chunk_size]
        images = np.stack([load_frame_image(layout, p) for p in paths])
        scores = np.asarray(classifier.predict_go(images, batch_size=batch_size), np.float64).reshape(-1)
        if scores.shape[0] != len(paths) or not np.all((scores >= 0) & (scores <= 1)):
            raise CostmapError("model", f"returned {scores.shape[0]} scores for {len(paths)} images, or values "
                               "outside [0, 1]", "check the variant: it must output a probability of GO")
        out[start:start + len(paths)] = scores
        if on_chunk is not None:
            on_chunk(len(paths))
    return out
