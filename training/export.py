"""Export a trained variant as one file a robot can run: ONNX or a ``torch.export`` program (``.pt2``).

The exported graph is the whole classifier: uint8 RGB ``images`` N x 3 x S x S in (N dynamic), the variant's
normalisation ``(x - 128) / 128`` and networks, ``p_go`` (N float32 probabilities of GO) out. It is traced from
the very :class:`~training.classifier.GoNoGoClassifier` the evaluation scores, loaded on the CPU in float32.
With it travels an :class:`~schemas.model_contract.ExportManifest` (the input contract, the threshold, the card's
metrics, the calibration), inside the file and as ``FILE.json`` beside it.

Every variant with a checkpoint exports (``fc-*``, ``unsup-*``, ``trivial``, ResNets whose weights are local) but
AnoGAN, whose score is a gradient search per image, not a feed-forward graph. A calibrated variant exports with
the statistics it would score with: those of ``building`` if given, else the train buildings' pooled ones (the
manifest says which; the live runner calibrates a new building online only from the run folder).

A seed ensemble (:func:`export_ensemble`: the runs of one config with other seeds, an uncalibrated fc-* variant)
exports as one graph too: every run's networks, ``p_go`` the sigmoid of the mean of their logits
(``training.inference.load_ensemble``), the manifest's variant ``ens-<variant>`` and its source every run.

After writing, the file is loaded under its own runtime and checked against the PyTorch classifier on real frames
(:func:`parity`): the largest difference of the probability must stay below :data:`PARITY_TOL`.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from pipeline.dataset.images import load_frame_image
from schemas.errors import GoNoGoError
from schemas.extras import require_extra
from schemas.io import atomic_write_bytes, atomic_write_text, read_parquet
from schemas.layout import DatasetLayout, RunLayout, export_manifest_path
from schemas.model_contract import (
    FORMATS,
    INPUT_NAME,
    METADATA_KEY,
    OUTPUT_NAME,
    PT2_EXTRA_FILE,
    ExportManifest,
    InputContract,
)
from schemas.tables import LABELED
from training.calibration import CalibrationWarning
from training.checkpoint import load_checkpoint
from training.classifier import GoNoGoClassifier
from training.config import FeatureConfig
from training.contract import ensemble_contract, run_contract
from training.data import images_to_tensor
from training.errors import CheckpointError
from training.exported import ExportedModel, open_exported
from training.inference import load_classifier, load_ensemble, variant_calibration
from training.model import to_model_input
from training.own_maps import base_variant, is_own
from training.run import code_version, read_run_info

PARITY_TOL = 1e-4  # largest |p_exported - p_pytorch| accepted
PARITY_FRAMES = 64  # real frames the export is checked on


class ModelExportError(GoNoGoError):
    """A variant cannot be exported, or its exported file disagrees with the PyTorch classifier."""


class ExportableClassifier(nn.Module):
    """A classifier as one module: uint8 ``images`` N x 3 x S x S -> N probabilities of GO (float32)."""

    def __init__(self, clf: GoNoGoClassifier) -> None:
        super().__init__()
        self.networks = nn.ModuleList(clf.modules)  # registered, so export sees their weights as parameters
        self._clf = clf

    def forward(self, images: Tensor) -> Tensor:
        return self._clf.model_forward(to_model_input(images)).float().reshape(-1)


@dataclass(frozen=True)
class Parity:
    """The exported file against the PyTorch classifier on the same frames."""

    frames: int
    source: str  # where the frames came from
    max_abs_diff: float
    decision_mismatches: int  # frames decided differently, farther than PARITY_TOL from the threshold
    near_threshold: int  # frames within PARITY_TOL of the threshold (a different decision is allowed there)


@dataclass(frozen=True)
class ExportResult:
    path: Path
    manifest_path: Path
    manifest: ExportManifest
    parity: Parity
    bytes: int
    seconds: float


def check_frames(run_dir: Path, image_size: int, dataset: Path | None = None,
                 n: int = PARITY_FRAMES) -> tuple[npt.NDArray[np.uint8], str]:
    """Up to ``n`` real frames (uint8 N x 3 x S x S) of the run's test split, else of its train split.

    Raises:
        ModelExportError: the dataset holds no labeled set to take frames from.
    """
    info = read_run_info(RunLayout(Path(run_dir)))
    layout = DatasetLayout(Path(dataset) if dataset is not None else Path(str(info["data"]["path"])))
    for split in ("test", "train"):
        path = layout.labeled(split)
        if path.exists():
            table = read_parquet(LABELED, path)
            paths = [str(p) for p in table.column("image_path").to_pylist()[:n]]
            if paths:
                images = [load_frame_image(layout, p) for p in paths]
                return images_to_tensor(images, image_size).numpy(), f"{len(paths)} frames of the {split} split"
    raise ModelExportError(layout.root, "no labeled set to check the export on",
                           "pass --dataset DIR (the run's dataset)")


def parity(model: ExportedModel, clf: GoNoGoClassifier, images_u8: npt.NDArray[np.uint8], source: str) -> Parity:
    """Score the same frames with the exported model (its runtime) and the PyTorch classifier (float32)."""
    p_exp = model.predict(images_u8).astype(np.float64)
    p_ref = clf.prob_from_tensor(torch.from_numpy(np.ascontiguousarray(images_u8))).double().numpy().reshape(-1)
    th = clf.threshold
    near = np.abs(p_ref - th) <= PARITY_TOL
    differ = (p_exp >= th) != (p_ref >= th)
    return Parity(frames=len(p_ref), source=source, max_abs_diff=float(np.max(np.abs(p_exp - p_ref), initial=0.0)),
                  decision_mismatches=int((differ & ~near).sum()), near_threshold=int(near.sum()))


def _quiet() -> contextlib.ExitStack:
    """Silence the exporters' progress prints and their warnings about absent optional packages."""
    stack = contextlib.ExitStack()
    stack.enter_context(contextlib.redirect_stdout(io.StringIO()))
    stack.enter_context(warnings.catch_warnings())
    warnings.simplefilter("ignore")
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    stack.callback(logger.setLevel, level)
    return stack


