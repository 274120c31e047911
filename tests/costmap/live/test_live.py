"""`gonogo-map live` with a real (tiny) trained run, exported to ONNX, over real bags and MCAP files: it samples and
crops as ingest does, writes a map folder, predictions with latency and a Foxglove MCAP, follows a file another
process is writing, stops cleanly on a cut file, refuses a camera the model was not trained on, and calibrates a
calibrated variant online."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from costmap.cli import app
from costmap.live.folder import LiveRequest, live_to_folder
from costmap.live.messages import LivePrediction
from costmap.mapio import read_map_server
from costmap.store import load_map
from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import make_split
from pipeline.dataset.images import load_frame_image
from pipeline.dataset.manifest import read_frames
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout, LiveLayout
from schemas.model_contract import ContractError
from tests.factories import make_dataset
from tests.logfixtures import FixtureTruth, truncate, write_log
from tests.training.gonet_fixtures import TINY, make_sets_dataset, second_seed_run

pytestmark = pytest.mark.slow
runner = CliRunner()
ROOT = Path(__file__).resolve().parents[3]


def _train(dataset: Path, out: Path, *extra: str) -> Path:
    from training.cli import app as train_app

    sets: list[str] = []
    for item in [*TINY, "fc.subsets=RDF", *extra]:
        sets += ["--set", item]
    for command in ("gan", "invgen", "fc"):
        result = runner.invoke(train_app, [command, "--dataset", str(dataset), "--out", str(out), "--profile", "cpu",
                                           *sets])
        assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A tiny run (theta-s-1280 front lens at 3 fps, 32 px) and its fc-RDF exported to ONNX."""
    from training.export import export_variant

    root = tmp_path_factory.mktemp("live-model")
    ds = make_sets_dataset(root / "ds", frames_per_recording=48)
    run = _train(ds.layout.root, root / "run")
    onnx = root / "fc-RDF.onnx"
    export_variant(run, "fc-RDF", "onnx", onnx)
    return run, onnx


def _log(path: Path, fmt: str = "rosbag1", **kw: object) -> FixtureTruth:
    return write_log(path, fmt, n_frames=int(kw.pop("n_frames", 120)), fps=15.0,  # type: ignore[call-overload]
                     yaw_rate_profile=lambda t: 0.2, **kw)


def _live(src: Path, model_path: Path, out: Path, *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, ["live", str(src), "--model", str(model_path), "--out", str(out), *args])
    return result.exit_code, result.stdout, result.stderr


def test_live_over_a_bag_samples_crops_and_scores_as_ingest_and_the_classifier(model: tuple[Path, Path],
                                                                               tmp_path: Path) -> None:
    from pipeline.cli import app as data_app
    from training.inference import load_classifier

    run, onnx = model
    truth = _log(tmp_path / "hall" / "rec.bag")
    ds = tmp_path / "ds"
    ingested = runner.invoke(data_app, ["ingest", str(truth.path), "--dataset", str(ds), "--camera", "theta-s-1280"])
    assert ingested.exit_code == 0, ingested.output
    code, out, err = _live(truth.path, onnx, tmp_path / "live", "--map-every", "2")
    assert code == 0, out + err
    assert "25 frames classified at 3.00 Hz (grid, camera 15.00 Hz)" in out and "stream ended: end" in out
    live = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    layout = DatasetLayout(ds)
    frames = read_frames(layout).to_pandas()
    frames = frames[~frames.flipped].sort_values("stamp_ns").reset_index(drop=True)
    # the ingest's samples, poses, speeds and Algorithm 1 labels
    assert live.stamp_ns.tolist() == frames.stamp_ns.tolist()
    assert np.allclose(live.x_m, frames.x_m) and np.allclose(live.y_m, frames.y_m)
    assert np.allclose(live.yaw_rad, frames.yaw_rad) and np.allclose(live.speed_mps, frames.speed_mps)
    assert live.auto_positive.tolist() == (frames.auto_label == "positive").tolist()
    # the ingest's crops, scored by the exported model as the PyTorch classifier scores the stored images
    images = np.stack([load_frame_image(layout, p) for p in frames.image_path])
    p_ref = load_classifier(run, "fc-RDF", device="cpu", precision="fp32").predict_go(images)
    assert np.max(np.abs(live.p_go.to_numpy() - p_ref)) < 1e-4
    assert (live.latency_ms > 0).all() and np.allclose(
        live.latency_ms, live.read_ms + live.crop_ms + live.classify_ms + live.map_ms)
    assert "latency per frame (read, crop, classify, map): p50" in out
    # the map folder is a costmap folder: map_server files, predictions, costmap.json
    stored = load_map(tmp_path / "live")
    assert len(stored.p_go) == 25 and stored.source.recording_name == "rec.bag"
    ros = read_map_server(tmp_path / "live" / "costmap.yaml")
    assert ros.data.shape == stored.costmap.costs.shape and ((ros.data == 100) == stored.costmap.lethal).all()
    summary = json.loads((tmp_path / "live" / "live.json").read_text())
    assert summary["frames"] == 25 and summary["map_writes"] >= 4  # every 2 s of an 8 s stream, and the end
    assert summary["latency_ms"]["p95"] >= summary["latency_ms"]["p50"] > 0


