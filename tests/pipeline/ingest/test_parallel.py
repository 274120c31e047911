"""Many sources at once: `--jobs 2` (worker processes) and `--executor dask` (a real LocalCluster) give the dataset
one-after-another gives, byte for byte, with the same per-source errors; a failing source among good ones."""

from __future__ import annotations

import logging
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from pipeline.dataset.manifest import read_recordings
from pipeline.ingest.jobs import plan_jobs
from pipeline.ingest.params import IngestParams
from pipeline.ingest.tasks import EventBoard, ProgressEvent
from schemas.layout import DatasetLayout
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import run_ingest

#: The recordings columns that say when or how long, not what: left out of the comparison.
TIMING = ("ingested_at",)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three good logs in two buildings, one without motion, and a copy of a good log under the other building."""
    root = tmp_path_factory.mktemp("parallel") / "logs"
    for i, building in enumerate(("alpha", "alpha", "beta")):
        write_log(root / building / f"r{i}.bag", "rosbag1", n_frames=45, width=160, height=120, seed=i,
                  t0_ns=1_700_000_000_000_000_000 + i * 10**12)
    write_log(root / "alpha" / "nomotion.mcap", "mcap", n_frames=20, width=160, height=120, with_odom=False,
              with_cmd_vel=False)
    shutil.copy(root / "alpha" / "r0.bag", root / "beta" / "copy.bag")
    return root


@pytest.fixture(scope="module")
def reference(logs: Path) -> tuple[Path, Any]:
    """The dataset of one source after another in this process (``--jobs 1``)."""
    ds = logs.parent / "ref"
    return ds, run_ingest(logs, "--dataset", ds, "--camera", "plain", "--jobs", "1")


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A real dask cluster of two worker processes, started by the test; its scheduler's address."""
    from distributed import LocalCluster

    with LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
            silence_logs=logging.ERROR) as lc:
        yield lc.scheduler_address


def dataset_files(ds: Path) -> dict[str, bytes]:
    """Every file of the dataset but its creation record and the recordings table (compared without timing)."""
    skip = {"dataset.json", "recordings.parquet", ".ingest.lock"}
    return {str(p.relative_to(ds)): p.read_bytes() for p in sorted(ds.rglob("*"))
            if p.is_file() and str(p.relative_to(ds)) not in skip}


def recordings(ds: Path) -> list[dict[str, Any]]:
    rows = sorted(read_recordings(DatasetLayout(ds)).to_pylist(), key=lambda r: r["recording_id"])
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error: ")]


def assert_same_as_reference(ds: Path, result: Any, reference: tuple[Path, Any]) -> None:
    ref_ds, ref = reference
    assert ref.exit_code == 1 and result.exit_code == 1, result.stderr
    assert result.stdout == ref.stdout  # one line per source in the sources' order, then the summary
    assert errors(result.stderr) == errors(ref.stderr)
    files = dataset_files(ds)
    assert files.keys() == dataset_files(ref_ds).keys()
    assert files == dataset_files(ref_ds)
    assert recordings(ds) == recordings(ref_ds)
    assert not list(ds.rglob(".*.tmp"))


def test_reference_has_the_good_sources_and_two_errors(reference: tuple[Path, Any]) -> None:
    ds, res = reference
    assert "summary: 3 ingested, 2 failed; " in res.stdout
    errs = errors(res.stderr)
    assert len(errs) == 2, res.stderr
    assert "nomotion.mcap: no motion topic" in errs[0]
    assert "copy.bag: same content as" in errs[1] and "one log cannot be in two buildings" in errs[1]
    assert {r["building"] for r in recordings(ds)} == {"alpha", "beta"} and len(recordings(ds)) == 3
    assert any(k.startswith("images/") for k in dataset_files(ds))


def test_jobs_two_gives_the_same_dataset(logs: Path, reference: tuple[Path, Any], tmp_path: Path) -> None:
    res = run_ingest(logs, "--dataset", tmp_path / "ds", "--camera", "plain", "--jobs", "2")
    assert_same_as_reference(tmp_path / "ds", res, reference)
    again = run_ingest(logs, "--dataset", tmp_path / "ds", "--camera", "plain", "--jobs", "2")
    assert "summary: 3 up to date, 2 failed; " in again.stdout  # idempotent in parallel too


