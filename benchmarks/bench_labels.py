"""Label store and label import speed, in the same run.

Times

- **one label per transaction** (``LabelStore.add``, what the labelling app does per key press, fsync'd WAL
  commit), in one process and in ``--writers`` processes at once;
- **baseline**: the same number of labels in one ``add_many`` transaction;
- ``labels import`` of a simulator-like truth file (camera-rate rows keyed by recording + stamp) with ``--queue``;
- ``split`` + ``sets`` + ``status`` on a factory dataset.

Prints labels/s and the ratio of per-label commits to the batched baseline.

    python -m benchmarks.bench_labels [--labels 500] [--writers 4] [--frames 600]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.curation.ranking import import_queue_labels
from pipeline.curation.sets import materialise_sets
from pipeline.curation.split import make_split
from pipeline.curation.status import dataset_status
from pipeline.labels.store import LabelStore
from tests.factories import make_dataset
from tests.pipeline.sets_fixtures import write_truth_csv

REPO = Path(__file__).resolve().parents[1]
WRITER = (
    "import sys; from pathlib import Path; from pipeline.labels.store import LabelStore;"
    "s = LabelStore(Path(sys.argv[1])); w = sys.argv[2]\n"
    "for i in range(int(sys.argv[3])): s.add(f'{w}:{i}:front', 'go', w)"
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--labels", type=int, default=500)
    parser.add_argument("--writers", type=int, default=4)
    parser.add_argument("--frames", type=int, default=600, help="frames per recording of the factory dataset")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        store = LabelStore(root / "one.sqlite")
        t = time.perf_counter()
        for i in range(args.labels):
            store.add(f"r:{i}:front", "go", "ann")
        one = args.labels / (time.perf_counter() - t)

        batch_store = LabelStore(root / "batch.sqlite")
        t = time.perf_counter()
        batch_store.add_many(((f"r:{i}:front", "go") for i in range(args.labels)), "ann")
        batch = args.labels / (time.perf_counter() - t)

        per = args.labels // args.writers
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        t = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(root / "multi.sqlite"), f"w{k}", str(per)],
                                  env=env) for k in range(args.writers)]
        assert all(p.wait() == 0 for p in procs)
        multi_s = time.perf_counter() - t  # includes interpreter start-up
        n_multi = LabelStore(root / "multi.sqlite").count()
        assert n_multi == per * args.writers

        ds = make_dataset(root / "ds", frames_per_recording=args.frames)
        truth = write_truth_csv(ds, root / "truth_labels.csv")
        t = time.perf_counter()
        make_split(ds.layout, ["beta"], positives=100, negatives=100)
        split_s = time.perf_counter() - t
        t = time.perf_counter()
        report = import_queue_labels(ds.layout, truth, annotator="sim", queue="train")
        import_s = time.perf_counter() - t
        t = time.perf_counter()
        materialise_sets(ds.layout)
        sets_s = time.perf_counter() - t
        t = time.perf_counter()
        dataset_status(ds.layout)
        status_s = time.perf_counter() - t

    print(f"add() one label per transaction: {one:8.0f} labels/s (1 process)")
    print(f"add_many() one transaction:      {batch:8.0f} labels/s (baseline)")
    print(f"ratio per-label / batched:       {one / batch:8.3f}")
    print(f"{args.writers} processes add() at once:     {n_multi / multi_s:8.0f} labels/s in total, "
          f"{n_multi} labels, none lost")
    print(f"split of {3 * args.frames} frames: {split_s:.2f} s; labels import --queue of {report.rows} rows: "
          f"{import_s:.2f} s ({report.rows / import_s:.0f} rows/s); sets: {sets_s:.2f} s; status: {status_s:.2f} s")


if __name__ == "__main__":
    main()