def test_live_mcap_for_foxglove_holds_predictions_images_poses_and_the_grid(model: tuple[Path, Path],
                                                                            tmp_path: Path) -> None:
    from foxglove_schemas_protobuf.Grid_pb2 import Grid
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from mcap.reader import make_reader

    run, onnx = model
    truth = _log(tmp_path / "rec.mcap", "mcap")
    code, out, err = _live(truth.path, onnx, tmp_path / "live", "--map-every", "3")
    assert code == 0, out + err
    code, out, err = _live(truth.path, run, tmp_path / "live-run", "--no-mcap")  # the run folder works the same
    assert code == 0, out + err
    by_run = pq.read_table(tmp_path / "live-run" / "live.parquet").to_pandas()
    assert not (tmp_path / "live-run" / "live.mcap").exists()
    with (tmp_path / "live" / "live.mcap").open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        assert {"foxglove.Grid", "foxglove.CompressedImage", "foxglove.PoseInFrame", "gonogo.Prediction"} <= schemas
        msgs: dict[str, list[bytes]] = {}
        for _s, channel, message in reader.iter_messages():
            msgs.setdefault(channel.topic, []).append(message.data)
    live = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    assert by_run.stamp_ns.tolist() == live.stamp_ns.tolist() and np.allclose(by_run.p_go, live.p_go, atol=1e-4)
    preds = [json.loads(m) for m in msgs["/gonogo/prediction"]]
    assert [p["p_go"] for p in preds] == live.p_go.tolist()
    assert len(msgs["/gonogo/image"]) == len(preds) == len(msgs["/gonogo/pose"])
    pose = PoseInFrame.FromString(msgs["/gonogo/pose"][-1])
    assert pose.frame_id == "odom" and abs(pose.pose.position.x - live.x_m.iloc[-1]) < 1e-9
    grid = Grid.FromString(msgs["/gonogo/costmap"][-1])  # the last one is the final costmap
    stored = load_map(tmp_path / "live")
    g = stored.costmap.geometry
    assert grid.column_count == g.width and abs(grid.cell_size.x - g.resolution) < 1e-12
    cells = np.frombuffer(grid.data, np.uint8).reshape(g.height, g.width, len(grid.fields))
    assert grid.fields[0].name == "cost" and np.array_equal(cells[..., 0], stored.costmap.costs)
    assert len(msgs["/gonogo/costmap"]) >= 3


