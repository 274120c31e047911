"""Table IV: collection of RUN_DIR/<variant>/metrics.json into markdown, Parquet and a bar chart."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from schemas.io import read_parquet
from schemas.layout import RunLayout
from schemas.tables import TABLE4
from training.errors import RunError
from training.paper_table4 import PAPER_ROW_OF
from training.table4 import read_metrics, write_table4
from training.variants import CANONICAL_VARIANTS


def _metrics(variant: str, accuracy: Any, **extra: Any) -> dict[str, Any]:
    return {"variant": variant, "accuracy": accuracy, "precision": 0.8, "recall": 0.7, "f1": 0.75,
            "recall_go": 0.7, "recall_no_go": 0.9, "auroc": 0.88, "hz_batch1": 25.0, "hz_batched": 190.0,
            "peak_mem_mb": 120.0, "n_test": 800, **extra}


def _write(run: RunLayout, variant: str, data: dict[str, Any]) -> None:
    path = run.metrics(variant)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def test_write_table4_orders_rows_canonically_and_lists_missing(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    for variant, acc in (("trivial", 0.61), ("fc-RDF", 0.93), ("anogan-R", 0.55), ("resnet50", 0.8)):
        _write(run, variant, _metrics(variant, acc))
    report = write_table4(run, "demo-ds")
    assert [r.variant for r in report.rows] == ["anogan-R", "resnet50", "fc-RDF", "trivial"]
    assert set(report.missing) == set(CANONICAL_VARIANTS) - {"trivial", "fc-RDF", "anogan-R", "resnet50"}
    md = run.table4_md.read_text()
    ours = md.split("## Hardware", 1)[0]
    body = [line for line in ours.splitlines() if line.startswith("| ") and "`" in line]
    assert [line.split("|")[3].strip() for line in body] == ["`anogan-R`", "`resnet50`", "`fc-RDF`", "`trivial`"]
    assert "## Hardware" in md and "## Timing method" in md and "`demo-ds`" in md
    assert "Not run yet:" in md and "`unsup-RD`" in md


def test_write_table4_parquet_matches_schema_and_paper_column(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    _write(run, "fc-RDF", _metrics("fc-RDF", 0.93, method="near-unsupervised", features="R+D+F"))
    _write(run, "unsup-RD", _metrics("unsup-RD", 0.7, auroc=None, hz_batch1=None, notes="a_th = 0.2"))
    write_table4(run)
    table = read_parquet(TABLE4, run.table4_parquet).to_pylist()
    by = {r["variant"]: r for r in table}
    assert list(by) == ["unsup-RD", "fc-RDF"]
    rdf = by["fc-RDF"]  # Table IV's R+D+F row, exactly: 94.25 / 95.75 / 92.96 / 94.33, 89.69 Hz, 359 MB
    assert (rdf["paper_accuracy"], rdf["paper_recall"], rdf["paper_precision"], rdf["paper_f1"]) == \
        (0.9425, 0.9575, 0.9296, 0.9433)
    assert (rdf["paper_hz"], rdf["paper_mb"]) == (89.69, 359.0)
    assert rdf["paper_row"] == "GONet near-unsupervised: R+D+F"
    ud = by["unsup-RD"]  # GONet unsupervised R+D: 72.50 / 68.50 / 74.46 / 71.35, 93.07 Hz, 354 MB
    assert (ud["paper_accuracy"], ud["paper_recall"], ud["paper_precision"], ud["paper_f1"]) == \
        (0.725, 0.685, 0.7446, 0.7135)
    assert (ud["paper_hz"], ud["paper_mb"], ud["paper_row"]) == (93.07, 354.0, "GONet unsupervised: R+D")
    assert by["unsup-RD"]["auroc"] is None and by["unsup-RD"]["hz_batch1"] is None
    assert by["unsup-RD"]["method"] == "unsupervised" and by["unsup-RD"]["features"] == "R+D"
    assert by["unsup-RD"]["notes"] == "a_th = 0.2" and by["fc-RDF"]["n_test"] == 800
    md = run.table4_md.read_text()
    fc_line = next(line for line in md.splitlines() if "`fc-RDF`" in line and line.startswith("|"))
    assert "0.9425" in fc_line and "0.930" in fc_line
    assert "9255" not in md  # the authors' later README figure is not Table IV
    assert "## The paper's Table IV beside ours" in md and "on its own data" in md


def test_write_table4_figure_is_a_png(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    _write(run, "fc-R", _metrics("fc-R", 0.8))
    report = write_table4(run)
    assert report.figure == run.figure("table4")
    with Image.open(report.figure) as img:
        assert img.format == "PNG" and img.size[0] > 300


def test_write_table4_states_random_init_loudly(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    _write(run, "resnet152", _metrics("resnet152", 0.6, notes="RANDOM INIT: no ImageNet weights were given"))
    md = write_table4(run).markdown.read_text()
    assert "WARNING: `resnet152` ran from RANDOM INITIALISATION" in md


def test_write_table4_uses_hardware_and_timing_of_the_metrics(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    _write(run, "fc-R", _metrics("fc-R", 0.8, hardware="CPU (2 threads)", timing_method="perf_counter"))
    report = write_table4(run)
    md = report.markdown.read_text()
    assert report.hardware == "CPU (2 threads)" and "- perf_counter" in md


def test_write_table4_without_metrics_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(RunError, match=r"no RUN_DIR/<variant>/metrics\.json"):
        write_table4(RunLayout(tmp_path / "empty"))


def test_read_metrics_reports_bad_files(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    run.metrics("fc-R").parent.mkdir(parents=True)
    run.metrics("fc-R").write_text("{not json")
    with pytest.raises(RunError, match="not valid JSON"):
        read_metrics(run.metrics("fc-R"))
    run.metrics("fc-R").write_text(json.dumps({"accuracy": 0.5}))
    with pytest.raises(RunError, match="missing metrics: precision"):
        read_metrics(run.metrics("fc-R"))
    run.metrics("fc-R").write_text(json.dumps(_metrics("fc-R", "high")))
    with pytest.raises(RunError, match="accuracy is 'high', not a number"):
        read_metrics(run.metrics("fc-R"))


def test_write_table4_lists_every_paper_row_beside_ours(tmp_path: Path) -> None:
    run = RunLayout(tmp_path / "run")
    _write(run, "fc-RDF", _metrics("fc-RDF", 0.91))
    _write(run, "trivial", _metrics("trivial", 0.61))
    write_table4(run)
    md = run.table4_md.read_text()
    section = md.split("## The paper's Table IV beside ours", 1)[1]
    body = [line for line in section.splitlines() if line.startswith("| ") and "`" in line]
    assert [line.split("|")[2].strip() for line in body] == [f"`{v}`" for v in PAPER_ROW_OF]
    rdf = next(line for line in body if "`fc-RDF`" in line).split("|")
    assert [c.strip() for c in rdf[3:5]] == ["0.9425", "0.910"]
    assert [c.strip() for c in rdf[11:15]] == ["89.69", "25.0", "359", "120"]
    unrun = next(line for line in body if "`fc-R`" in line).split("|")
    assert [c.strip() for c in unrun[3:5]] == ["0.8538", "–"]
    assert "No Table IV row: `unsup-R-own`, `unsup-D-own`, `unsup-RD-own`, `recon-mean`, `recon-pca`, `recon-nn`, " \
        "`recon-mean-own`, `recon-pca-own`, `recon-nn-own`, `trivial`" in section
    table = read_parquet(TABLE4, run.table4_parquet).to_pylist()
    trivial = next(r for r in table if r["variant"] == "trivial")
    assert all(trivial[k] is None for k in ("paper_accuracy", "paper_recall", "paper_f1", "paper_row"))
