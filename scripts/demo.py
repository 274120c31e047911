"""`make demo`: the whole GoNoGo pipeline end to end on simulated robot logs.

Each step is the real command a user would type; it is printed before it runs. Re-running resumes: steps whose
outputs exist are skipped by the tools themselves (ingest is idempotent, training resumes from checkpoints).

The world: 10 buildings x 2 recordings x 1 minute with a 3 Hz camera (the last building is the test building, the
one before it the validation building, the other 8 train: enough train buildings to cover the GO views of a new
one, at the cost of shorter recordings rather than fewer buildings; the camera renders at the 3 fps ingest
samples at, so every rendered frame is a sample). The validation and test buildings each keep one whole recording
as their calibration part, so their sets come from the other recording (about 180 frames a recording), hence
targets of 40 + 40 per split (seed 0: 45 and 44 positives, 42 and 48 NO GO found in the validation and test
queues). Building-level cross-validation over the same world is `gonogo-train sweep --folds` (docs/crossval.md).

It ends on the robot's side: fc-RDF exported to ONNX (`gonogo-train export`) and run by `gonogo-map live` over the
test building's log, as it would run while driving, then that live costmap evaluated against the truth.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

BUILDINGS = int(os.environ.get("DEMO_BUILDINGS", "10"))  # at least 3: test, validation and train buildings
RECORDINGS = int(os.environ.get("DEMO_RECORDINGS", "2"))  # per building
MINUTES = float(os.environ.get("DEMO_MINUTES", "1"))  # per recording
FPS = os.environ.get("DEMO_FPS", "3")  # the simulated camera's rate
TARGET = int(os.environ.get("DEMO_TARGET", "40"))
FORMAT = os.environ.get("DEMO_FORMAT", "rosbag1")
TRAIN = os.environ.get("DEMO_TRAIN", "1") != "0"  # 0: stop after the sets (a quick check of the data steps)
SEED = os.environ.get("DEMO_SEED", "0")  # the simulated world; another seed is a world nothing was tuned on


def run(*args: str, capture: bool = False) -> str:
    print(f"\n$ {shlex.join(args)}", flush=True)
    start = time.monotonic()
    proc = subprocess.run(args, check=False, text=True, stdout=subprocess.PIPE if capture else None)
    if proc.returncode != 0:
        sys.exit(f"demo: step failed (exit {proc.returncode}): {shlex.join(args)}")
    print(f"  ({time.monotonic() - start:.0f} s)", flush=True)
    return proc.stdout or ""


def main(out: Path) -> None:
    sim, dataset, run_dir, map_dir = out / "sim", out / "dataset", out / "run", out / "map"
    model_file, live_dir = out / "export" / "fc-RDF.onnx", out / "live"
    t0 = time.monotonic()
    if not (sim / "world.json").exists():
        run("gonogo-data", "simulate", str(sim), "--format", FORMAT, "--buildings", str(BUILDINGS),
            "--recordings-per-building", str(RECORDINGS), "--minutes", str(MINUTES), "--seed", SEED, "--fps", FPS)
    run("gonogo-data", "ingest", str(sim), "--dataset", str(dataset))
    status = json.loads(run("gonogo-data", "status", "--dataset", str(dataset), "--json", capture=True))
    buildings = sorted(status["buildings"])
    if len(buildings) < 3:
        sys.exit(f"demo: {len(buildings)} building(s); the demo needs at least 3 (train, validation, test)")
    val_building, test_building = buildings[-2], buildings[-1]
    run("gonogo-data", "split", "--dataset", str(dataset), "--test-buildings", test_building,
        "--val-buildings", val_building, "--positives", str(TARGET), "--negatives", str(TARGET), "--seed", "0")
    for split in ("train", "val", "test"):
        # stands in for a person: walk the candidate queue, labelling with the simulator's truth
        run("gonogo-data", "labels", "import", str(sim / "truth_labels.csv"), "--dataset", str(dataset),
            "--annotator", "sim-truth", "--queue", split)
    run("gonogo-data", "sets", "--dataset", str(dataset))
    status = json.loads(run("gonogo-data", "status", "--dataset", str(dataset), "--json", capture=True))
    run("gonogo-data", "status", "--dataset", str(dataset))
    if not TRAIN:
        print(f"\nDemo data steps finished in {(time.monotonic() - t0) / 60:.1f} min (DEMO_TRAIN=0: no training).")
        return
    run("gonogo-train", "all", "--dataset", str(dataset), "--out", str(run_dir), "--profile", "cpu")
    recordings = json.loads(run(sys.executable, "-c", (
        "import json,sys; from pipeline.dataset.manifest import read_recordings;"
        "from schemas.layout import DatasetLayout;"
        "t=read_recordings(DatasetLayout(__import__('pathlib').Path(sys.argv[1]))).to_pylist();"
        "print(json.dumps([(r['recording_id'], r['name'], r['building']) for r in t]))"), str(dataset), capture=True))
    # the costmap replays a recording of the test building's evaluation part (not its calibration recording)
    calibration = set(status["split"]["calibration"]["buildings"][test_building]["recordings"])
    rec_id, name, building = next(r for r in recordings if r[2] == test_building and r[0] not in calibration)
    run("gonogo-map", "costmap", "--model", str(run_dir), "--variant", "fc-RDF", "--dataset", str(dataset),
        "--recording", rec_id, "--out", str(map_dir), "--replay")
    run("gonogo-map", "evaluate", "--map", str(map_dir), "--truth", str(sim / building))
    # the robot's side: the model exported to one ONNX file, run live over the same log as it would while driving
    run("gonogo-train", "export", "--model", str(run_dir), "--variant", "fc-RDF", "--format", "onnx",
        "--out", str(model_file))
    run("gonogo-map", "live", str(sim / building / name), "--model", str(model_file), "--out", str(live_dir))
    run("gonogo-map", "evaluate", "--map", str(live_dir), "--truth", str(sim / building))
    print(f"\nDemo finished in {(time.monotonic() - t0) / 60:.1f} min. Results:")
    for what, path in [
        ("simulated logs + truth", sim), ("contact sheet", sim / "contact_sheet.png"), ("dataset", dataset),
        ("training run, Table IV", run_dir / "table4.md"), ("model card (fc-RDF)", run_dir / "fc-RDF" / "README.md"),
        ("figures", run_dir / "figures"), ("costmap", map_dir / "costmap.png"), ("planned path", map_dir / "plan.png"),
        ("replay animation", map_dir / "replay.gif"), ("exported model (ONNX)", model_file),
        ("live run: costmap", live_dir / "costmap.png"), ("live run: per frame", live_dir / "live.parquet"),
        ("live run: for Foxglove", live_dir / "live.mcap"),
    ]:
        print(f"  {what:24s} {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "demo-out"))