def export_bytes(clf: GoNoGoClassifier, fmt: str, manifest: ExportManifest) -> bytes:
    """The exported file's content: ``onnx`` (the dynamo exporter, manifest in ``metadata_props``) or ``pt2``
    (``torch.export.save``, manifest as an extra file).

    Raises:
        ModelExportError: an unknown format, or the exporter failed.
        MissingExtraError: ``onnx`` without the deploy extra.
    """
    if fmt not in FORMATS:
        raise ModelExportError(fmt, "unknown export format", f"use one of {', '.join(FORMATS)}")
    if fmt == "onnx":  # torch's dynamo exporter imports onnx and onnxscript: say which extra, not its traceback
        require_extra("deploy", "--format onnx")
    module = ExportableClassifier(clf).eval()
    s = clf.image_size
    example = (torch.randint(0, 256, (2, 3, s, s), dtype=torch.uint8),)
    batch = torch.export.Dim("batch", min=1, max=65536)
    shapes = {INPUT_NAME: {0: batch}}
    text = manifest.to_json()
    try:
        with _quiet(), torch.no_grad():
            if fmt == "pt2":
                program = torch.export.export(module, example, dynamic_shapes=shapes)
                buf = io.BytesIO()
                torch.export.save(program, buf, extra_files={PT2_EXTRA_FILE: text})
                return buf.getvalue()
            onnx_program = torch.onnx.export(module, example, dynamo=True, dynamic_shapes=shapes,
                                             input_names=[INPUT_NAME], output_names=[OUTPUT_NAME], verbose=False)
    except Exception as err:  # the exporters raise many types; the edge of this module turns them into one
        raise ModelExportError(clf.variant, f"the {fmt} exporter failed ({type(err).__name__}: {err})",
                          "report it with `--debug`; the other format may work") from err
    assert onnx_program is not None
    proto = onnx_program.model_proto
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, text
    return bytes(proto.SerializeToString())


