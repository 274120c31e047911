"""Speed and memory: each variant measured through its own pipeline, batch 1 on its own."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import numpy.typing as npt

from schemas.layout import RunLayout
from tests.factories import FactoryDataset
from training.checkpoint import load_backbone, load_checkpoint
from training.data import load_labeled
from training.inference import classifier_from_checkpoint
from training.runtime import make_runtime, module_bytes
from training.throughput import measure_classifier, measure_throughput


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


def test_batch_one_memory_is_measured_on_its_own() -> None:
    def pipeline(batch: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
        if batch.shape[0] > 1:  # only the batched run needs a big buffer
            buf = np.ones(8 * 2**20)  # 64 MB, touched
            return np.full(batch.shape[0], float(buf[-1]))
        return np.zeros(1)

    images = np.zeros((4, 8, 8, 3), np.uint8)
    t = measure_throughput(pipeline, images, batch_size=4, seconds=0.2, param_bytes=2**20)
    assert t.param_mb == 1.0
    assert t.peak_mem_mb < 24 < 48 < t.peak_mem_mb_batched