@pytest.mark.slow
def test_dask_cluster_gives_the_same_dataset(logs: Path, reference: tuple[Path, Any], cluster: str,
                                             tmp_path: Path) -> None:
    res = run_ingest(logs, "--dataset", tmp_path / "ds", "--camera", "plain", "--executor", "dask",
                     "--scheduler", cluster)
    assert_same_as_reference(tmp_path / "ds", res, reference)


@pytest.mark.slow
def test_dask_local_cluster_started_by_the_ingest(logs: Path, reference: tuple[Path, Any], tmp_path: Path) -> None:
    res = run_ingest(logs, "--dataset", tmp_path / "ds", "--camera", "plain", "--executor", "dask", "--jobs", "2")
    assert_same_as_reference(tmp_path / "ds", res, reference)


@pytest.mark.slow
def test_dask_with_a_scheduler_refuses_relative_paths(logs: Path, cluster: str, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(logs.parent)
    res = run_ingest("logs", "--dataset", tmp_path / "ds", "--camera", "plain", "--executor", "dask",
                     "--scheduler", cluster)
    assert res.exit_code == 1
    assert "error: logs/alpha/nomotion.mcap: a relative path, which the cluster's workers cannot find; pass " \
           "absolute paths" in res.stderr


def test_jobs_resolve_relative_paths_in_the_drivers_folder(logs: Path, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(logs.parent)  # after the workers' forkserver may have started elsewhere
    res = run_ingest(Path("logs") / "alpha", "--dataset", tmp_path / "ds", "--camera", "plain", "--jobs", "2")
    assert "summary: 2 ingested, 1 failed; " in res.stdout, res.stderr
    assert sorted(r["path"] for r in recordings(tmp_path / "ds")) == ["logs/alpha/r0.bag", "logs/alpha/r1.bag"]


@pytest.mark.parametrize(("args", "message"), [
    (("--executor", "ray"), "error: gonogo-data ingest: invalid value for '--executor': 'ray' is not one of "
                            "'local', 'dask'; see gonogo-data ingest -h"),
    (("--scheduler", "tcp://127.0.0.1:1"), "error: --scheduler: a scheduler address is for --executor dask"),
    (("--jobs", "-1"), "error: --jobs: -1 is negative"),
])
def test_bad_executor_options_are_refused_before_any_source(logs: Path, tmp_path: Path, args: tuple[str, ...],
                                                            message: str) -> None:
    res = run_ingest(logs, "--dataset", tmp_path / "ds", *args)
    assert res.exit_code == (2 if args[0] == "--executor" else 1) and message in res.stderr
    assert not (tmp_path / "ds").exists()


def test_plan_jobs_shares_the_cores_between_jobs_and_decode_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    import pipeline.ingest.jobs as jobs

    monkeypatch.setattr(jobs, "cores", lambda: 8)
    auto = IngestParams(workers=0)
    assert plan_jobs(4, auto, 10) == (4, IngestParams(workers=2))  # 4 jobs x 2 threads on 8 cores
    assert plan_jobs(4, auto, 2) == (2, IngestParams(workers=4))  # never more jobs than sources
    assert plan_jobs(1, auto, 10) == (1, IngestParams(workers=2))  # one at a time: the usual 2 threads
    assert plan_jobs(16, auto, 20) == (16, IngestParams(workers=1))  # at least one thread each
    assert plan_jobs(3, IngestParams(workers=5), 10) == (3, IngestParams(workers=5))  # --workers given: kept
    monkeypatch.setattr(jobs, "free_cores", lambda: 3)
    assert plan_jobs(0, auto, 10)[0] == 3  # 0: the free cores


def test_event_board_throttles_updates_but_sends_the_last() -> None:
    got: list[ProgressEvent] = []
    board = EventBoard(7, got.append, every_s=3600)
    line = board.add_task("alpha/r0.bag", total=100, info="")
    for k in range(1, 50):
        board.update(line, completed=k, info=f"{k} frames")
    board.update(line, completed=100, total=100, info="33 frames")
    assert [(e.source, e.task, e.description, e.completed, e.total) for e in got] == [
        (7, 1, "alpha/r0.bag", 0, 100), (7, 1, None, 1, None), (7, 1, None, 100, 100)]
