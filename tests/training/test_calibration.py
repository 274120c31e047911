"""Per-building calibration (training/calibration.py): what it reads, what it computes, and a calibrated run."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from typer.testing import CliRunner

from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import load_split, make_split
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout, RunLayout
from tests.factories import FactoryDataset, make_dataset
from tests.training.gonet_fixtures import TINY
from training.calibration import (
    MIN_FRAMES,
    SCALE_FLOOR,
    BuildingStats,
    CalibrationWarning,
    RunCalibration,
    load_calibration,
    part_stats,
    robust_stats,
    standardise,
    train_frames,
)
from training.card import read_front_matter
from training.checkpoint import load_backbone, load_checkpoint
from training.cli import app
from training.config import CALIBRATIONS, SETTING_CHOICES, resolve_config, setting_choices
from training.data import load_labeled
from training.errors import CalibrationError, ConfigError
from training.features import ExtractedFeatures, FeatureStandardiser
from training.inference import load_classifier
from training.metrics import auroc
from training.runtime import make_runtime

TRAIN, VAL, TEST = ("alpha", "beta"), "gamma", "delta"


@pytest.fixture(scope="module")
def cal_dataset(tmp_path_factory: pytest.TempPathFactory) -> FactoryDataset:
    """4 buildings x 2 recordings x 96 frames: alpha, beta train, gamma val, delta test (each held-out building
    keeps one recording as its calibration part), every frame labelled from truth, sets materialised."""
    ds = make_dataset(tmp_path_factory.mktemp("cal") / "ds", buildings=(*TRAIN, VAL, TEST), recordings_per_building=2,
                      frames_per_recording=96)
    make_split(ds.layout, [TEST], val_buildings=[VAL], seed=0, positives=12, negatives=12)
    LabelStore(ds.layout.labels_db).add_many(
        [(fid, "go" if trav else "no_go") for fid, trav in sorted(ds.truth.items())], "truth")
    materialise_sets(ds.layout)
    return ds


@pytest.fixture(scope="module")
def cal_run(cal_dataset: FactoryDataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny `gonogo-train all --set calibration=features` run on ``cal_dataset``."""
    out = tmp_path_factory.mktemp("cal-run") / "run"
    args = ["all", "--dataset", str(cal_dataset.layout.root), "--out", str(out), "--profile", "cpu",
            "--set", "calibration=features", "--set", "fc.subsets=F,RDF", "--set", "eval.unsup_subsets=RD"]
    for item in TINY:
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "Validation split (gamma)" in result.output
    return out


def _metrics(run: Path, variant: str) -> dict:  # type: ignore[type-arg]
    return json.loads(RunLayout(run).metrics(variant).read_text())  # type: ignore[no-any-return]


def test_robust_stats_are_the_median_and_floored_iqr_per_unit() -> None:
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(400, 2, 1, 2, generator=gen) * torch.tensor([1.0, 4.0, 0.0, 2.0]).view(1, 2, 1, 2)
    x = x + torch.tensor([5.0, -1.0, 3.0, 0.0]).view(1, 2, 1, 2)
    center, scale = robust_stats(x)
    flat = x.flatten(1).numpy()
    assert torch.allclose(center.flatten(), torch.from_numpy(np.median(flat, axis=0)).float(), atol=1e-5)
    q75, q25 = np.quantile(flat, 0.75, axis=0), np.quantile(flat, 0.25, axis=0)
    spread = (q75 - q25) / 1.349
    assert scale.flatten()[0] == pytest.approx(spread[0], rel=1e-4)
    assert scale.flatten()[1] == pytest.approx(spread[1], rel=1e-4)
    # the unit that never varies gets the floor, not 0
    assert scale.flatten()[2] == pytest.approx(SCALE_FLOOR * np.median(spread), rel=1e-4)
    assert float(scale.min()) > 0


