"""What ranking and the grid view do for finding the NO GO frames, on simulated demo data, with the simulator's
truth as the annotator.

1. Frames looked at to reach the train split's NO GO target, walking the candidate queue in its seeded random
   order (the baseline) and ranked by the unsupervised anomaly score of a GAN + Gen^-1 trained on positives only,
   before any label (``gonogo-train rank --order anomaly``); the walk is ``labels import --queue train``.
2. The interface's labels per minute, one-by-one view vs grid view, in a real browser (Playwright, headless
   Debian chromium, the real ``streamlit run labeling_app`` server): a script presses the keys the truth asks for
   as fast as the page answers (``--min-view-ms 0``). It measures the interface's ceiling, not a person.
3. ``--model-effect``: test accuracy of fc-RDF trained with the ranked vs the random train negatives (two FC
   trainings on the same GAN and Gen^-1; with ``--profile cpu`` budgets this takes tens of minutes on 2 cores).

    .venv/bin/python -m benchmarks.bench_labelling [--buildings 4] [--minutes 1] [--target 60]
        [--gan-seconds 120] [--ui-frames 60] [--model-effect] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.curation.ranking import import_queue_labels
from pipeline.curation.sets import read_queue
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.manifest import read_frames
from pipeline.labels.io import import_labels
from pipeline.labels.store import LabelStore
from schemas.layout import DatasetLayout


def _cli(module: str, *args: object) -> str:
    cmd = [sys.executable, "-c", f"from {module} import app; app()", *[str(a) for a in args]]
    print("$", " ".join(["gonogo-data" if module == "pipeline.cli" else "gonogo-train", *map(str, args)]),
          flush=True)
    proc = subprocess.run(cmd, check=False, text=True, capture_output=True, env={**os.environ, "COLUMNS": "200"})
    if proc.returncode:
        sys.exit(f"failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return proc.stdout


def make_demo(work: Path, buildings: int, recordings: int, minutes: float, target: int) -> DatasetLayout:
    """Simulate, ingest and split a small world (the last building is the test building)."""
    sim, ds = work / "sim", work / "dataset"
    if not (sim / "world.json").exists():
        _cli("pipeline.cli", "simulate", sim, "--buildings", buildings, "--recordings-per-building", recordings,
             "--minutes", minutes, "--seed", 0)
    _cli("pipeline.cli", "ingest", sim, "--dataset", ds)
    names = sorted(json.loads(_cli("pipeline.cli", "status", "--dataset", ds, "--json"))["buildings"])
    _cli("pipeline.cli", "split", "--dataset", ds, "--test-buildings", names[-1], "--positives", target,
         "--negatives", target, "--seed", 0)
    _cli("pipeline.cli", "sets", "--dataset", ds)
    return open_dataset(ds)


def walk(layout: DatasetLayout, truth_csv: Path) -> tuple[int, int, int]:
    """(frames looked at, NO GO found, target) walking the train queue with the truth as the annotator."""
    rep = import_queue_labels(layout, truth_csv, annotator="sim-truth", queue="train")
    return rep.queue_walked, rep.negatives, rep.target_negatives


def copy_dataset(src: DatasetLayout, dst: Path) -> DatasetLayout:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src.root, dst)
    return DatasetLayout(dst)


def truth_of(layout: DatasetLayout, truth_csv: Path) -> dict[str, str]:
    """frame_id -> go / no_go from the simulator's truth (through a throw-away import, nearest frame)."""
    tmp = Path(tempfile.mkdtemp(prefix="gonogo-truth-"))
    try:
        probe = copy_dataset(layout, tmp / "ds")
        probe.labels_db.unlink(missing_ok=True)
        import_labels(probe, truth_csv, annotator="truth")
        return {f: e.label for f, e in LabelStore(probe.labels_db).current_for("truth").items()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def labels_per_minute(layout: DatasetLayout, truth: dict[str, str], frames: int, workdir: Path) -> dict[str, float]:
    """The interface's ceiling in labels per minute, one-by-one and grid, with the truth's keys."""
    from tests.labeling_app.browser import (
        chromium_page,
        commit_and_wait,
        press_and_wait,
        streamlit_server,
        wait_grid,
        wait_ready,
    )

    out: dict[str, float] = {}
    for view in ("single", "grid"):
        ds = copy_dataset(layout, workdir / f"ui-{view}")
        ds.labels_db.unlink(missing_ok=True)
        with streamlit_server(ds.root, "bench", log=workdir / f"server-{view}.log",
                              app_args=["--min-view-ms", "0", "--view", view]) as url, chromium_page() as page:
            page.goto(url)
            done, t0 = 0, 0.0
            if view == "single":
                shown = wait_ready(page, timeout_ms=180_000)
                t0 = time.perf_counter()
                while done < frames:
                    key = "n" if truth.get(shown) == "no_go" else "g"
                    shown, _ = press_and_wait(page, key, shown, look_s=0.0)
                    done += 1
            else:
                cells = wait_grid(page, timeout_ms=180_000)
                t0 = time.perf_counter()
                while done < frames:
                    for i, fid in enumerate(cells):
                        if truth.get(fid) == "no_go":
                            marked = page.evaluate("() => document.body.innerText")
                            page.keyboard.press("1234567890"[i])
                            page.wait_for_function(f"() => document.body.innerText !== {marked!r}")
                    from tests.labeling_app.browser import wait_settled

                    wait_settled(page)
                    done += len(cells)
                    cells, _ = commit_and_wait(page, "g", cells)
            elapsed = time.perf_counter() - t0
        labelled = len(LabelStore(ds.labels_db).current_for("bench"))
        out[view] = labelled / elapsed * 60.0
        print(f"  {view:6s}: {labelled} labels in {elapsed:.1f} s", flush=True)
    return out


def model_effect(random_ds: DatasetLayout, ranked_ds: DatasetLayout, run: Path, work: Path,
                 profile: str) -> dict[str, float]:
    """Test accuracy of fc-RDF trained on each labelled dataset, on copies of one GAN + Gen^-1 run."""
    acc: dict[str, float] = {}
    for name, ds in (("random", random_ds), ("ranked", ranked_ds)):
        _cli("pipeline.cli", "sets", "--dataset", ds.root)
        out = work / f"run-{name}"
        if out.exists():
            shutil.rmtree(out)
        shutil.copytree(run, out)
        _cli("training.cli", "fc", "--dataset", ds.root, "--out", out, "--profile", profile)
        _cli("training.cli", "evaluate", "--model", out, "--dataset", ds.root)
        metrics = json.loads((out / "fc-RDF" / "metrics.json").read_text())
        acc[name] = float(metrics["test"]["accuracy"] if "test" in metrics else metrics["accuracy"])
    return acc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buildings", type=int, default=4)
    ap.add_argument("--recordings", type=int, default=1)
    ap.add_argument("--minutes", type=float, default=1.0)
    ap.add_argument("--target", type=int, default=40, help="NO GO (and positives) target per split")
    ap.add_argument("--gan-seconds", type=float, default=120.0, help="wall-clock budget of the GAN (Gen^-1: half)")
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--ui-frames", type=int, default=40, help="frames labelled per view in the browser (0: skip)")
    ap.add_argument("--model-effect", action="store_true", help="also train fc-RDF on both (slow)")
    ap.add_argument("--keep", type=Path, help="work in this directory and keep it (re-runs reuse the simulation)")
    a = ap.parse_args()
    work = a.keep or Path(tempfile.mkdtemp(prefix="gonogo-bench-labelling-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        t = time.perf_counter()
        base = make_demo(work, a.buildings, a.recordings, a.minutes, a.target)
        truth_csv = work / "sim" / "truth_labels.csv"
        n = read_frames(base, columns=["frame_id"]).num_rows // 2
        print(f"demo data: {n} frames in {time.perf_counter() - t:.0f} s", flush=True)
        run = work / "run-unsup"
        for stage, budget in (("gan", a.gan_seconds), ("invgen", a.gan_seconds / 2)):
            _cli("training.cli", stage, "--dataset", base.root, "--out", run, "--profile", a.profile, "--set",
                 f"{stage}.budget_s={budget:g}")
        random_ds = copy_dataset(base, work / "random")
        ranked_ds = copy_dataset(base, work / "ranked")
        _cli("training.cli", "rank", "--dataset", ranked_ds.root, "--order", "anomaly", "--model", run)
        pool = len(read_queue(ranked_ds, "train", "candidates"))
        r_walked, r_neg, target = walk(random_ds, truth_csv)
        k_walked, k_neg, _ = walk(ranked_ds, truth_csv)
        print(f"frames looked at to find {target} NO GO in train ({pool} unlabelled frames): random order "
              f"{r_walked} ({r_neg} found), ranked by anomaly {k_walked} ({k_neg} found): "
              f"ratio random / ranked {r_walked / max(k_walked, 1):.2f}x "
              f"({'the ranking saves looking' if k_walked < r_walked else 'the ranking does not help here'})",
              flush=True)
        if a.ui_frames:
            rates = labels_per_minute(base, truth_of(base, truth_csv), a.ui_frames, work)
            print(f"labels per minute (interface ceiling, a script at --min-view-ms 0, not a person): one-by-one "
                  f"{rates['single']:.0f}, grid {rates['grid']:.0f}: ratio {rates['grid'] / rates['single']:.2f}x",
                  flush=True)
        if a.model_effect:
            acc = model_effect(random_ds, ranked_ds, run, work, a.profile)
            print(f"fc-RDF test accuracy: random negatives {acc['random']:.3f}, ranked negatives "
                  f"{acc['ranked']:.3f}", flush=True)
        else:
            print("fc-RDF with ranked vs random negatives: not measured (pass --model-effect)", flush=True)
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
