"""`gonogo-train sweep --folds K`: every building scored by the one fold that never saw it; Table IV over them."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pipeline.labels.store import LabelStore
from tests.factories import make_dataset
from tests.training.gonet_fixtures import TINY
from training.cli import app
from training.fold_sweep import FoldSweepOptions, jobs_threads

BUILDINGS = ("alpha", "beta", "gamma", "delta")


def _sweep_args(tmp_path: Path, out: Path, *, subsets: str, seeds: str = "0") -> list[str]:
    """A labelled 4-building dataset and the arguments of a 2-fold tiny sweep over it."""
    ds = make_dataset(tmp_path / "ds", buildings=BUILDINGS, recordings_per_building=2, frames_per_recording=72)
    LabelStore(ds.layout.labels_db).add_many([(f, "go" if t else "no_go") for f, t in sorted(ds.truth.items())],
                                             "truth")
    args = ["sweep", "--dataset", str(ds.layout.root), "--out", str(out), "--profile", "cpu",
            "--seeds", seeds, "--folds", "2", "--positives", "10", "--negatives", "10"]
    for item in [*TINY, f"fc.subsets={subsets}", "eval.unsup_subsets=RD"]:
        args += ["--set", item]
    return args


def test_a_fold_sweep_scores_each_building_once_and_writes_the_spread_over_buildings(tmp_path: Path) -> None:
    out = tmp_path / "cv"
    args = _sweep_args(tmp_path, out, subsets="F,RDF", seeds="0,1")
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["kind"] == "folds" and len(doc["folds"]) == 2
    assert sorted(b for f in doc["folds"] for b in f["test"]) == sorted(BUILDINGS)
    assert all(r["status"] == "done" for r in doc["runs"].values()) and len(doc["runs"]) == 4
    table = pq.read_table(out / "table4.parquet").to_pylist()
    for seed in (0, 1):
        test_rows = [r for r in table if r["split"] == "test" and r["rule"] == "own" and r["variant"] == "fc-RDF"
                     and r["seed"] == seed]
        assert sorted(r["building"] for r in test_rows) == sorted(BUILDINGS)  # each building once a seed
        for r in test_rows:  # scored by the fold that held it out
            fold = doc["folds"][r["fold"]]
            assert r["building"] in fold["test"] and r["building"] not in fold["train"]
    assert {r["rule"] for r in table if r["variant"] == "fc-RDF"} >= {"own", "p05", "p05-down", "modes"}
    # every GONet row counts the NO GO encounters its figure rests on; the ensemble's are its seeds'
    gonet = [r for r in table if r["variant"] in ("fc-RDF", "unsup-RD", "ens-fc-RDF")]
    assert all(1 <= r["no_go_encounters"] <= r["n_no_go"] for r in gonet if r["n_no_go"])
    single = {(r["fold"], r["building"], r["split"]): r["no_go_encounters"] for r in gonet if r["seed"] == 0}
    assert all(single[(r["fold"], r["building"], r["split"])] == r["no_go_encounters"]
               for r in gonet if r["seed"] != 0)
    for r in table:  # both classes counted; the balanced accuracy is the mean of the two recalls
        assert r["n_go"] + r["n_no_go"] == r["n"]
        both = r["n_go"] > 0 and r["n_no_go"] > 0
        assert (r["balanced_accuracy"] == pytest.approx((r["recall_go"] + r["recall_no_go"]) / 2) if both
                else r["balanced_accuracy"] is None)
    # every variant's per-frame scores reproduce its per-building figures
    run = out / "fold-0" / "seed-1"
    metrics = json.loads((run / "fc-RDF" / "metrics.json").read_text())
    pred = pq.read_table(run / "fc-RDF" / "predictions.parquet").to_pylist()
    assert {r["split"] for r in pred} == {"test", "val", "calibration"}
    for b, e in metrics["per_building"].items():
        rows = [r for r in pred if r["building"] == b and r["split"] == e["split"]]
        assert len(rows) == e["n"]
        assert sum((r["score"] >= 0) == r["go"] for r in rows) / len(rows) == pytest.approx(e["accuracy"])
    assert all(r["go"] is None for r in pred if r["split"] == "calibration")
    # the seed ensemble: one row per building and rule, from the two seeds' predictions
    ens = [r for r in table if r["variant"] == "ens-fc-RDF" and r["split"] == "test" and r["rule"] == "own"]
    assert sorted(r["building"] for r in ens) == sorted(BUILDINGS) and {r["seed"] for r in ens} == {-1}
    unsup = [r for r in table if r["variant"] == "ens-unsup-RD" and r["split"] == "test"]
    assert sorted(r["building"] for r in unsup if r["rule"] == "own") == sorted(BUILDINGS)
    assert {r["rule"] for r in unsup} == {"own", "p01", "p05", "p10", "p01-down", "p05-down", "p10-down", "modes"}
    # an unsupervised variant gets the label-free cuts on -A too, from its building's calibration part
    assert {r["rule"] for r in table if r["variant"] == "unsup-RD" and r["seed"] == 0} >= {"own", "p05", "modes"}
    um = json.loads((run / "unsup-RD" / "metrics.json").read_text())
    upred = pq.read_table(run / "unsup-RD" / "predictions.parquet").to_pylist()
    for b, e in um["per_building"].items():
        cal = [-r["score"] for r in upred if r["building"] == b and r["split"] == "calibration" and r["auto_positive"]]
        assert e["cut_rules"]["p05"]["cut"] == pytest.approx(-float(np.percentile(cal, 95)))  # A's 95th there
        rows = [r for r in upred if r["building"] == b and r["split"] == e["split"]]
        at = sum((r["score"] >= e["cut_rules"]["p05"]["cut"]) == r["go"] for r in rows) / len(rows)
        assert at == pytest.approx(e["cut_rules"]["p05"]["accuracy"])
        assert e["cut_rules"]["p05-down"]["cut"] <= -um["threshold"] + 1e-12  # never more NO GO than a_th
    # its twin against each building's own GO views: the building's own a_th is the 95th percentile of A_own over
    # its calibration auto-positives, the same rule as p05, and the predictions reproduce its figures
    om = json.loads((run / "unsup-RD-own" / "metrics.json").read_text())
    opred = pq.read_table(run / "unsup-RD-own" / "predictions.parquet").to_pylist()
    assert om["maps"] == "own" and "own GO views" in om["features"]
    for b, e in om["per_building"].items():
        cal = [-r["score"] for r in opred if r["building"] == b and r["split"] == "calibration" and r["auto_positive"]]
        assert cal and float(np.mean(cal)) == pytest.approx(1.0, abs=0.1)  # a GO view of the building: about 1
        if e["split"] == "test":
            assert om["building_thresholds"][b] == pytest.approx(float(np.percentile(cal, 95)))
        assert e["cut_rules"]["p05"]["cut"] == pytest.approx(-float(np.percentile(cal, 95)))
        rows = [r for r in opred if r["building"] == b and r["split"] == e["split"]]
        own_th = float(np.percentile(cal, 95))
        assert sum((-r["score"] < own_th) == r["go"] for r in rows) / len(rows) == pytest.approx(e["accuracy"])
    assert "unsup-RD-own" in (run / "unsup-RD-own" / "README.md").read_text()
    ens_own = [r for r in table if r["variant"] == "ens-unsup-RD-own" and r["split"] == "test" and r["rule"] == "own"]
    assert sorted(r["building"] for r in ens_own) == sorted(BUILDINGS)
    # the trivial reconstructors per building too, and their twins against the building's own GO views
    for v in ("recon-pca", "recon-pca-own", "recon-mean-own"):
        rows = [r for r in table if r["variant"] == v and r["split"] == "test" and r["seed"] == 0]
        assert sorted(r["building"] for r in rows if r["rule"] == "own") == sorted(BUILDINGS), v
        assert {r["rule"] for r in rows} >= {"own", "p05", "modes"}
    rm = json.loads((run / "recon-pca-own" / "metrics.json").read_text())
    assert rm["maps"] == "own" and set(rm["building_thresholds"]) == set(doc["folds"][0]["test"])
    # the trivial baseline beside GONet in every fold and seed run, each test building on its own
    trivial = [r for r in table if r["variant"] == "trivial" and r["split"] == "test"]
    assert sorted((r["seed"], r["building"]) for r in trivial) == sorted((s, b) for s in (0, 1) for b in BUILDINGS)
    assert {r["rule"] for r in trivial} == {"own"}
    tm = json.loads((run / "trivial" / "metrics.json").read_text())
    assert sum(e["n"] for e in tm["per_building"].values()) == tm["n_test"]
    assert "trivial baseline: accuracy" in result.output
    md = (out / "table4.md").read_text()
    assert md.startswith("# Table IV over held-out buildings (2 folds, seeds 0, 1)")
    assert "| Accuracy | Balanced accuracy | AUROC |" in md
    assert "| `fc-RDF` | own | 8 |" in md and "| `ens-fc-RDF` | own | 4 |" in md and "## Per building (test)" in md
    assert "| NO GO encounters |" in md
    assert "fc-RDF" in result.output and "2 folds, over held-out test buildings" in result.output
    figure = out / "figures" / "buildings.png"  # the picture of every held-out building
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {figure}" in result.output
    again = CliRunner().invoke(app, args)  # resumable: nothing trained again
    assert again.exit_code == 0, again.output
    assert again.output.count("finished earlier with this config and these sets: skipped") == 4
    assert "trivial baseline" not in again.output  # its figures are there: not trained again


def test_calibrations_refit_only_the_fc_layers_on_each_fold_s_backbone_and_are_chosen_with_the_cuts(
        tmp_path: Path) -> None:
    out = tmp_path / "cv"
    args = [*_sweep_args(tmp_path, out, subsets="RDF"), "--calibrations", "shift"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["calibrations"] == ["shift"]
    for fold in (0, 1):
        base, refit = out / f"fold-{fold}" / "seed-0", out / f"fold-{fold}" / "seed-0.calibration-shift"
        for stage in ("gan", "invgen"):  # the same backbone, not a second one
            assert (refit / stage / "checkpoint.pt").stat().st_ino == (base / stage / "checkpoint.pt").stat().st_ino
        assert json.loads((refit / "config.json").read_text())["config"]["calibration"] == "shift"
        assert json.loads((refit / "fc-RDF" / "metrics.json").read_text())["calibration"]
        assert doc["runs"][f"fold-{fold}/seed-0.calibration-shift"]["status"] == "done"
    assert "gan: step" not in result.output.split("seed-0.calibration-shift", 1)[1].split("fold-1/seed-0 ", 1)[0]
    table = pq.read_table(out / "table4.parquet").to_pylist()
    rules = {r["rule"] for r in table if r["variant"] == "fc-RDF"}
    assert {"own", "shift:own", "p05"} <= rules and "shift:p05" not in rules  # calibrated: no percentile cut
    assert "shift:own" in {r["rule"] for r in table if r["variant"] == "unsup-RD"}
    md = (out / "table4.md").read_text()
    assert "shift:own" in md
    again = CliRunner().invoke(app, args)  # resumable: the refits are skipped too
    assert again.exit_code == 0, again.output
    assert again.output.count("finished earlier on this backbone") == 2
    bad = CliRunner().invoke(app, [a if a != "shift" else "none" for a in args])  # the config's own calibration
    assert bad.exit_code != 0 and "the config's own calibration" in bad.output
    no_folds = CliRunner().invoke(app, ["sweep", "--dataset", str(tmp_path / "ds"), "--out", str(tmp_path / "s"),
                                        "--seeds", "0", "--calibrations", "shift"])
    assert no_folds.exit_code == 2 and "--calibrations needs --folds" in no_folds.output


def test_jobs_train_fold_runs_in_parallel_processes_into_the_same_models_and_one_record(tmp_path: Path) -> None:
    serial, parallel = tmp_path / "cv1", tmp_path / "cv2"
    args = _sweep_args(tmp_path, serial, subsets="RDF")
    one = CliRunner().invoke(app, [*args, "--set", "threads=1"])
    assert one.exit_code == 0, one.output
    args2 = [*(a if a != str(serial) else str(parallel) for a in args), "--set", "threads=1"]
    two = CliRunner().invoke(app, [*args2, "--jobs", "2"])
    assert two.exit_code == 0, two.output
    doc = json.loads((parallel / "sweep.json").read_text())
    assert sorted(doc["runs"]) == ["fold-0/seed-0", "fold-1/seed-0"]  # both processes' entries kept
    assert all(r["status"] == "done" for r in doc["runs"].values())
    assert json.loads((parallel / "fold-0" / "seed-0" / "config.json").read_text())["config"]["threads"] == 1
    # the same thread count: the same models, whichever process trained them
    key = ("variant", "rule", "building", "split")
    rows = {tuple(r[k] for k in key): r for r in pq.read_table(serial / "table4.parquet").to_pylist()}
    rows2 = {tuple(r[k] for k in key): r for r in pq.read_table(parallel / "table4.parquet").to_pylist()}
    assert rows.keys() == rows2.keys()
    for k, r in rows.items():
        assert (r["accuracy"], r["auroc"]) == (rows2[k]["accuracy"], rows2[k]["auroc"]), k
    again = CliRunner().invoke(app, [*args2, "--jobs", "2"])  # resumable in parallel too
    assert again.exit_code == 0, again.output
    assert json.loads((parallel / "sweep.json").read_text())["runs"] == doc["runs"]  # nothing trained again
    no_folds = CliRunner().invoke(app, ["sweep", "--dataset", str(tmp_path / "ds"), "--out", str(tmp_path / "s"),
                                        "--seeds", "0", "--jobs", "2"])
    assert no_folds.exit_code == 2 and "--jobs needs --folds" in no_folds.output


def test_jobs_share_the_cores_unless_the_thread_count_is_pinned(tmp_path: Path) -> None:
    base = FoldSweepOptions(run_dir=tmp_path / "cv", dataset=tmp_path / "ds", folds=2, jobs=2)
    assert jobs_threads(base, cores=8).overrides == ("threads=4",)
    assert jobs_threads(replace(base, jobs=16), cores=8).overrides == ("threads=1",)  # at least one
    pinned = replace(base, overrides=("threads=3",))
    assert jobs_threads(pinned, cores=8) == pinned
    assert jobs_threads(replace(base, jobs=1), cores=8).overrides == ()


def test_baselines_none_trains_no_baseline_and_an_unknown_one_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "cv"
    args = _sweep_args(tmp_path, out, subsets="RDF")
    bad = CliRunner().invoke(app, [*args, "--baselines", "resnet50"])
    assert bad.exit_code != 0 and "--baselines" in bad.output and "resnet50 unknown" in bad.output
    assert not (out / "sweep.json").exists()
    result = CliRunner().invoke(app, [*args, "--baselines", "none"])
    assert result.exit_code == 0, result.output
    table = pq.read_table(out / "table4.parquet").to_pylist()
    assert "trivial" not in {r["variant"] for r in table} and "fc-RDF" in {r["variant"] for r in table}
    assert not (out / "fold-0" / "seed-0" / "trivial").exists()
