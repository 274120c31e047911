"""`gonogo-train export`: the exported classifier under its real runtime (onnxruntime, torch.export.load) against the
PyTorch classifier in float32 on real frames of the test split, its manifest and input contract, and refusals."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from typer.testing import CliRunner

from pipeline.dataset.images import load_frame_image
from schemas.io import read_parquet
from schemas.layout import DatasetLayout, RunLayout, export_manifest_path
from schemas.model_contract import METADATA_KEY, PT2_EXTRA_FILE, ContractError, ExportManifest
from schemas.tables import LABELED
from tests.training.gonet_fixtures import second_seed_run
from training.checkpoint import load_checkpoint, new_checkpoint, save_checkpoint
from training.cli import app
from training.config import resolve_config
from training.contract import crop_contract, ensemble_contract, image_crop_key, run_contract
from training.data import images_to_tensor
from training.export import PARITY_TOL, ModelExportError, export_ensemble, export_variant
from training.exported import open_exported
from training.inference import load_classifier, load_ensemble

pytestmark = pytest.mark.slow


def _test_frames(run: Path, size: int) -> np.ndarray:
    info = json.loads(RunLayout(run).config_json.read_text())
    layout = DatasetLayout(Path(info["data"]["path"]))
    table = read_parquet(LABELED, layout.labeled("test"))
    images = [load_frame_image(layout, p) for p in table.column("image_path").to_pylist()]
    return images_to_tensor(images, size).numpy()


def _agree(p_exp: np.ndarray, p_ref: np.ndarray, threshold: float) -> None:
    assert np.max(np.abs(p_exp - p_ref)) < PARITY_TOL
    near = np.abs(p_ref - threshold) <= PARITY_TOL
    assert np.array_equal((p_exp >= threshold)[~near], (p_ref >= threshold)[~near])


@pytest.mark.parametrize("variant", ["fc-RDF", "unsup-RD"])
def test_onnx_export_agrees_with_pytorch_under_onnxruntime(tiny_run: Path, tmp_path: Path, variant: str) -> None:
    out = tmp_path / f"{variant}.onnx"
    result = export_variant(tiny_run, variant, "onnx", out)
    clf = load_classifier(tiny_run, variant, device="cpu", precision="fp32")
    x = _test_frames(tiny_run, clf.image_size)
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    (inp,), (outp,) = session.get_inputs(), session.get_outputs()
    assert (inp.name, inp.type, inp.shape[1:]) == ("images", "tensor(uint8)", [3, clf.image_size, clf.image_size])
    assert isinstance(inp.shape[0], str) and outp.name == "p_go"  # batch size dynamic
    p_ref = clf.prob_from_tensor(torch.from_numpy(x)).double().numpy()
    p_all = session.run(None, {"images": x})[0].astype(np.float64)
    p_one = np.concatenate([session.run(None, {"images": x[i:i + 1]})[0] for i in range(len(x))])
    _agree(p_all, p_ref, clf.threshold)
    _agree(p_one.astype(np.float64), p_ref, clf.threshold)
    assert result.parity.frames == len(x) and result.parity.max_abs_diff < PARITY_TOL
    # the manifest, inside the file and beside it
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    inside = ExportManifest.from_json(meta[METADATA_KEY], out)
    beside = ExportManifest.from_json(export_manifest_path(out).read_text(), out)
    assert inside == beside == result.manifest
    card = json.loads(RunLayout(tiny_run).metrics(variant).read_text())
    assert inside.metrics["accuracy"] == card["accuracy"] and inside.threshold == 0.5
    c = inside.contract
    assert c.image_size == clf.image_size and c.color_order == "RGB" and c.sample_rate_hz == 3.0
    assert (c.v_th, c.past, c.future) == (0.3, 5, 3) and set(c.buildings) == {"alpha", "beta"}
    (crop,) = c.crops
    assert (crop.profile, crop.lens, crop.out_size, crop.key_source) == ("theta-s-1280", "front", 128, "resolved")
    assert crop.geometry is not None and (crop.geometry["cx"], crop.geometry["cy"]) == (310.0, 321.0)


def test_pt2_export_agrees_with_pytorch_under_torch_export_load(tiny_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "fc-RDF.pt2"
    result = export_variant(tiny_run, "fc-RDF", "pt2", out)
    clf = load_classifier(tiny_run, "fc-RDF", device="cpu", precision="fp32")
    x = _test_frames(tiny_run, clf.image_size)
    extra = {PT2_EXTRA_FILE: ""}
    program = torch.export.load(str(out), extra_files=extra)
    assert ExportManifest.from_json(extra[PT2_EXTRA_FILE], out) == result.manifest
    with torch.inference_mode():
        p_all = program.module()(torch.from_numpy(x)).double().numpy()
        p_one = np.concatenate([program.module()(torch.from_numpy(x[i:i + 1])).double().numpy()
                                for i in range(3)])
    p_ref = clf.prob_from_tensor(torch.from_numpy(x)).double().numpy()
    _agree(p_all, p_ref, clf.threshold)
    _agree(p_one, p_ref[:3], clf.threshold)
    assert np.allclose(open_exported(out).predict(x), p_all, atol=1e-6)


def test_export_cli_prints_the_contract_and_the_check(tiny_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.onnx"
    result = CliRunner().invoke(app, ["export", "--model", str(tiny_run), "--variant", "fc-R", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"fc-R -> {out} (onnx, " in result.stdout
    assert ("input: uint8 RGB N x 3 x 32 x 32 (N dynamic); output: p_go, GO when >= 0.5; sampled at 3 Hz"
            in result.stdout)
    assert "crop theta-s-1280 1280x720 front lens -> 128 px (key " in result.stdout
    assert "checked under its runtime against PyTorch (float32) on 35 frames of the test split" in result.stdout
    bad = CliRunner().invoke(app, ["export", "--model", str(tiny_run), "--out", str(out), "--format", "tflite"])
    assert bad.exit_code == 2 and "'tflite' is not one of 'onnx', 'pt2'" in bad.output


def test_a_seed_ensemble_exports_as_one_graph_of_its_runs(tiny_run: Path, tmp_path: Path) -> None:
    second = second_seed_run(tiny_run, tmp_path / "run-s1")
    out = tmp_path / "ens.onnx"
    result = CliRunner().invoke(app, ["export", "--model", str(tiny_run), "--model", str(second), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"ens-fc-RDF -> {out} (onnx, " in result.stdout and "0 decisions differ" in result.stdout
    model = open_exported(out)
    m = model.manifest
    assert m.variant == "ens-fc-RDF" and m.calibration == {"mode": "none"} and m.metrics == {"seeds": 2}
    assert m.source["runs"] == [str(tiny_run.resolve()), str(second.resolve())]
    assert len(m.source["checkpoint_tokens"]) == 2
    ens = load_ensemble([tiny_run, second], "fc-RDF", device="cpu", precision="fp32")
    images = _test_frames(tiny_run, ens.image_size)
    p_ref = ens.prob_from_tensor(torch.from_numpy(images)).double().numpy()
    _agree(model.predict(images).astype(np.float64), p_ref, ens.threshold)
    one = load_classifier(tiny_run, "fc-RDF", device="cpu", precision="fp32")
    assert not np.allclose(p_ref, one.prob_from_tensor(torch.from_numpy(images)).double().numpy(), atol=1e-3)
    baked = CliRunner().invoke(app, ["export", "--model", str(tiny_run), "--model", str(second), "--out",
                                     str(tmp_path / "b.onnx"), "--building", "beta"])
    assert baked.exit_code == 2 and "has no building's statistics to bake" in baked.output
    unsup = CliRunner().invoke(app, ["export", "--model", str(tiny_run), "--model", str(second), "--variant",
                                     "unsup-RD", "--out", str(tmp_path / "u.onnx")])
    assert unsup.exit_code == 1 and "only uncalibrated fc-* variants are ensembled" in unsup.stderr
    assert not (tmp_path / "b.onnx").exists() and not (tmp_path / "u.onnx").exists()


def test_an_ensemble_of_runs_whose_input_contracts_differ_is_refused(tiny_run: Path, run_copy: Path,
                                                                     tmp_path: Path) -> None:
    info = json.loads(RunLayout(run_copy).config_json.read_text())
    other = tmp_path / "ds-other"  # the same recordings, cropped to another output size
    shutil.copytree(info["data"]["path"], other)
    recs = pq.read_table(DatasetLayout(other).recordings)
    i = recs.schema.get_field_index("image_size")
    sizes = pa.array([96] * recs.num_rows, recs.schema.field("image_size").type)
    pq.write_table(recs.set_column(i, recs.schema.field("image_size"), sizes), DatasetLayout(other).recordings)
    info["data"]["path"] = str(other)
    RunLayout(run_copy).config_json.write_text(json.dumps(info))
    assert run_contract(run_copy, 32) != run_contract(tiny_run, 32)
    with pytest.raises(ContractError, match="its input contract differs from"):
        ensemble_contract([tiny_run, run_copy], 32)
    result = CliRunner().invoke(app, ["export", "--model", str(tiny_run), "--model", str(run_copy), "--out",
                                      str(tmp_path / "e.onnx")])
    assert result.exit_code == 1 and "its input contract differs from" in result.stderr
    assert not (tmp_path / "e.onnx").exists()


def test_export_refuses_anogan_and_untrained_variants(run_copy: Path, tmp_path: Path) -> None:
    save_checkpoint(RunLayout(run_copy).checkpoint("anogan-RD"), new_checkpoint("anogan", resolve_config("cpu", [])))
    with pytest.raises(ModelExportError, match="AnoGAN scores each image by a gradient search"):
        export_variant(run_copy, "anogan-RD", "onnx", tmp_path / "a.onnx")
    with pytest.raises(ModelExportError, match="export its model `unsup-RD`"):  # a twin has no file of its own
        export_variant(run_copy, "unsup-RD-own", "onnx", tmp_path / "a.onnx")
    result = CliRunner().invoke(app, ["export", "--model", str(run_copy), "--variant", "resnet50", "--out",
                                      str(tmp_path / "r.onnx")])
    assert result.exit_code == 1 and "variant 'resnet50' not trained in this run" in result.stderr
    assert "; pick one of its trained variants: anogan-RD, fc-D, " in result.stderr  # the list, not a guess
    assert not (tmp_path / "a.onnx").exists() and not (tmp_path / "r.onnx").exists()


def test_export_refuses_r_and_d_of_a_run_that_searches_z(run_copy: Path, tmp_path: Path) -> None:
    clf = load_classifier(run_copy, "unsup-R", device="cpu", precision="fp32")
    frames = torch.from_numpy(_test_frames(run_copy, clf.image_size)[:4])
    before = clf.prob_from_tensor(frames).numpy()
    for variant in ("unsup-R", "fc-RDF", "fc-RD", "fc-F"):  # models trained with the search (their config says)
        path = RunLayout(run_copy).checkpoint(variant)
        ckpt = load_checkpoint(path)
        config = {**ckpt.config, "features": {**ckpt.config["features"], "refine_steps": 3, "refine_lr": 0.5}}
        save_checkpoint(path, replace(ckpt, config=config))
    after = load_classifier(run_copy, "unsup-R", device="cpu", precision="fp32").prob_from_tensor(frames).numpy()
    assert (after > before).all()  # the run folder scores with the search: a lower R_s, so a higher p(GO)
    for variant in ("fc-RDF", "unsup-R"):
        with pytest.raises(ModelExportError, match=r"search of z \(3 Adam steps a frame"):
            export_variant(run_copy, variant, "onnx", tmp_path / "x.onnx")
    other_seed = shutil.copytree(run_copy, tmp_path / "run-s1")  # a second run of the same config, searched too
    with pytest.raises(ModelExportError, match="score it from its run folder"):
        export_ensemble([run_copy, other_seed], "fc-RD", "onnx", tmp_path / "e.onnx")
    assert not (tmp_path / "x.onnx").exists()
    export_variant(run_copy, "fc-F", "onnx", tmp_path / "f.onnx")  # F needs no X': its graph holds no search
    assert (tmp_path / "f.onnx").exists()


def test_export_needs_the_runs_dataset_for_its_contract(run_copy: Path, tmp_path: Path) -> None:
    with pytest.raises(ContractError, match="the run's dataset is not there"):
        export_variant(run_copy, "fc-F", "onnx", tmp_path / "f.onnx", dataset=tmp_path / "nowhere")


def test_crop_contract_keeps_the_images_key_when_the_geometry_under_a_name_changed() -> None:
    assert image_crop_key("images/r/1700_front_e910df14.png") == "e910df14"
    assert image_crop_key("images/r/1700_front.png") is None
    same = crop_contract("theta-s-1280", "front", 128, {}, "e910df14")
    assert same.geometry is not None and same.key == "e910df14" and same.key_source == "images"
    moved = crop_contract("theta-s-1280", "front", 128, {}, "0badc0de")  # made by older geometry constants
    assert moved.geometry is None and moved.key == "0badc0de"
    plain = crop_contract("plain", "plain", 128, {"rotate": 90}, "12345678")
    assert plain.geometry is None and plain.rotate == 90 and plain.key == "12345678"


def test_a_baseline_exports_too(run_copy: Path, tmp_path: Path) -> None:
    from training.baselines.probe import LinearProbe
    from training.baselines.trivial import feature_dim

    torch.manual_seed(0)
    probe = LinearProbe(feature_dim())
    torch.nn.init.normal_(probe.linear.weight, std=0.05)  # a probe with an opinion: p_go spread around 0.5
    ckpt = new_checkpoint("trivial", resolve_config("cpu", []))
    ckpt.modules, ckpt.done, ckpt.extra = {"probe": probe.state_dict()}, True, {"variant": "trivial",
                                                                                  "dim": feature_dim()}
    save_checkpoint(RunLayout(run_copy).checkpoint("trivial"), ckpt)
    result = export_variant(run_copy, "trivial", "onnx", tmp_path / "trivial.onnx")
    assert result.manifest.contract.image_size == 128 and result.parity.max_abs_diff < PARITY_TOL
    clf = load_classifier(run_copy, "trivial", device="cpu", precision="fp32")
    x = _test_frames(run_copy, 128)
    p = ort.InferenceSession(str(tmp_path / "trivial.onnx")).run(None, {"images": x})[0]
    _agree(p.astype(np.float64), clf.prob_from_tensor(torch.from_numpy(x)).double().numpy(), 0.5)
    assert float(np.std(p)) > 1e-3
