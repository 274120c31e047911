"""The live runner's model: an exported file (``.onnx`` / ``.pt2``) or a run folder, with its input contract.

Both give :class:`LiveModel`: ``predict`` (uint8 N x 3 x S x S RGB -> probabilities of GO), the contract, the
threshold, and ``offer_positive`` for online calibration (a run folder's calibrated variant only; an exported
calibrated variant holds fixed statistics, which the manifest names). Two or more run folders give their seed
ensemble (``ens-<variant>``, the mean logit of each run's model: ``training.inference.load_ensemble``), for runs
whose input contracts agree.

:func:`resolve_source_crop` checks a source against the contract on its first camera frame: the crop the model's
profile gives for that frame size must be one the model was trained on (by its full key, not only its name).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from costmap.errors import CostmapError
from pipeline.errors import IngestError
from pipeline.ingest.crop import THETA_SIZES, CropSpec, resolve_crop
from schemas.model_contract import ContractError, InputContract


@dataclass
class LiveModel:
    """A model for the live runner (build with :func:`load_live_model`)."""

    name: str
    contract: InputContract
    threshold: float
    calibration_mode: str = "none"
    _exported: Any = None  # training.exported.ExportedModel
    _online: Any = None  # training.online.OnlineCalibration
    _ensemble: Any = None  # training.classifier.GoNoGoClassifier (a seed ensemble of run folders)
    notes: list[str] = field(default_factory=list)

    def predict(self, images_u8: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
        """Probability of GO of uint8 N x 3 x S x S RGB images."""
        if self._exported is not None:
            return np.asarray(self._exported.predict(images_u8), np.float64)
        import torch

        clf = self._ensemble if self._ensemble is not None else self._online.classifier
        return np.asarray(clf.prob_from_tensor(torch.from_numpy(images_u8)).double().numpy(), np.float64)

    @property
    def calibrated(self) -> bool:
        return bool(self._online is not None and self._online.calibrated)

    @property
    def calibrates_online(self) -> bool:
        return bool(self._online is not None and self._online.needed)

    def offer_positive(self, image: npt.NDArray[np.uint8], frame_id: str) -> bool:
        """An auto-positive frame for online calibration; True when it completed the calibration."""
        return bool(self._online is not None and self._online.add(image, frame_id))

    def describe_calibration(self) -> str:
        if self._online is not None:
            return str(self._online.describe())
        if self.calibration_mode == "none":
            return "none"
        return f"{self.calibration_mode}: fixed statistics inside the exported graph (no online calibration)"


def load_live_model(model: Path, variant: str = "fc-RDF", *, dataset: Path | None = None, threads: int = 0,
                    calibration_frames: int = 30, building: str = "live",
                    ensemble: Sequence[Path] = ()) -> LiveModel:
    """Load ``model``: an exported ``.onnx`` / ``.pt2`` file, or a training run folder (then ``variant``); with
    ``ensemble`` (more run folders), the seed ensemble of ``model`` and those runs.

    Raises:
        CostmapError: an ensemble given a file, not run folders.
        ContractError: an exported file without a manifest, a run whose dataset (its contract) is gone, or
            ensembled runs whose input contracts differ.
        GoNoGoError: the run or variant is missing or broken.
    """
    model = Path(model)
    if ensemble:
        return _load_live_ensemble((model, *(Path(p) for p in ensemble)), variant, dataset, threads)
    if model.is_dir():
        from training.contract import run_contract
        from training.online import OnlineCalibration

        if threads:
            import torch

            torch.set_num_threads(threads)
        online = OnlineCalibration(model, variant, frames=calibration_frames, building=building)
        clf = online.classifier
        contract = run_contract(model, clf.image_size, dataset)
        mode = str(online.ckpt.extra.get("calibration", "none"))
        return LiveModel(f"{model.name}/{variant}", contract, float(clf.threshold), mode, _online=online)
    from training.exported import open_exported

    exported = open_exported(model, threads=threads)
    m = exported.manifest
    live = LiveModel(f"{model.name} ({m.variant})", m.contract, float(m.threshold),
                     str(m.calibration.get("mode", "none")), _exported=exported)
    if live.calibration_mode != "none":
        live.notes.append(f"{model.name} is a calibrated variant exported with {m.calibration.get('statistics')}; "
                          "to calibrate online on this building, run live with the run folder")
    return live


def _load_live_ensemble(runs: Sequence[Path], variant: str, dataset: Path | None, threads: int) -> LiveModel:
    for run in runs:
        if not run.is_dir():
            raise CostmapError(run, "a seed ensemble is made of training run folders, not exported files",
                               "pass each seed's RUN_DIR with --model (or one exported model alone)")
    import torch

    from training.contract import ensemble_contract
    from training.inference import load_ensemble

    if threads:
        torch.set_num_threads(threads)
    clf = load_ensemble(list(runs), variant, device="cpu")
    contract = ensemble_contract(runs, clf.image_size, dataset)
    return LiveModel(f"{runs[0].name}+{len(runs) - 1}/{clf.variant}", contract, float(clf.threshold),
                     _ensemble=clf)


def resolve_source_crop(contract: InputContract, frame: npt.NDArray[np.uint8], where: object) -> CropSpec:
    """The crop of a source's frames, checked against the model's contract.

    Each crop of the contract is resolved for the frame's size with the current code; the first whose key is one
    the model was trained on (or, for a crop known only by name, whose profile, lens and size agree) is used.

    Raises:
        ContractError: no crop of the contract fits the frame, or the geometry under the profile's name changed.
    """
    h, w = int(frame.shape[0]), int(frame.shape[1])
    problems: list[str] = []
    for c in contract.crops:
        try:
            spec = resolve_crop(c.profile, w, h, lens=c.lens, out_size=c.out_size, lens_center=c.lens_center,
                                lens_radius=c.lens_radius, rotate=c.rotate, first_frame=frame)
        except IngestError as err:
            problems.append(f"{c.describe()}: {err.problem}")
            continue
        if c.key is None or spec.key == c.key:
            return spec
        problems.append(f"{c.describe()}: this {w}x{h} frame gives crop key {spec.key}" +
                        (" (the profile's geometry changed since the model was trained: re-ingest and train "
                         "again)" if THETA_SIZES.get(c.profile) == (w, h) else ""))
    raise ContractError(where, f"its {w}x{h} camera frames do not match the model's input contract: "
                        + "; ".join(problems),
                        "run a model trained on this camera (ingest its logs, train, export), or drive with the "
                        "camera the model was trained on")
