"""Speed and memory: each variant measured through its own pipeline, batch 1 on its own."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_backbone, load_checkpoint
from training.data import load_labeled
from training.inference import classifier_from_checkpoint
from training.runtime import make_runtime, module_bytes
from training.throughput import measure_classifier


def test_each_variant_reports_its_own_speed_and_memory(tiny_run: Path, gonet_dataset: FactoryDataset) -> None:
    run = RunLayout(tiny_run)
    backbone = load_backbone(run)
    rt = make_runtime("cpu", "fp32", threads=1)
    test = load_labeled(gonet_dataset.layout, "test", 32)
    speeds = {}
    for variant in ("fc-F", "fc-RDF"):
        path = run.checkpoint(variant)
        clf = classifier_from_checkpoint(variant, load_checkpoint(path), backbone, rt, path)
        speeds[variant] = measure_classifier(clf, test.images, batch_size=8, seconds=0.3)
        assert speeds[variant].param_mb == module_bytes(*clf.modules) / 2**20
    f, rdf = speeds["fc-F"], speeds["fc-RDF"]
    assert f.param_mb < rdf.param_mb  # F runs Dis once and its head: no Gen^-1, no Gen
    assert f.hz_batch1 > rdf.hz_batch1 and f.hz_batched > rdf.hz_batched
    # the evaluation wrote each variant's own figures
    rows = {v: json.loads(run.metrics(v).read_text()) for v in ("fc-F", "fc-R", "fc-RDF")}
    assert rows["fc-F"]["param_mb"] < rows["fc-RDF"]["param_mb"] > rows["fc-R"]["param_mb"]
    assert len({r["param_mb"] for r in rows.values()}) == 3


_MEMORY_PROBE = """
import json
import numpy as np
from training.throughput import measure_throughput

def pipeline(batch):
    if batch.shape[0] > 1:  # only the batched run needs a big buffer
        buf = np.ones(8 * 2**20)  # 64 MB, touched
        return np.full(batch.shape[0], float(buf[-1]))
    return np.zeros(1)

t = measure_throughput(pipeline, np.zeros((4, 8, 8, 3), np.uint8), batch_size=4, seconds=0.2, param_bytes=2**20)
print(json.dumps([t.param_mb, t.peak_mem_mb, t.peak_mem_mb_batched]))
"""


def test_batch_one_memory_is_measured_on_its_own() -> None:
    # In a fresh interpreter: the figure is the growth of the process's resident memory, and a long test session's
    # allocator may hold 64 MB of freed, resident pages that the buffer reuses without any growth.
    done = subprocess.run([sys.executable, "-c", _MEMORY_PROBE], capture_output=True, text=True, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr
    param_mb, peak1, peakb = json.loads(done.stdout.strip().splitlines()[-1])
    assert param_mb == 1.0
    assert peak1 < 24 < 48 < peakb
