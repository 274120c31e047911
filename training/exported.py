"""Run an exported model file under its own runtime: ``onnxruntime`` for ``.onnx``, ``torch.export.load`` for ``.pt2``.

A ``.pt2`` is checked first (:func:`training.archive_check.check_pt2_archive`): one whose archive would be
unpickled or run native code is refused before torch reads it. ONNX is the format to take from others.

>>> model = open_exported(Path("fc-RDF.onnx"))            # doctest: +SKIP
>>> p_go = model.predict(images_u8)  # N x 3 x S x S uint8 RGB -> N float32 probabilities of GO   # doctest: +SKIP

The manifest (:class:`schemas.model_contract.ExportManifest`) is read from inside the file (ONNX metadata, pt2
extra file) and, failing that, from the JSON beside it. Nothing here imports torch for an ONNX file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from schemas.extras import require_extra
from schemas.layout import export_manifest_path
from schemas.model_contract import INPUT_NAME, METADATA_KEY, PT2_EXTRA_FILE, ContractError, ExportManifest
from training.archive_check import check_pt2_archive

SUFFIXES = {".onnx": "onnx", ".pt2": "pt2"}


def format_of(path: Path) -> str | None:
    """``onnx`` / ``pt2`` from a file's suffix (None for anything else)."""
    return SUFFIXES.get(Path(path).suffix.lower())


@dataclass
class ExportedModel:
    """An exported classifier loaded under its runtime."""

    path: Path
    manifest: ExportManifest
    _session: Any = None  # onnxruntime.InferenceSession
    _module: Any = None  # the torch.export program's module

    @property
    def image_size(self) -> int:
        return self.manifest.contract.image_size

    def predict(self, images_u8: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
        """Probability of GO of uint8 N x 3 x S x S RGB images (float32, N)."""
        x = np.ascontiguousarray(images_u8, dtype=np.uint8)
        if self._session is not None:
            out = self._session.run(None, {INPUT_NAME: x})[0]
            return np.asarray(out, np.float32).reshape(-1)
        import torch

        with torch.inference_mode():
            p = self._module(torch.from_numpy(x))
        return np.asarray(p.float().numpy(), np.float32).reshape(-1)


def _manifest_beside(path: Path) -> ExportManifest | None:
    side = export_manifest_path(path)
    return ExportManifest.from_json(side.read_text(), side) if side.exists() else None


def open_exported(path: Path, threads: int = 0) -> ExportedModel:
    """Load an exported ``.onnx`` / ``.pt2`` file and its manifest.

    Args:
        path: the file written by ``gonogo-train export``.
        threads: intra-op threads of the runtime (0: the runtime's default).

    Raises:
        ContractError: not an exported model, unreadable, without a manifest, or a .pt2 whose loading would run
            code from the file (pickles, native code).
    """
    path = Path(path)
    fmt = format_of(path)
    if fmt is None:
        raise ContractError(path, f"not an exported model (suffix {path.suffix or 'none'!r})",
                            "pass a .onnx or .pt2 file written by `gonogo-train export`, or a run folder")
    if not path.is_file():
        raise ContractError(path, "model file not found", "check the path")
    if fmt == "onnx":
        require_extra("deploy", f"{path}: an ONNX model", ("onnxruntime",))
        import onnxruntime as ort

        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
            opts.inter_op_num_threads = 1
        try:
            session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types for bad files
            raise ContractError(path, f"onnxruntime cannot load it ({type(err).__name__}: {err})",
                                "re-export the model") from err
        meta = session.get_modelmeta().custom_metadata_map
        manifest = (ExportManifest.from_json(meta[METADATA_KEY], path) if METADATA_KEY in meta
                    else _manifest_beside(path))
        if manifest is None:
            raise ContractError(path, "holds no gonogo manifest (metadata and JSON beside it missing)",
                                "re-export the model with `gonogo-train export`")
        return ExportedModel(path, manifest, _session=session)
    check_pt2_archive(path)  # torch.export.load unpickles what the archive asks: refuse such a file unread
    import torch

    if threads:
        torch.set_num_threads(threads)
    extra = {PT2_EXTRA_FILE: ""}
    try:
        program = torch.export.load(str(path), extra_files=extra)
    except Exception as err:  # torch raises many types for a bad archive
        raise ContractError(path, f"torch.export.load cannot load it ({type(err).__name__}: {err})",
                            "re-export the model") from err
    manifest = (ExportManifest.from_json(extra[PT2_EXTRA_FILE], path) if extra[PT2_EXTRA_FILE]
                else _manifest_beside(path))
    if manifest is None:
        raise ContractError(path, "holds no gonogo manifest (extra file and JSON beside it missing)",
                            "re-export the model with `gonogo-train export`")
    return ExportedModel(path, manifest, _module=program.module())