def test_shift_keeps_the_scale_and_map_uses_one_spread_per_map() -> None:
    x = torch.randn(300, 1, 2, 2, generator=torch.Generator().manual_seed(1)) * torch.tensor([1.0, 2.0, 3.0, 9.0]).view(
        1, 1, 2, 2)
    c_shift, s_shift = robust_stats(x, "shift")
    c_map, s_map = robust_stats(x, "map")
    c_feat, s_feat = robust_stats(x, "features")
    assert torch.equal(c_shift, c_map) and torch.equal(c_map, c_feat)
    assert torch.equal(s_shift, torch.ones(1, 2, 2))
    assert torch.allclose(s_map, torch.full((1, 2, 2), float(np.median(s_feat.numpy()))), rtol=1e-5)
    assert len(set(s_map.flatten().tolist())) == 1 and len(set(s_feat.flatten().tolist())) == 4
    with pytest.raises(CalibrationError, match="not a calibration mode; use one of shift, map, features"):
        robust_stats(x, "none")


def _stats(building: str, split: str, shift: float, spread: float) -> BuildingStats:
    return BuildingStats(building=building, split=split, source="test", frame_ids=("a:1:front",),
                         center={"F": torch.full((1, 1, 2), shift)}, scale={"F": torch.full((1, 1, 2), spread)},
                         r_s=np.array([0.1]), d_s=np.array([0.2]))


def test_standardise_uses_each_rows_own_building() -> None:
    cal = RunCalibration("features", "t", "g", "i",
                         {"a": _stats("a", "train", 1.0, 2.0), "b": _stats("b", "test", -3.0, 0.5)})
    feats = ExtractedFeatures(feats={"F": torch.tensor([[[[3.0, 5.0]]], [[[-2.0, -4.0]]]])},
                              r_s=np.array([0.0, 1.0]), d_s=np.array([0.0, 1.0]))
    out = standardise(feats, ["a", "b"], cal)
    assert torch.equal(out.feats["F"], torch.tensor([[[[1.0, 2.0]]], [[[2.0, -2.0]]]]))
    assert np.array_equal(out.r_s, feats.r_s)  # the scalar residuals stay raw
    with pytest.raises(CalibrationError, match="no calibration in this run"):
        standardise(feats, ["a", "zeta"], cal)


def test_a_feature_calibration_changes_the_auroc_a_cut_does_not() -> None:
    """Standardising per unit re-weights the units of a linear map (the ranking changes); a per-building cut on a
    one-building set only moves the threshold (the ranking stays)."""
    go = np.array([True, True, False, False])
    x = torch.tensor([[1.0, 0.0], [0.0, 3.0], [2.0, 0.0], [0.0, 1.0]]).view(4, 1, 1, 2)
    w = torch.tensor([-1.0, -1.0])  # the FC layer's linear map: GO when the units are low
    raw = (x.flatten(1) * w).sum(1).numpy()
    std = FeatureStandardiser({"F": torch.zeros(1, 1, 2)}, {"F": torch.tensor([[[1.0, 10.0]]])})
    cal = (std({"F": x})["F"].flatten(1) * w).sum(1).numpy()
    assert auroc(go, raw) != auroc(go, cal)
    a = np.array([0.1, 0.3, 0.2, 0.4])
    th, scale = 0.25, 0.07
    assert auroc(go, -a) == auroc(go, (th - a) / scale)