def test_follow_reads_an_mcap_while_another_process_writes_it(model: tuple[Path, Path], tmp_path: Path) -> None:
    _, onnx = model
    path = tmp_path / "rec" / "recording.mcap"
    writer = subprocess.Popen([sys.executable, "-m", "tests.costmap.live.slow_writer", str(path), "105", "0.03"],
                              cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    first: list[float] = []

    def on_prediction(p: LivePrediction) -> None:
        if not first:
            first.append(time.time())

    try:
        summary, _ = live_to_folder(LiveRequest(source=path, model=onnx, out=tmp_path / "live", follow=True,
                                                idle_s=8.0), on_prediction=on_prediction)
    finally:
        assert writer.wait(timeout=120) == 0
    done = float(Path(f"{path}.done").read_text())
    assert summary.ended == "footer" and summary.camera_messages == 105
    assert first and first[0] < done  # it classified frames while the file was still being written
    again, _ = live_to_folder(LiveRequest(source=path, model=onnx, out=tmp_path / "again"))
    followed = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    finished = pq.read_table(tmp_path / "again" / "live.parquet").to_pandas()
    assert again.frames == summary.frames > 0
    assert followed.stamp_ns.tolist() == finished.stamp_ns.tolist()
    assert np.allclose(followed.p_go, finished.p_go)


def test_a_cut_stream_stops_cleanly_with_what_it_has(model: tuple[Path, Path], tmp_path: Path) -> None:
    _, onnx = model
    truth = _log(tmp_path / "rec.mcap", "mcap", mcap_chunk_size=96_000)
    truncate(truth.path, 0.6)
    code, out, err = _live(truth.path, onnx, tmp_path / "live")
    assert code == 0, out + err
    assert "stream ended: truncated" in out and "warning: " in out and "stopped inside a record" in out
    live = pq.read_table(tmp_path / "live" / "live.parquet")
    assert 0 < live.num_rows < 25
    assert load_map(tmp_path / "live").p_go.shape[0] == live.num_rows
    bag = _log(tmp_path / "cut" / "rec.bag")
    truncate(bag.path, 0.5)  # the bag's index is gone: the ingest's reader salvages its chunks
    code, out, err = _live(bag.path, onnx, tmp_path / "live-bag")
    assert code == 0, out + err
    assert "stream ended: salvaged" in out and 0 < pq.read_table(tmp_path / "live-bag" / "live.parquet").num_rows < 25


def test_a_camera_the_model_was_not_trained_on_is_refused(model: tuple[Path, Path], tmp_path: Path) -> None:
    run, onnx = model
    truth = _log(tmp_path / "wide.mcap", "mcap", n_frames=4, width=1920, height=1080)
    code, _, err = _live(truth.path, onnx, tmp_path / "live")
    assert code == 1
    assert err.startswith(f"error: {truth.path.name}: its 1920x1080 camera frames do not match the model's input "
                          "contract: theta-s-1280 1280x720 front lens -> 128 px (key ")
    assert "frames are 1920x1080 but theta-s-1280 expects 1280x720" in err and "run a model trained on" in err
    assert not [p.name for p in (tmp_path / "live").iterdir()]  # nothing half-written stays behind
    with pytest.raises(ContractError, match="do not match the model's input contract"):
        live_to_folder(LiveRequest(source=truth.path, model=run, out=tmp_path / "live-run"))


def test_two_run_folders_run_live_as_their_seed_ensemble(model: tuple[Path, Path], tmp_path: Path) -> None:
    from training.inference import load_classifier, load_ensemble

    run, onnx = model
    second = second_seed_run(run, tmp_path / "run-s1")
    truth = _log(tmp_path / "rec.mcap", "mcap", n_frames=60)
    result = CliRunner().invoke(app, ["live", str(truth.path), "--model", str(run), "--model", str(second),
                                      "--out", str(tmp_path / "live"), "--no-mcap"])
    assert result.exit_code == 0, result.stdout + result.stderr
    live = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    stored = load_map(tmp_path / "live")
    assert stored.source.variant == f"{run.name}+1/ens-fc-RDF"
    assert stored.source.ensemble_runs == (str(run.resolve()), str(second.resolve()))
    # the live crops, scored again by the ensemble and by each run: the ensemble is the mean logit, not one run
    from costmap.live.model import load_live_model

    one = load_live_model(run)
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (6, 3, one.contract.image_size, one.contract.image_size), dtype=np.uint8)
    ens = load_live_model(run, ensemble=[second]).predict(images)
    ref = load_ensemble([run, second], "fc-RDF", device="cpu").predict_go(images.transpose(0, 2, 3, 1))
    assert np.allclose(ens, ref, atol=1e-5)
    p1 = load_classifier(run, "fc-RDF", device="cpu").predict_go(images.transpose(0, 2, 3, 1))
    assert not np.allclose(ens, p1, atol=1e-4) and len(live) == 13
    refused = CliRunner().invoke(app, ["live", str(truth.path), "--model", str(onnx), "--model", str(second),
                                       "--out", str(tmp_path / "live2")])
    assert refused.exit_code == 1 and "a seed ensemble is made of training run folders" in refused.stderr


