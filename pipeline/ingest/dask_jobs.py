"""``--executor dask``: one dask task per source, on a dask cluster (the ``cluster`` extra: dask[distributed]).

Dask rather than Ray: a ``LocalCluster`` starts in seconds with nothing but pip packages, the same code reaches a
real cluster through one scheduler address (``--scheduler tcp://host:8786``), and dask adds no protobuf or gRPC
pins beside ours. A task runs :func:`pipeline.ingest.tasks.run_task`, the same single-source path as every other
mode, and returns its outcome; the driver (this process) commits the rows, so ``recordings.parquet`` is written
on one host only (file locks are not reliable across hosts). The logs and the dataset must be on a file system
every worker sees under the same paths: with ``--scheduler`` the paths must be absolute.

Progress travels as dask events (``Worker.log_event`` on a topic of this ingest, ``Client.subscribe_topic`` here).
A worker that dies is replaced by its nanny and its task rerun by the scheduler (dask's ``allowed-failures``);
a task that still fails is that source's failure, reported like any other. Without ``--scheduler`` a
``LocalCluster`` of ``--jobs`` worker processes (one thread each) is started and stopped with the ingest.
"""

from __future__ import annotations

import logging
import os
import queue
import secrets
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from pipeline.errors import IngestError
from pipeline.ingest.tasks import EventBoard, OnProgress, ProgressEvent, SourceOutcome, SourceTask, lost, run_task
from schemas.extras import require_extra

#: How often the driver looks for finished tasks and progress events (s).
POLL_S = 0.05


def run_on_worker(task: SourceTask, topic: str) -> SourceOutcome:
    """The dask task of one source: :func:`run_task`, with its progress sent as events on ``topic``."""
    from distributed import get_worker

    worker = get_worker()
    return run_task(task, EventBoard(task.index, lambda ev: worker.log_event(topic, ev.as_list())))


class DaskExecutor:
    """Sources as tasks on a dask cluster: the one at ``scheduler``, else a ``LocalCluster`` of ``jobs`` workers."""

    concurrent = True

    def __init__(self, jobs: int, scheduler: str | None = None) -> None:
        self.jobs = max(1, jobs)
        self.scheduler = scheduler
        self.topic = f"gonogo-ingest-{secrets.token_hex(4)}"
        self._events: queue.SimpleQueue[list[Any]] = queue.SimpleQueue()
        self._cluster: Any = None
        self._client: Any = None

    def __enter__(self) -> DaskExecutor:
        require_extra("cluster", "--executor dask")
        from distributed import Client, LocalCluster
        if self.scheduler:
            try:
                self._client = Client(self.scheduler, timeout=30)  # type: ignore[no-untyped-call]
            except (OSError, TimeoutError) as err:
                raise IngestError("--scheduler", f"cannot reach the dask scheduler at {self.scheduler} ({err})",
                                  "start one (`dask scheduler`, then `dask worker ADDRESS` on each host) or check "
                                  "the address") from err
        else:
            self._cluster = LocalCluster(  # type: ignore[no-untyped-call]
                # dashboard ":0": any free port (its HTTP server starts even without the dashboard's packages)
                n_workers=self.jobs, threads_per_worker=1, processes=True, dashboard_address=":0",
                silence_logs=logging.CRITICAL)  # its workers' own complaints: each failure is reported per source
            self._client = Client(self._cluster)  # type: ignore[no-untyped-call]
        self._client.subscribe_topic(self.topic, lambda event: self._events.put(event[1]))
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def run(self, tasks: Sequence[SourceTask], on_progress: OnProgress) -> Iterator[SourceOutcome]:
        if self.scheduler:
            _check_shared_paths(tasks)
        pending = {self._client.submit(run_on_worker, t, self.topic, key=f"{self.topic}-{t.index}", pure=False): t
                   for t in tasks}
        try:
            while pending:
                self._relay(on_progress)
                done = [f for f in pending if f.done()]
                if not done:
                    time.sleep(POLL_S)
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        out: SourceOutcome = fut.result()
                    except Exception as err:  # the task itself failed (e.g. its workers kept dying)
                        if os.environ.get("GONOGO_DEBUG", "") not in ("", "0"):
                            raise
                        out = lost(task, f"its dask task failed: {type(err).__name__}: {err}")
                    self._relay(on_progress)
                    yield out
        finally:
            for fut in pending:
                fut.cancel()

    def _relay(self, on_progress: OnProgress) -> None:
        while True:
            try:
                msg = self._events.get_nowait()
            except queue.Empty:
                return
            on_progress(ProgressEvent(*msg))


def _check_shared_paths(tasks: Sequence[SourceTask]) -> None:
    """On a cluster every host opens the same paths: refuse relative ones, which mean this host's folder."""
    for t in tasks:
        for path in (t.spec.path, t.dataset, t.spec.odometry):
            if path is not None and not Path(path).is_absolute():
                raise IngestError(path, "a relative path, which the cluster's workers cannot find",
                                  "pass absolute paths on the file system every worker shares")