def test_a_building_with_too_few_auto_positives_is_refused(cal_dataset: FactoryDataset, cal_run: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import training.calibration as calibration

    monkeypatch.setattr(calibration, "MIN_FRAMES", 1000)
    backbone = load_backbone(RunLayout(cal_run))
    with pytest.raises(CalibrationError, match=r"fewer than the 1000 a calibration needs; .*calibration=none"):
        part_stats(cal_dataset.layout, backbone, make_runtime("cpu", "fp32", 1), TEST, 32, "features")
    assert MIN_FRAMES < 1000


def test_calibration_is_the_same_with_an_empty_labels_sqlite(cal_dataset: FactoryDataset, cal_run: Path,
                                                             tmp_path: Path) -> None:
    backbone = load_backbone(RunLayout(cal_run))
    rt = make_runtime("cpu", "fp32", 1)
    copy = DatasetLayout(tmp_path / "ds")
    shutil.copytree(cal_dataset.layout.root, copy.root)
    for p in copy.root.glob("labels.sqlite*"):
        p.unlink()
    LabelStore(copy.labels_db)  # an empty label store
    assert not LabelStore(copy.labels_db).events()
    for building in (VAL, TEST):
        with_labels = part_stats(cal_dataset.layout, backbone, rt, building, 32, "features")
        without = part_stats(copy, backbone, rt, building, 32, "features")
        assert with_labels.frame_ids == without.frame_ids and with_labels.n_frames >= MIN_FRAMES
        for k in with_labels.center:
            assert torch.equal(with_labels.center[k], without.center[k])
            assert torch.equal(with_labels.scale[k], without.scale[k])
        assert np.array_equal(with_labels.r_s, without.r_s)


def test_no_calibration_frame_is_in_an_evaluated_set(cal_dataset: FactoryDataset, cal_run: Path) -> None:
    layout = cal_dataset.layout
    cal = load_calibration(RunLayout(cal_run), load_backbone(RunLayout(cal_run)))
    info = load_split(layout)
    assert info.calibration is not None
    guard_ns = 2 * info.calibration.guard_s * 1e9
    for split, building in (("test", TEST), ("val", VAL)):
        stats = cal.stats(building)
        assert stats.split == split and stats.n_images == 2 * stats.n_frames  # flipped twins included
        labeled = pq.read_table(layout.labeled(split)).to_pydict()
        used = {f.removesuffix(":flip") for f in stats.frame_ids}
        assert not used & set(labeled["frame_id"])
        where: dict[str, list[int]] = {}
        for fid in used:
            rec, stamp = fid.split(":")[0], int(fid.split(":")[1])
            where.setdefault(rec, []).append(stamp)
        for rec, stamp in zip(labeled["recording_id"], labeled["stamp_ns"], strict=True):
            assert all(abs(stamp - s) > guard_ns for s in where.get(rec, []))


def test_train_statistics_leave_the_labeled_frames_out(cal_dataset: FactoryDataset, cal_run: Path) -> None:
    cal = load_calibration(RunLayout(cal_run), load_backbone(RunLayout(cal_run)))
    labeled = set(pq.read_table(cal_dataset.layout.labeled("train")).column("frame_id").to_pylist())
    assert cal.train_buildings() == sorted(TRAIN)
    for b in TRAIN:
        used = {f.removesuffix(":flip") for f in cal.stats(b).frame_ids}
        assert used and not used & labeled
        assert used == {f.removesuffix(":flip") for f in
                        train_frames(cal_dataset.layout, b).column("frame_id").to_pylist()}


def test_a_calibrated_run_reports_val_and_test_and_records_its_calibration(cal_run: Path) -> None:
    fc = _metrics(cal_run, "fc-RDF")
    assert fc["calibration"]["mode"] == "features" and fc["calibration"]["kind"] == "features"
    assert set(fc["calibration"]["buildings"]) == {*TRAIN, VAL, TEST}
    assert fc["val"]["split"] == "val" and fc["val"]["buildings"] == [VAL] and fc["val"]["n"] == 24
    assert {"accuracy", "recall_go", "recall_no_go", "auroc"} <= set(fc["val"])
    unsup = _metrics(cal_run, "unsup-RD")
    assert unsup["calibration"]["kind"] == "cut"
    assert set(unsup["building_thresholds"]) == {TEST} and set(unsup["val"]["thresholds"]) == {VAL}
    ckpt = load_checkpoint(RunLayout(cal_run).checkpoint("fc-RDF"))
    assert ckpt.extra["calibration"] == "features"
    assert ckpt.extra["calibration_token"] == fc["calibration"]["token"]
    card = RunLayout(cal_run).model_card("fc-RDF")
    text = card.read_text()
    assert "## Validation results (validation buildings: gamma)" in text
    assert "## Calibration per building" in text and "a feature calibration" in text
    assert "### How the settings were chosen" in text and "`calibration = features`" in text
    results = read_front_matter(card)["model-index"][0]["results"]
    assert [r["dataset"]["split"] for r in results] == ["test", "validation"]
    assert {m["name"] for m in results[1]["metrics"]} >= {"Validation accuracy", "Validation AUROC"}


def test_load_classifier_scores_a_building_as_the_evaluation_did(cal_dataset: FactoryDataset, cal_run: Path) -> None:
    """The served pipeline (standardiser module between backbone and head) against the evaluation's standardised
    features: the same val metrics."""
    val = load_labeled(cal_dataset.layout, "val", 32)
    images = val.images.permute(0, 2, 3, 1).numpy()
    clf = load_classifier(cal_run, "fc-RDF", device="cpu", precision="fp32", building=VAL)
    assert clf.calibration.startswith(f"{VAL} (val)")
    prob = clf.predict_go(images)
    acc = float(np.mean((prob >= 0.5) == val.go.numpy()))
    assert acc == pytest.approx(_metrics(cal_run, "fc-RDF")["val"]["accuracy"], abs=1.5 / len(val))
    assert auroc(val.go.numpy(), prob) == pytest.approx(_metrics(cal_run, "fc-RDF")["val"]["auroc"], abs=0.02)
    with pytest.raises(CalibrationError, match="no calibration in this run"):
        load_classifier(cal_run, "fc-RDF", device="cpu", building="omega")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pooled = load_classifier(cal_run, "fc-RDF", device="cpu", precision="fp32")
    assert any(issubclass(w.category, CalibrationWarning) for w in caught)
    assert pooled.calibration.startswith("(train buildings pooled)")


def test_a_split_without_calibration_parts_trains_uncalibrated_and_says_so(run_copy: Path) -> None:
    args = ["fc", "--out", str(run_copy), "--profile", "cpu", "--set", "calibration=features", "--set", "fc.subsets=F"]
    for item in TINY:
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    extra = load_checkpoint(RunLayout(run_copy).checkpoint("fc-F")).extra
    assert extra["calibration"] == "none" and "no calibration parts" in extra["calibration_note"]


def test_calibration_setting_is_checked() -> None:
    assert CALIBRATIONS == ("none", "shift", "map", "features")
    with pytest.raises(ConfigError, match="'scale' unknown; use one of none, shift, map, features"):
        resolve_config("cpu", ["calibration=scale"])


def test_every_setting_choice_is_its_profiles_default_and_the_card_says_how() -> None:
    for c in SETTING_CHOICES:
        cfg = resolve_config(c.profile).to_dict()
        node: Any = cfg
        for part in c.key.split("."):
            node = node[part]
        assert (",".join(node) if isinstance(node, list) else str(node)) == c.value, c
        assert "chosen on validation building" in c.how or "not measured on a validation building" in c.how
        lines = setting_choices(cfg)
        assert any(f"`{c.key} = {c.value}`: the {c.profile} profile's default" in line for line in lines)
    other = resolve_config("cpu", ["calibration=features"]).to_dict()
    assert any("set for this run" in line for line in setting_choices(other))


def test_a_costmap_serves_a_calibrated_variant_with_its_recordings_building(cal_dataset: FactoryDataset,
                                                                             cal_run: Path, tmp_path: Path) -> None:
    """`gonogo-map costmap` on a validation recording uses that building's statistics (no pooled-statistics
    warning), so its probabilities are those of ``load_classifier(..., building=VAL)``."""
    from costmap.make import load_trajectory, make_costmap
    from costmap.predict import predict_trajectory

    recs = pq.read_table(cal_dataset.layout.recordings, columns=["recording_id", "building"]).to_pylist()
    recording = next(str(r["recording_id"]) for r in recs if r["building"] == VAL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CalibrationWarning)
        result = make_costmap(cal_dataset.layout.root, recording, tmp_path / "map", model_run=cal_run,
                              variant="fc-RDF", device="cpu")
    clf = load_classifier(cal_run, "fc-RDF", device="cpu", building=VAL)
    expected = predict_trajectory(cal_dataset.layout, load_trajectory(cal_dataset.layout, recording), clf)
    np.testing.assert_allclose(result.p_go, expected, atol=1e-6)
