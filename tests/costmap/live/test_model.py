"""The input contract check of the live runner and the refusals of its model and source loaders (no training)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from costmap.live.model import load_live_model, resolve_source_crop
from costmap.live.sources import open_live_source
from pipeline.errors import SourceError
from schemas.model_contract import ContractError, CropContract, InputContract
from training.contract import crop_contract


def _contract(*crops: CropContract) -> InputContract:
    return InputContract(image_size=64, crops=crops, sample_rate_hz=3.0)


def test_the_source_crop_must_be_one_the_model_was_trained_on() -> None:
    frame = np.zeros((720, 1280, 3), np.uint8)
    theta = crop_contract("theta-s-1280", "front", 128, {}, None)
    spec = resolve_source_crop(_contract(theta), frame, "rec.mcap")
    assert spec.key == theta.key and (spec.cx, spec.cy) == (310.0, 321.0)
    # the images were made by another geometry under the same name: refused, saying so
    moved = crop_contract("theta-s-1280", "front", 128, {}, "0badc0de")
    with pytest.raises(ContractError, match=r"gives crop key [0-9a-f]{8} \(the profile's geometry changed"):
        resolve_source_crop(_contract(moved), frame, "rec.mcap")
    # another output size is another crop
    small = crop_contract("theta-s-1280", "front", 96, {}, None)
    with pytest.raises(ContractError, match=r"rec\.mcap"):
        resolve_source_crop(_contract(CropContract("theta-s-1280", "front", 128, key=small.key)), frame, "rec.mcap")
    # a plain camera known only by its name and size fits any frame size; among several crops the first fitting wins
    plain = CropContract("plain", "plain", 128)
    assert resolve_source_crop(_contract(moved, plain), np.zeros((480, 640, 3), np.uint8), "x").profile == "plain"


def test_model_and_source_loaders_refuse_what_they_cannot_run(tmp_path: Path) -> None:
    bad = tmp_path / "model.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ContractError, match="onnxruntime cannot load it"):
        load_live_model(bad)
    with pytest.raises(ContractError, match="not an exported model"):
        load_live_model(tmp_path / "model.tflite")
    (tmp_path / "rec.bag").write_bytes(b"")
    with pytest.raises(SourceError, match="only an MCAP file can be followed"):
        open_live_source(tmp_path / "rec.bag", follow=True)
    with pytest.raises(SourceError, match="does not exist"):
        list(open_live_source(tmp_path / "none.mcap").messages())
