"""Re-running ingest: up to date, parameter changes keep frame ids, changed content replaces the recording."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from pipeline.dataset.manifest import read_frames
from schemas.layout import DatasetLayout
from tests.logfixtures import copy_log, write_log
from tests.pipeline.ingest.conftest import frames_of, image_of, recordings_of, run_ingest


def _snapshot(dataset: Path) -> dict[str, int]:
    return {str(p.relative_to(dataset)): p.stat().st_mtime_ns for p in dataset.rglob("*") if p.is_file()}


def test_ingest_rerun_changes_nothing(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=45, width=160, height=120)
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", tmp_path / "ds").exit_code == 0
    before = _snapshot(tmp_path / "ds")
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0 and "up to date: 10 frames" in res.stdout, res.output
    after = _snapshot(tmp_path / "ds")
    after.pop(".ingest.lock", None)
    before.pop(".ingest.lock", None)
    assert after == before


def test_ingest_moved_file_keeps_its_recording(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=30, width=160, height=120)
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", tmp_path / "ds").exit_code == 0
    (rid,) = {r["recording_id"] for r in recordings_of(tmp_path / "ds")}
    (tmp_path / "moved").mkdir()
    shutil.move(tmp_path / "alpha" / "a.bag", tmp_path / "moved" / "a.bag")
    res = run_ingest(tmp_path / "moved" / "a.bag", "--dataset", tmp_path / "ds", "--building", "alpha")
    assert res.exit_code == 0 and "up to date" in res.stdout, res.output
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["recording_id"] == rid and rec["path"].endswith("moved/a.bag")


def test_ingest_param_change_replaces_rows_and_keeps_frame_ids(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=90, width=160, height=120)
    ds = tmp_path / "ds"
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds).exit_code == 0
    first = {r["frame_id"]: r for r in frames_of(ds, flipped=None)}
    images = {p: p.stat().st_mtime_ns for p in (ds / "images").rglob("*.png")}
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--v-th", "0.6", "--past", "1", "--future", "1")
    assert res.exit_code == 0 and "relabelled" in res.stdout, res.output
    assert {p: p.stat().st_mtime_ns for p in (ds / "images").rglob("*.png")} == images  # nothing decoded again
    second = {r["frame_id"]: r for r in frames_of(ds, flipped=None)}
    assert second.keys() == first.keys()
    assert any(first[k]["auto_label"] != second[k]["auto_label"] for k in first)  # relabelled, same ids
    (rec,) = recordings_of(ds)
    assert (rec["v_th"], rec["past"], rec["future"]) == (0.6, 1, 1)
    # the same labels as a full ingest with those parameters would give
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", tmp_path / "fresh", "--v-th", "0.6", "--past", "1",
                      "--future", "1").exit_code == 0
    fresh = {r["frame_id"]: r for r in frames_of(tmp_path / "fresh", flipped=None)}
    assert {k: r["auto_label"] for k, r in fresh.items()} == {k: r["auto_label"] for k, r in second.items()}
    assert {k: r["speed_mps"] for k, r in fresh.items()} == {k: r["speed_mps"] for k, r in second.items()}
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--image-size", "64")
    assert res.exit_code == 0 and "ingested" in res.stdout, res.output
    rows = frames_of(ds)
    assert {r["frame_id"] for r in frames_of(ds, flipped=None)} == first.keys()
    assert image_of(ds, rows[0]).shape == (64, 64, 3)
    # other crop parameters write other files (a killed re-ingest can never replace the pixels under the old
    # manifest); the files of the old crop are gone once the new part is in place
    assert {r["image_path"] for r in rows}.isdisjoint({r["image_path"] for r in first.values()})
    assert not any((ds / r["image_path"]).exists() for r in first.values())
    # a different fps samples other frames: the old images it no longer references are removed
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--fps", "1").exit_code == 0
    rows = frames_of(ds)
    pngs = sorted(p.name for p in (ds / "images" / rec["recording_id"]).glob("*.png"))
    assert pngs == sorted(Path(r["image_path"]).name for r in rows) and len(rows) == 7


def test_ingest_changed_content_replaces_the_recording(tmp_path: Path) -> None:
    src = tmp_path / "alpha" / "a.bag"
    write_log(src, "rosbag1", n_frames=30, width=160, height=120)
    other = write_log(tmp_path / "tmp" / "b.bag", "rosbag1", n_frames=45, width=160, height=120, seed=3,
                      t0_ns=1_800_000_000_000_000_000)
    ds = tmp_path / "ds"
    write_log(tmp_path / "alpha" / "keep.bag", "rosbag1", n_frames=20, width=160, height=120,
              t0_ns=1_600_000_000 * 10**9)
    assert run_ingest(src, tmp_path / "alpha" / "keep.bag", "--dataset", ds).exit_code == 0
    old = {r["name"]: r["recording_id"] for r in recordings_of(ds)}
    src.unlink()
    copy_log(other.path, src)
    res = run_ingest(src, "--dataset", ds)
    assert res.exit_code == 0, res.output
    assert "replaced recording" in res.stderr
    recs = {r["name"]: r["recording_id"] for r in recordings_of(ds)}
    assert recs["keep.bag"] == old["keep.bag"] and recs["a.bag"] != old["a.bag"]
    layout = DatasetLayout(ds)
    assert not layout.frames_part(old["a.bag"]).exists() and not layout.images_dir(old["a.bag"]).exists()
    assert set(read_frames(layout).column("recording_id").to_pylist()) == set(recs.values())


def test_ingest_copy_of_an_ingested_log_is_the_same_recording(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=30, width=160, height=120)
    shutil.copy(tmp_path / "alpha" / "a.bag", tmp_path / "alpha" / "copy.bag")
    res = run_ingest(tmp_path / "alpha" / "a.bag", tmp_path / "alpha" / "copy.bag", "--dataset", tmp_path / "ds")
    assert res.exit_code == 0, res.output
    assert "copy.bag: up to date" in res.stdout and "same content as" in res.stderr
    (rec,) = recordings_of(tmp_path / "ds")
    assert rec["name"] == "a.bag"



def test_ingest_hand_labels_survive_a_reingest_with_other_parameters(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from pipeline.cli import app

    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=60, width=160, height=120)
    ds = tmp_path / "ds"
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds).exit_code == 0
    ids = [r["frame_id"] for r in frames_of(ds)][:6]
    labels = tmp_path / "labels.csv"
    labels.write_text("frame_id,label\n" + "".join(f"{f},{'go' if k % 2 else 'no_go'}\n" for k, f in enumerate(ids)))
    runner = CliRunner(env={"COLUMNS": "200"})
    res = runner.invoke(app, ["labels", "import", str(labels), "--dataset", str(ds), "--annotator", "ann"])
    assert res.exit_code == 0, res.output
    for extra in (["--v-th", "0.55"], ["--image-size", "96", "--past", "2"]):
        assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, *extra).exit_code == 0
    out = tmp_path / "export.csv"
    res = runner.invoke(app, ["labels", "export", "--dataset", str(ds), "--out", str(out)])
    assert res.exit_code == 0, res.output
    with out.open(newline="") as fh:
        exported = {row["frame_id"] for row in csv.DictReader(fh)}
    assert exported == set(ids)
    assert exported <= {r["frame_id"] for r in frames_of(ds)}  # every label still names a frame


def test_ingest_dry_run_writes_nothing_and_says_what_would_happen(tmp_path: Path) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=45, width=160, height=120)
    ds = tmp_path / "ds"
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--dry-run")
    assert res.exit_code == 0, res.output
    want = "would ingest: about 10 frames from /camera/image_raw/compressed, motion /odom, time base header"
    assert want in res.stdout
    assert not ds.exists()
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds).exit_code == 0
    assert recordings_of(ds)[0]["frames"] == 10  # the estimate is what a real run writes
    before = _snapshot(ds)
    assert "up to date" in run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--dry-run").stdout
    assert "would relabel" in run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--dry-run",
                                         "--v-th", "0.5").stdout
    assert "would ingest" in run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", ds, "--dry-run",
                                        "--image-size", "64").stdout
    assert _snapshot(ds) == before



@pytest.mark.parametrize(("hz", "n"), [(2.5, 50), (5.0, 90), (15.0, 301), (30.0, 400)])
def test_ingest_dry_run_estimate_agrees_with_the_real_run(tmp_path: Path, hz: float, n: int) -> None:
    write_log(tmp_path / "alpha" / "a.bag", "rosbag1", n_frames=n, fps=hz, width=160, height=120)
    res = run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", tmp_path / "ds", "--dry-run")
    assert res.exit_code == 0, res.output
    estimate = int(res.stdout.split("about ")[1].split()[0])
    assert run_ingest(tmp_path / "alpha" / "a.bag", "--dataset", tmp_path / "ds").exit_code == 0
    assert recordings_of(tmp_path / "ds")[0]["frames"] == estimate