def _scalar_metrics(run: RunLayout, variant: str) -> dict[str, Any]:
    path = run.metrics(variant)
    if not path.exists():
        return {}
    data = json.loads(path.read_text())
    return {k: v for k, v in data.items() if isinstance(v, int | float | str | bool) and k != "timing_method"}


def refuse_search(variant: str, features: FeatureConfig, subset: str) -> None:
    """Refuse a variant whose X' comes from a search of z (``features.refine_steps`` > 0 in the config its model
    was trained with, training.refine): R and D then need that many gradient steps a frame, which no feed-forward
    graph holds (F alone needs no X').

    Raises:
        ModelExportError: the model searches z and ``subset`` holds R or D.
    """
    steps = features.refine_steps
    if steps > 0 and ("R" in subset or "D" in subset):
        raise ModelExportError(variant, f"its X' comes from a search of z ({steps} Adam steps a frame, "
                               "features.refine_steps), not a feed-forward graph",
                               "score it from its run folder (`gonogo-map costmap` or `live` with --model RUN_DIR), "
                               "or export a run trained with features.refine_steps=0")


def export_variant(run_dir: Path, variant: str, fmt: str, out: Path, *, dataset: Path | None = None,
                   building: str | None = None) -> ExportResult:
    """Export ``variant`` of a run to ``out`` (``.onnx`` or ``.pt2``), write ``out.json`` beside it, and check it.

    Args:
        run_dir: the training run.
        variant: e.g. ``fc-RDF``.
        fmt: ``onnx`` or ``pt2``.
        out: the file to write.
        dataset: the run's dataset, if it moved (the contract and the check frames come from it).
        building: a calibrated variant: bake this building's statistics (default: the train buildings' pooled).

    Raises:
        ModelExportError: AnoGAN, R or D of a run that searches z (:func:`refuse_search`), an exporter failure, or
            the exported file disagrees with PyTorch.
        MissingExtraError: ``onnx`` without the deploy extra.
        CheckpointError: the variant was not trained.
        ContractError: the dataset is gone.
    """
    if fmt == "onnx":  # before any work: a missing extra is the first thing to say
        require_extra("deploy", "--format onnx")
    t0 = time.perf_counter()
    run = RunLayout(Path(run_dir))
    if is_own(variant):
        raise ModelExportError(variant, "an own-view twin reads each pixel against the GO views of the building it "
                               "scores, which an exported file does not hold",
                               f"export its model `{base_variant(variant)}` (the same backbone, scored as eq. 5)")
    path = run.checkpoint(variant)
    if not path.exists():
        trained = sorted(d.name for d in run.root.iterdir() if d.name not in ("gan", "invgen")
                         and (d / "checkpoint.pt").is_file()) if run.root.is_dir() else []
        raise CheckpointError(path, f"variant {variant!r} not trained in this run",
                              f"pick one of its trained variants: {', '.join(trained)}" if trained else
                              "train the run first (gonogo-train all)")
    ckpt = load_checkpoint(path)
    if ckpt.kind == "anogan":
        raise ModelExportError(variant, "AnoGAN scores each image by a gradient search, not a feed-forward graph",
                          "export an fc-*, unsup-*, trivial or ResNet variant")
    if ckpt.kind in ("fc", "unsup"):
        refuse_search(variant, ckpt.train_config.features, str(ckpt.extra.get("subset", "")))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        clf = load_classifier(run.root, variant, device="cpu", precision="fp32", building=building)
    mode = variant_calibration(ckpt)
    calibration: dict[str, Any] = {"mode": mode}
    if mode != "none":
        calibration.update(statistics=clf.calibration if building else
                           "the train buildings' pooled statistics, inside the graph", building=building)
    contract: InputContract = run_contract(run.root, clf.image_size, dataset)
    manifest = _manifest(clf, variant, fmt, contract, _scalar_metrics(run, variant), calibration,
                         {"run": str(run.root.resolve()), "checkpoint_token": ckpt.token, "kind": ckpt.kind})
    return _write_checked(clf, fmt, manifest, Path(out), run.root, dataset, t0)


