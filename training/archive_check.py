"""Refuse a ``.pt2`` archive that would run code when ``torch.export.load`` reads it, before it reads it.

A ``.pt2`` file is a zip. ``torch.export.load`` (torch 2.13, ``torch/export/pt2_archive/_package.py`` and
``torch/_export/serde/serialize.py``) unpickles, with no restriction, whatever its archive asks for:

- a weight or tensor constant whose payload config (``data/weights/<model>_weights_config.json``,
  ``data/constants/<model>_constants_config.json``) says ``"use_pickle": true``: ``torch.load(weights_only=False)``;
- a constant stored as a custom (torchbind) object or an opaque object (``custom_obj_*``, ``opaque_obj_*``
  files): ``torch._C._pickle_load_obj`` / ``pickle.loads``;
- the legacy single-file weights or constants (``data/weights/<model>.pt``, ``data/constants/<model>.pt``), the
  sample inputs (``data/sample_inputs/<model>.pt``) and the pre-2.8 layout (``serialized_*.pt``): ``torch.load``
  with ``weights_only=True`` first and, when that fails, again with ``weights_only=False``;
- and it loads the compiled native code of an AOTInductor package (``data/aotinductor/``).

A pickle can name any function to call (``__reduce__``), so any of these runs the archive author's code. The
check here reads the zip itself and lets through only what loads without it: a model program
(``models/<model>.json``), raw tensor payloads, string extra files, and sample inputs that the restricted
unpickler (``torch.load(weights_only=True)``) reads, which is what torch then reads them with too. Anything else
is refused by name, with what to do: take the model as ONNX (``onnxruntime`` runs no Python), or re-export it.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import Any

from schemas.model_contract import ContractError

#: the most bytes of one archive record (a JSON config, the sample inputs) read here: more is refused, not read
RECORD_MAX_BYTES = 64 << 20
SAFE_HINT = ("take a model from others as ONNX (.onnx: onnxruntime runs no Python), or re-export this one with "
             "`gonogo-train export --format pt2` from a run folder you trust")
_ROOT_FILES = {"archive_format", "archive_version", "byteorder", "version", ".data/version",
               ".data/serialization_id", ".data/module_info.json"}


def _records(zf: zipfile.ZipFile) -> Iterator[tuple[str, zipfile.ZipInfo]]:
    """(name inside the archive root folder, entry) of every file, as torch's archive reader names them."""
    for info in zf.infolist():
        if info.is_dir():
            continue
        parts = PurePosixPath(info.filename).parts
        yield ("/".join(parts[1:]) if len(parts) > 1 else info.filename), info


def _read(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> bytes:
    """A record's bytes, at most :data:`RECORD_MAX_BYTES` (read in a streaming way: the header's size is not
    trusted)."""
    with zf.open(info) as fh:
        data = fh.read(RECORD_MAX_BYTES + 1)
    if len(data) > RECORD_MAX_BYTES:
        raise ContractError(path, f"a .pt2 record {info.filename} over {RECORD_MAX_BYTES >> 20} MiB",
                            "re-export the model")
    return data


def _payload_problems(name: str, doc: Any, tensor_prefix: str) -> Iterator[str]:
    config = doc.get("config") if isinstance(doc, dict) else None
    if not isinstance(config, dict):
        yield f"{name} is not a payload config"
        return
    for fqn, meta in sorted(config.items()):
        if not isinstance(meta, dict):
            yield f"{name} entry {fqn!r} is not an object"
            continue
        if meta.get("use_pickle"):
            yield f"{name} marks {fqn!r} (file {meta.get('path_name')!r}) use_pickle"
        elif not str(meta.get("path_name", "")).startswith(tensor_prefix):
            yield f"{name} stores {fqn!r} as a pickled object (file {meta.get('path_name')!r})"


def _problems(zf: zipfile.ZipFile, path: Path) -> Iterator[str]:
    from torch.export.pt2_archive import constants as k

    names = dict(_records(zf))
    models = [n for n in names if n.startswith(k.MODELS_DIR) and n.endswith(".json")]
    if not models:
        yield "no exported program (models/<name>.json): an older archive layout that torch unpickles"
    allowed = (k.MODELS_DIR, k.WEIGHTS_DIR, k.CONSTANTS_DIR, k.SAMPLE_INPUTS_DIR, k.EXTRA_DIR)
    for name, info in sorted(names.items()):
        if name.startswith(k.AOTINDUCTOR_DIR):
            yield f"{name} is compiled native code (AOTInductor), which loading would run"
        elif name in _ROOT_FILES or name.startswith((".data/", k.MODELS_DIR, k.EXTRA_DIR)):
            continue
        elif not name.startswith(allowed):
            yield f"{name} is not part of an exported program"
        elif name.endswith(".pt") and name.startswith((k.WEIGHTS_DIR, k.CONSTANTS_DIR)):
            yield f"{name} is a pickled state dict (legacy layout)"
        elif name.endswith("_config.json"):
            try:
                doc = json.loads(_read(zf, info, path))
            except ValueError:
                yield f"{name} is not JSON"
                continue
            prefix = k.WEIGHT_FILENAME_PREFIX if name.startswith(k.WEIGHTS_DIR) else k.TENSOR_CONSTANT_FILENAME_PREFIX
            yield from _payload_problems(name, doc, prefix)
        elif name.startswith(k.SAMPLE_INPUTS_DIR):
            yield from _sample_inputs_problem(name, _read(zf, info, path))


def _sample_inputs_problem(name: str, data: bytes) -> Iterator[str]:
    import pickle

    import torch

    try:
        torch.load(io.BytesIO(data), weights_only=True)  # the restricted unpickler: calls nothing it does not allow
    except (pickle.UnpicklingError, RuntimeError, ValueError, EOFError) as err:
        reason = str(err).strip().splitlines()[0][:120] if str(err).strip() else type(err).__name__
        yield f"{name} needs the unrestricted unpickler ({reason})"


def check_pt2_archive(path: Path) -> None:
    """Refuse ``path`` unless ``torch.export.load`` can read it without unpickling or native code (see the module
    docstring).

    Raises:
        ContractError: not a zip, or a record that would be unpickled or run, named with what to do.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            problems = list(_problems(zf, path))
    except (zipfile.BadZipFile, OSError) as err:
        raise ContractError(path, f"not a .pt2 archive ({err})", "re-export the model") from err
    if problems:
        more = f" (+{len(problems) - 3} more)" if len(problems) > 3 else ""
        raise ContractError(path, "refused: loading this .pt2 would unpickle or run code from the file: "
                            + "; ".join(problems[:3]) + more, SAFE_HINT)
