"""The input contract of a trained run (:class:`schemas.model_contract.InputContract`): how its frames were made.

Read from the recordings of the run's train buildings in the dataset it was trained on (``config.json``'s data
path, or ``dataset``): per recording the crop profile, lens, output size and the options that move the crop
(``--lens-center``, ``--lens-radius``, ``--rotate``, from its ``params``), the crop's key (the suffix of its image
file names, ``images/<recording_id>/<stamp>_<lens>_<key>.png``), the sample rate (``--fps``) and the measured
sample rate, and Algorithm 1's ``v_th`` / ``past`` / ``future``. A THETA S profile fixes the frame size, so its
geometry is resolved here in full (and checked against the key of the images: a geometry changed since under the
same name keeps the images' key, which the current code no longer resolves to, so a live runner refuses).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path, PurePosixPath
from typing import Any

import pyarrow.parquet as pq

from pipeline.dataset.manifest import read_recordings
from pipeline.errors import IngestError
from pipeline.ingest.crop import THETA_SIZES, resolve_crop
from schemas.layout import DatasetLayout, RunLayout
from schemas.model_contract import ContractError, CropContract, InputContract
from training.run import read_run_info


def image_crop_key(image_path: str) -> str | None:
    """The crop key in a frame image's name (``<stamp>_<lens>_<key>.png``); None for names without one."""
    parts = PurePosixPath(image_path).stem.split("_")
    return parts[2] if len(parts) == 3 and parts[2] else None


def _first_image_path(layout: DatasetLayout, recording_id: str) -> str | None:
    part = layout.frames_part(recording_id)
    if not part.exists():
        return None
    table = pq.read_table(part, columns=["image_path"])
    return str(table.column("image_path")[0].as_py()) if table.num_rows else None


def crop_contract(profile: str, lens: str, out_size: int, params: dict[str, Any],
                  image_key: str | None) -> CropContract:
    """The crop of one recording as a :class:`CropContract` (geometry resolved for the THETA S profiles)."""
    center = params.get("lens_center")
    lens_center = (float(center[0]), float(center[1])) if center else None
    radius = params.get("lens_radius")
    rotate = params.get("rotate")
    geometry: dict[str, Any] | None = None
    key, source = image_key, "images"
    if profile in THETA_SIZES:
        width, height = THETA_SIZES[profile]
        try:
            spec = resolve_crop(profile, width, height, lens=lens, out_size=out_size, rotate=rotate)
        except IngestError:
            spec = None
        if spec is not None and (image_key is None or spec.key == image_key):
            geometry = {**asdict(spec), "key": spec.key}
            if image_key is None:
                key, source = spec.key, "resolved"
    return CropContract(profile=profile, lens=lens, out_size=int(out_size), key=key, key_source=source,
                        lens_center=lens_center, lens_radius=None if radius is None else float(radius),
                        rotate=None if rotate is None else int(rotate), geometry=geometry)


def run_contract(run_dir: Path, image_size: int, dataset: Path | None = None) -> InputContract:
    """The input contract of a run's models (``image_size``: the model's input side).

    Raises:
        ContractError: the dataset is gone, or holds no recording of the run's train buildings.
        RunError: not a run.
    """
    info = read_run_info(RunLayout(Path(run_dir)))
    data = info.get("data", {})
    root = Path(dataset) if dataset is not None else Path(str(data.get("path", "")))
    layout = DatasetLayout(root)
    if not layout.recordings.exists():
        raise ContractError(root, "the run's dataset is not there (its recordings.parquet gives the input contract)",
                            "pass --dataset DIR (the dataset the run was trained on)")
    buildings = sorted(data.get("splits", {}).get("train", {}).get("buildings", []))
    rows = [r for r in read_recordings(layout).to_pylist() if not buildings or r["building"] in buildings]
    if not rows:
        raise ContractError(root, f"no recording of the run's train buildings {buildings}",
                            "pass --dataset DIR (the dataset the run was trained on)")
    crops: dict[tuple[Any, ...], CropContract] = {}
    for r in rows:
        params = json.loads(r["params"]) if r.get("params") else {}
        path = _first_image_path(layout, str(r["recording_id"]))
        c = crop_contract(str(r["camera_profile"]), str(r["lens"]), int(r["image_size"]), params,
                          image_crop_key(path) if path else None)
        crops.setdefault((c.profile, c.lens, c.out_size, c.key, c.lens_center, c.lens_radius, c.rotate), c)
    fps = sorted({float(r["fps"]) for r in rows})
    if len(fps) > 1:
        raise ContractError(root, f"the train recordings were sampled at several rates {fps}",
                            "re-ingest them at one --fps and train again")
    sample_hz = sorted({round(float(r["sample_hz"]), 3) for r in rows if r.get("sample_hz") is not None})
    alg = {(float(r["v_th"]), int(r["past"]), int(r["future"])) for r in rows}
    v_th, past, future = sorted(alg)[0]
    return InputContract(image_size=int(image_size), crops=tuple(crops.values()), sample_rate_hz=fps[0],
                         sample_hz=tuple(sample_hz), v_th=v_th, past=past, future=future,
                         buildings=tuple(sorted({str(r["building"]) for r in rows})))


def ensemble_contract(run_dirs: Sequence[Path], image_size: int, dataset: Path | None = None) -> InputContract:
    """The input contract of a seed ensemble's runs: the one they share.

    Raises:
        ContractError: a run's dataset is gone, or the runs' input contracts differ.
        RunError: not a run.
    """
    contracts = [run_contract(Path(d), image_size, dataset) for d in run_dirs]
    for d, c in zip(run_dirs[1:], contracts[1:], strict=True):
        if c != contracts[0]:
            raise ContractError(d, f"its input contract differs from {Path(run_dirs[0]).name}'s (another camera, "
                                "crop or image size)", "ensemble runs trained on the same dataset")
    return contracts[0]