def export_ensemble(run_dirs: Sequence[Path], variant: str, fmt: str, out: Path, *,
                    dataset: Path | None = None) -> ExportResult:
    """Export the seed ensemble of ``variant`` over ``run_dirs`` (two or more runs of one config with other seeds)
    to ``out`` as one graph, write ``out.json`` beside it, and check it against the PyTorch ensemble.

    Raises:
        CheckpointError: fewer than two runs, a run without the variant, an unsupervised or calibrated variant, or
            runs of different input sizes (:func:`training.inference.load_ensemble`).
        ContractError: a run's dataset is gone, or the runs' input contracts differ.
        ModelExportError: R or D of a run that searches z (:func:`refuse_search`), an exporter failure, or the
            exported file disagrees with PyTorch.
        MissingExtraError: ``onnx`` without the deploy extra.
    """
    if fmt == "onnx":
        require_extra("deploy", "--format onnx")
    t0 = time.perf_counter()
    runs = [RunLayout(Path(d)) for d in run_dirs]
    clf = load_ensemble([r.root for r in runs], variant, device="cpu", precision="fp32")
    ckpts = [load_checkpoint(r.checkpoint(variant)) for r in runs]
    for ckpt in ckpts:
        refuse_search(variant, ckpt.train_config.features, str(ckpt.extra.get("subset", "")))
    contract = ensemble_contract([r.root for r in runs], clf.image_size, dataset)
    tokens = [c.token for c in ckpts]
    manifest = _manifest(clf, clf.variant, fmt, contract, {"seeds": len(runs)}, {"mode": "none"},
                         {"runs": [str(r.root.resolve()) for r in runs], "checkpoint_tokens": tokens,
                          "kind": "fc", "ensemble": f"the mean logit of {variant} over the runs"})
    return _write_checked(clf, fmt, manifest, Path(out), runs[0].root, dataset, t0)


def _manifest(clf: GoNoGoClassifier, variant: str, fmt: str, contract: InputContract, metrics: dict[str, Any],
              calibration: dict[str, Any], source: dict[str, Any]) -> ExportManifest:
    s = clf.image_size
    return ExportManifest(
        variant=variant, format=fmt, threshold=float(clf.threshold), contract=contract,
        metrics=metrics, calibration=calibration,
        source={**source, "code_version": code_version(), "torch": torch.__version__,
                "exported_at": datetime.now(UTC).isoformat(timespec="seconds")},
        input={"name": INPUT_NAME, "dtype": "uint8", "layout": "NCHW", "shape": ["batch", 3, s, s],
               "color_order": contract.color_order, "range": [0, 255],
               "normalisation": "(x - 128) / 128, inside the graph"},
        output={"name": OUTPUT_NAME, "dtype": "float32", "shape": ["batch"], "meaning": "probability of GO",
                "go_when": f"p_go >= {clf.threshold}"},
    )


def _write_checked(clf: GoNoGoClassifier, fmt: str, manifest: ExportManifest, out: Path, run_dir: Path,
                   dataset: Path | None, t0: float) -> ExportResult:
    """Write the file and its manifest, then check the file against ``clf`` on the run's frames (both removed
    where they disagree)."""
    s = clf.image_size
    content = export_bytes(clf, fmt, manifest)
    atomic_write_bytes(out, content)
    side = export_manifest_path(out)
    atomic_write_text(side, manifest.to_json() + "\n")
    images, source = check_frames(run_dir, s, dataset)
    check = parity(open_exported(out), clf, images, source)
    if check.max_abs_diff >= PARITY_TOL or check.decision_mismatches:
        out.unlink(missing_ok=True)
        side.unlink(missing_ok=True)
        raise ModelExportError(out, f"the exported model disagrees with PyTorch on {source} (max |dp| "
                          f"{check.max_abs_diff:.2e}, {check.decision_mismatches} decisions differ)",
                          "report it with `--debug`; the other format may work")
    return ExportResult(out, side, manifest, check, len(content), time.perf_counter() - t0)
