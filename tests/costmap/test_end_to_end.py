"""`gonogo-map costmap` end to end with a real (tiny) trained run: GAN, Gen^-1 and the fc-RDF layer trained by
`gonogo-train` on a factory dataset, then the costmap, its replay, a plan and a rebuild that is skipped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from costmap.cli import app
from costmap.mapio import read_map_server
from costmap.replay import frame_count
from costmap.store import load_map
from pipeline.dataset.images import load_frame_image
from pipeline.dataset.manifest import read_recordings
from tests.factories import FactoryDataset
from tests.training.gonet_fixtures import TEST_BUILDING, TINY, make_sets_dataset, second_seed_run

pytestmark = pytest.mark.slow
runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[FactoryDataset, Path]:
    from training.cli import app as train_app

    root = tmp_path_factory.mktemp("e2e")
    ds = make_sets_dataset(root / "ds", frames_per_recording=48)
    sets: list[str] = []
    for item in [*TINY, "fc.subsets=RDF"]:
        sets += ["--set", item]
    for command in ("gan", "invgen", "fc"):
        result = runner.invoke(train_app, [command, "--dataset", str(ds.layout.root), "--out", str(root / "run"),
                                           "--profile", "cpu", *sets])
        assert result.exit_code == 0, result.output
    return ds, root / "run"


def test_costmap_from_a_trained_run_writes_every_output(trained: tuple[FactoryDataset, Path], tmp_path: Path) -> None:
    ds, run = trained
    rec = next(r for r in read_recordings(ds.layout).to_pylist() if r["building"] == TEST_BUILDING)
    out = tmp_path / "map"
    ambiguous = runner.invoke(app, ["costmap", "--model", str(run), "--dataset", str(ds.layout.root),
                                    "--recording", rec["name"], "--out", str(out)])
    assert ambiguous.exit_code == 1 and "the name matches several recordings" in ambiguous.stderr
    args = ["costmap", "--model", str(run), "--dataset", str(ds.layout.root), "--recording", rec["recording_id"],
            "--out", str(out), "--replay", "--replay-every", "8", "--chunk-size", "20", "--batch-size", "8",
            "--device", "cpu"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert f"recording {rec['name']} ({rec['recording_id']}, {TEST_BUILDING}): 48 frames" in result.output
    stored = load_map(out)
    assert stored.source.variant == "fc-RDF" and stored.source.recording_name == rec["name"]
    assert len(stored.p_go) == 48 and np.all((stored.p_go >= 0) & (stored.p_go <= 1))
    ros = read_map_server(out / "costmap.yaml")  # loads as map_server would
    assert ros.data.shape == stored.costmap.costs.shape and ros.geometry == stored.costmap.geometry
    assert ((ros.data == 100) == stored.costmap.lethal).all()
    assert frame_count(out / "replay.gif") == 6  # 48 frames, every 8th
    assert (out / "costmap.png").exists()
    if "plan first -> goal pose: none (" in result.output:  # a tiny model may block the driven corridor
        assert "no free route" in result.output or "lies in" in result.output
        assert not (out / "path.csv").exists()
    else:
        assert (out / "path.csv").exists() and (out / "plan.png").exists()

    # the streamed chunks give the same scores as one batch through the loader's own API
    from training.inference import load_classifier

    images = np.stack([load_frame_image(ds.layout, p) for p in stored_paths(ds, rec["recording_id"])])
    direct = load_classifier(run, "fc-RDF", device="cpu").predict_go(images, batch_size=48)
    assert np.allclose(direct, stored.p_go, atol=1e-5)

    again = runner.invoke(app, args)
    assert again.exit_code == 0 and "up to date" in again.output
    rows, cols = np.nonzero(stored.costmap.costs == 0)
    fx, fy = stored.costmap.geometry.cell_to_world(rows, cols)
    d0 = np.hypot(fx - stored.trajectory.x[0], fy - stored.trajectory.y[0])
    start, goal = int(np.argmin(d0)), int(np.argmax(d0))  # free cells: near the first pose, farthest from it
    planned = runner.invoke(app, ["plan", "--map", str(out), "--start", f"{fx[start]},{fy[start]}",
                                  "--goal", f"{fx[goal]},{fy[goal]}", "--allow-unknown"])
    assert planned.exit_code == 0, planned.output
    assert "path length" in planned.output and (out / "plan.png").exists()


def test_two_runs_give_the_costmap_of_their_seed_ensemble(trained: tuple[FactoryDataset, Path],
                                                          tmp_path: Path) -> None:
    from training.inference import load_ensemble

    ds, run = trained
    second = second_seed_run(run, tmp_path / "run-s1")
    rec = next(r for r in read_recordings(ds.layout).to_pylist() if r["building"] == TEST_BUILDING)
    out = tmp_path / "map"
    args = ["costmap", "--model", str(run), "--model", str(second), "--dataset", str(ds.layout.root),
            "--recording", rec["recording_id"], "--out", str(out), "--device", "cpu"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    stored = load_map(out)
    assert stored.source.variant == "ens-fc-RDF" and stored.source.model_run == str(run.resolve())
    assert stored.source.ensemble_runs == (str(run.resolve()), str(second.resolve()))
    images = np.stack([load_frame_image(ds.layout, p) for p in stored_paths(ds, rec["recording_id"])])
    want = load_ensemble([run, second], "fc-RDF", device="cpu").predict_go(images, batch_size=48)
    assert np.allclose(want, stored.p_go, atol=1e-5)
    assert runner.invoke(app, args).output.count("up to date") == 1  # the same runs: nothing to redo
    one = runner.invoke(app, args[:3] + args[5:])  # one run of the two: another model, rebuilt
    assert one.exit_code == 0 and "up to date" not in one.output and load_map(out).source.ensemble_runs is None
    unsup = runner.invoke(app, [*args, "--variant", "unsup-RD"])
    assert unsup.exit_code == 1 and "only uncalibrated fc-* variants are ensembled" in unsup.stderr


def stored_paths(ds: FactoryDataset, recording_id: str) -> list[str]:
    from costmap.make import load_trajectory

    return list(load_trajectory(ds.layout, recording_id).image_path)