def test_a_calibrated_variant_calibrates_online_from_the_auto_positives_it_sees(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("alpha", "beta", "gamma", "delta"), recordings_per_building=2,
                      frames_per_recording=96)
    make_split(ds.layout, ["delta"], val_buildings=["gamma"], seed=0, positives=12, negatives=12)
    LabelStore(ds.layout.labels_db).add_many(
        [(fid, "go" if trav else "no_go") for fid, trav in sorted(ds.truth.items())], "truth")
    materialise_sets(ds.layout)
    run = _train(ds.layout.root, tmp_path / "run", "calibration=features")
    truth = _log(tmp_path / "rec.bag")
    code, out, err = _live(truth.path, run, tmp_path / "live", "--calibration-frames", "10")
    assert code == 0, out + err
    assert "calibrated on this building: features on 10 auto-positive frames seen live" in err
    live = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    first = int(np.argmax(live.calibrated.to_numpy()))
    # the 10th auto-positive (frame 14: Algorithm 1's window reaches 3 samples ahead) completes it
    assert live.calibrated.any() and not live.calibrated.iloc[:first].any() and live.calibrated.iloc[first:].all()
    assert int(live.auto_positive.iloc[:first].sum()) >= 9
    assert "calibration: features on 10 auto-positive frames seen live" in out
    layout = LiveLayout(tmp_path / "live")
    assert json.loads(layout.live_json.read_text())["calibration"].startswith("features on 10")


@pytest.mark.parametrize(("name", "content"), [("notes.mcap", b"hello\n"), ("empty.mcap", b"")])
def test_a_source_too_short_to_be_a_log_is_an_error_and_nothing_is_said_written(
        model: tuple[Path, Path], tmp_path: Path, name: str, content: bytes) -> None:
    _, onnx = model
    src = tmp_path / name
    src.write_bytes(content)
    out = tmp_path / "live"
    code, stdout, err = _live(src, onnx, out)
    assert code == 1, stdout + err
    assert err.startswith(f"error: {src}: no camera message in it ({len(content)} bytes, stream ended: ")
    assert "); too short or not a log; pass a recorded log" in err
    assert "wrote" not in stdout and not (out / "costmap.yaml").exists()


def test_wrote_names_only_the_files_that_exist(model: tuple[Path, Path], tmp_path: Path) -> None:
    _, onnx = model
    truth = _log(tmp_path / "rec.mcap", "mcap", n_frames=60)
    code, stdout, err = _live(truth.path, onnx, tmp_path / "live", "--no-mcap")
    assert code == 0, stdout + err
    (wrote,) = [line for line in stdout.splitlines() if line.startswith("wrote ")]
    names = wrote.removeprefix("wrote ").split(" in ")[0].split(", ")
    assert names and all((tmp_path / "live" / n).is_file() for n in names) and "live.mcap" not in names
@pytest.mark.parametrize("fmt,name", [("rosbag1", "rec.bag"), ("mcap", "rec.mcap")])
def test_live_draws_in_the_map_frame_from_the_streams_tf(model: tuple[Path, Path], tmp_path: Path, fmt: str,
                                                         name: str) -> None:
    """A log with /tf map -> odom: live poses are the ingest's map-frame poses, the folder says map frame."""
    from pipeline.cli import app as data_app

    _run, onnx = model
    truth = _log(tmp_path / "hall" / name, fmt, localisation=lambda t: (3.0 + 0.02 * t, -2.0, 0.4))
    ds = tmp_path / "ds"
    ingested = runner.invoke(data_app, ["ingest", str(truth.path), "--dataset", str(ds), "--camera", "theta-s-1280"])
    assert ingested.exit_code == 0, ingested.output
    code, out, err = _live(truth.path, onnx, tmp_path / "live")
    assert code == 0, out + err
    assert "poses: map frame from tf (/tf map -> odom)" in out
    live = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    frames = read_frames(DatasetLayout(ds)).to_pandas()
    frames = frames[~frames.flipped].sort_values("stamp_ns").reset_index(drop=True)
    assert live.stamp_ns.tolist() == frames.stamp_ns.tolist()
    # live holds the latest correction where the ingest interpolates to the next: at most 0.2 s of 0.02 m/s apart
    assert np.allclose(live.x_m, frames.map_x_m, atol=5e-3) and np.allclose(live.y_m, frames.map_y_m, atol=5e-3)
    stored = load_map(tmp_path / "live")
    assert stored.source.pose_frame == "map" and stored.source.pose_source == "tf"


