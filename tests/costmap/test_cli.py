from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from costmap.build import CostmapParams, build_costmap
from costmap.cli import app
from costmap.evaluate import read_path_csv
from costmap.store import MapSource, save_map
from tests.costmap.synthetic import drive, make_building, write_truth
from tests.factories import make_dataset

runner = CliRunner()


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, tuple[float, float], tuple[float, float]]:
    root = tmp_path_factory.mktemp("cli")
    building = make_building()
    write_truth(building, root / "sim" / "hall")
    traj, p_go, _ = drive(building)
    cm = build_costmap(traj, p_go, CostmapParams())
    save_map(root / "map", cm, traj, p_go, MapSource(recording_id="r0", recording_name="rec_000.bag"))
    return root / "map", root / "sim" / "hall", (float(traj.x[0]), float(traj.y[0])), (float(traj.x[-1]),
                                                                                        float(traj.y[-1]))


def test_plan_prints_length_and_cost_and_writes_csv_and_png(scene: tuple[Path, Path, tuple, tuple]) -> None:
    map_dir, _, start, goal = scene
    result = runner.invoke(app, ["plan", "--map", str(map_dir), "--start", f"{start[0]},{start[1]}",
                                 "--goal", f"{goal[0]},{goal[1]}", "--algorithm", "dijkstra"])
    assert result.exit_code == 0, result.output
    assert "path length " in result.output and " m, cost " in result.output and "dijkstra" in result.output
    table = read_path_csv(map_dir / "path.csv")
    assert table.num_rows > 10 and (map_dir / "plan.png").read_bytes()[:4] == b"\x89PNG"


def test_plan_without_a_path_is_one_error_line_with_the_reason(scene: tuple[Path, Path, tuple, tuple]) -> None:
    map_dir, _, start, _ = scene
    result = runner.invoke(app, ["plan", "--map", str(map_dir), "--start", f"{start[0]},{start[1]}",
                                 "--goal", "500,500"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: goal (500, 500): outside the map (x ")
    assert lines[0].endswith("; pick a goal inside the map")
    bad = runner.invoke(app, ["plan", "--map", str(map_dir), "--start", "1;2", "--goal", "0,0"])
    assert bad.exit_code == 2 and "expected x,y in metres" in bad.output


def test_plan_reports_a_start_in_a_lethal_cell(scene: tuple[Path, Path, tuple, tuple]) -> None:
    map_dir, _, start, _ = scene
    import numpy as np

    from costmap.store import load_map

    stored = load_map(map_dir)
    rows, cols = np.nonzero(stored.costmap.lethal)
    x, y = stored.costmap.geometry.cell_to_world(rows[0], cols[0])
    result = runner.invoke(app, ["plan", "--map", str(map_dir), "--start", f"{float(x)},{float(y)}",
                                 "--goal", f"{start[0]},{start[1]}"])
    assert result.exit_code == 1
    assert "lies in a lethal cell (cost 254); move the start into free space" in result.stderr


def test_evaluate_prints_precision_recall_and_path_safety(scene: tuple[Path, Path, tuple, tuple]) -> None:
    map_dir, truth, start, goal = scene
    runner.invoke(app, ["plan", "--map", str(map_dir), "--start", f"{start[0]},{start[1]}",
                        "--goal", f"{goal[0]},{goal[1]}"])
    result = runner.invoke(app, ["evaluate", "--map", str(map_dir), "--truth", str(truth)])
    assert result.exit_code == 0, result.output
    assert "recall (lethal or inscribed) 100.0%" in result.output
    assert "(tolerance 0.18 m, robot radius 0.18 m)" in result.output
    assert "as built, at the poses used (odometry poses" in result.output
    assert "; precision " in result.output and "collision-free (min clearance" in result.output
    as_json = runner.invoke(app, ["evaluate", "--map", str(map_dir), "--truth", str(truth), "--json"])
    assert json.loads(as_json.output)["as_built"]["recall"] == 1.0


def test_costmap_command_errors_name_the_recording_and_the_model(tmp_path: Path) -> None:
    ds = make_dataset(tmp_path / "ds", buildings=("alpha",), frames_per_recording=6)
    result = runner.invoke(app, ["costmap", "--model", str(tmp_path / "run"), "--dataset", str(ds.layout.root),
                                 "--recording", "nope.bag", "--out", str(tmp_path / "map")])
    assert result.exit_code == 1
    assert result.stderr.startswith("error: recording 'nope.bag': not in the dataset (have: rec00000000 (rec0.bag))")
    result = runner.invoke(app, ["costmap", "--model", str(tmp_path / "run"), "--dataset", str(ds.layout.root),
                                 "--recording", "rec0.bag", "--out", str(tmp_path / "map")])
    assert result.exit_code == 1 and "training run folder not found" in result.stderr
    missing = runner.invoke(app, ["plan", "--map", str(tmp_path / "nomap"), "--start", "0,0", "--goal", "1,1"])
    assert missing.exit_code == 1 and "not a costmap folder (costmap.json missing)" in missing.stderr


@pytest.mark.parametrize("command", ["costmap", "plan", "evaluate"])
def test_every_command_has_help(command: str) -> None:
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0 and "Example: gonogo-map" in result.output