@pytest.mark.parametrize("fmt,name", [("rosbag1", "rec.bag"), ("mcap", "rec.mcap")])
def test_live_draws_in_the_map_frame_from_amcl_pose_and_dead_reckons_unsure_frames(model: tuple[Path, Path],
                                                                                 tmp_path: Path, fmt: str,
                                                                                 name: str) -> None:
    """A log with /amcl_pose only: live's map poses are the ingest's (amcl); frames the localiser reported unsure
    of are placed by odometry from the last sure pose and counted; --pose-source chooses."""
    from pipeline.cli import app as data_app

    _run, onnx = model
    unsure = (3.0, 4.5)  # seconds (of the fixture's clock) where /amcl_pose reports a std of 0.3 m
    truth = _log(tmp_path / "hall" / name, fmt, localisation=lambda t: (3.0 + 0.02 * t, -2.0, 0.4),
                 loc_topics=("amcl",), loc_std=lambda t: 0.3 if unsure[0] <= t < unsure[1] else 0.03)
    ds = tmp_path / "ds"
    ingested = runner.invoke(data_app, ["ingest", str(truth.path), "--dataset", str(ds), "--camera", "theta-s-1280"])
    assert ingested.exit_code == 0 and "poses amcl" in ingested.output, ingested.output
    code, out, err = _live(truth.path, onnx, tmp_path / "live", "--no-mcap")
    assert code == 0, out + err
    live = pq.read_table(tmp_path / "live" / "live.parquet").to_pandas()
    frames = read_frames(DatasetLayout(ds)).to_pandas()
    frames = frames[~frames.flipped].sort_values("stamp_ns").reset_index(drop=True)
    assert live.stamp_ns.tolist() == frames.stamp_ns.tolist()
    unsure_frames = frames.map_std_m.to_numpy() > 0.10
    n = int(unsure_frames.sum())
    assert 0 < n < len(frames)
    assert (f"poses: map frame from amcl (/amcl_pose); {n} frames localised with a std over 0.1 m: {n} placed by "
            "odometry from the last sure pose") in out
    sure = ~unsure_frames
    assert np.allclose(live.x_m[sure], frames.map_x_m[sure], atol=5e-3)
    assert np.allclose(live.y_m[sure], frames.map_y_m[sure], atol=5e-3)
    # the fixture's correction drifts 0.02 m/s: held for the 1.5 s unsure, it stays within 0.03 m of the estimate
    dr = np.hypot(live.x_m - frames.map_x_m, live.y_m - frames.map_y_m)[unsure_frames]
    assert dr.max() < 0.035 and dr.max() > 5e-3
    stored = load_map(tmp_path / "live")
    assert stored.source.pose_frame == "map" and stored.source.pose_source == "amcl"
    # the user's choice: odometry poses, and a source the stream lacks falls back to odometry and says why
    code, out, err = _live(truth.path, onnx, tmp_path / "odom", "--no-mcap", "--pose-source", "odometry")
    assert code == 0 and "poses: odometry frame (--pose-source odometry)" in out, out + err
    code, out, err = _live(truth.path, onnx, tmp_path / "tf", "--no-mcap", "--pose-source", "tf")
    assert code == 0 and "poses: odometry frame (no map -> odom on /tf before the first frame)" in out, out + err
    code, out, err = _live(truth.path, onnx, tmp_path / "bad", "--pose-source", "gps")
    assert code == 2 and "gps" in err
