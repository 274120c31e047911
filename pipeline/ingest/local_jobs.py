"""``--jobs N``: N sources at once on this machine, each in a worker process of its own.

A worker is a process forked from a ``forkserver`` that has the ingest imported once (so a worker starts in
milliseconds, without the threads of the driver); it runs :func:`pipeline.ingest.jobs.run_task` for one source and
sends its progress events and then its outcome to the driver through a pipe of its own. Killed, it takes only its
source with it: the driver sees the process end without an outcome, reports that source as failed (re-running
resumes it) and goes on with the others. What a killed worker leaves are temporary files named for it (see
:mod:`schemas.io`), which the next ingest sweeps, and perhaps images or a part no row references yet, which the
re-run rewrites: the row is only ever written by the driver. A worker whose driver dies (killed, too) sees its pipe
close and kills itself at once, so that no orphan keeps writing into the dataset.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
from collections.abc import Iterator, Sequence
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path

from pipeline.ingest.jobs import EventBoard, OnProgress, ProgressEvent, SourceOutcome, SourceTask, lost, run_task

_CTX = mp.get_context("forkserver")
_CTX.set_forkserver_preload(["pipeline.ingest.local_jobs"])


class LocalProcesses:
    """Up to ``jobs`` sources at once, one worker process per source."""

    concurrent = True

    def __init__(self, jobs: int) -> None:
        self.jobs = max(1, jobs)

    def run(self, tasks: Sequence[SourceTask], on_progress: OnProgress) -> Iterator[SourceOutcome]:
        queue = list(reversed(tasks))
        running: dict[Connection, tuple[SourceTask, BaseProcess]] = {}
        answers: dict[int, SourceOutcome] = {}
        try:
            while queue or running:
                while queue and len(running) < self.jobs:
                    task = queue.pop()
                    mine, theirs = _CTX.Pipe(duplex=True)
                    worker: BaseProcess = _CTX.Process(
                        target=_worker, args=(theirs, task, str(Path.cwd()), _debug()),
                        name=f"gonogo-ingest-{task.index}", daemon=True)
                    worker.start()
                    theirs.close()
                    running[mine] = (task, worker)
                owner: dict[Connection | int, Connection] = {c: c for c in running}
                owner.update({p.sentinel: c for c, (_t, p) in running.items()})
                for ready in wait(list(owner)):
                    conn = owner[ready]  # type: ignore[index]
                    if conn not in running:  # its pipe and its process were both ready: done already
                        continue
                    task, proc = running[conn]
                    if _read(conn, task, on_progress, answers) and proc.is_alive():
                        continue
                    proc.join()
                    conn.close()
                    del running[conn]
                    yield answers.pop(task.index) if task.index in answers else lost(task, _exit_reason(proc.exitcode))
        finally:
            for conn, (_task, proc) in running.items():  # interrupted: stop the workers left
                if proc.is_alive():
                    proc.terminate()
                proc.join()
                conn.close()


def _read(conn: Connection, task: SourceTask, on_progress: OnProgress, answers: dict[int, SourceOutcome]) -> bool:
    """Take every message waiting on a worker's pipe; False once the pipe is closed (the worker ended)."""
    try:
        while conn.poll():
            msg = conn.recv()
            if isinstance(msg, ProgressEvent):
                on_progress(msg)
            elif isinstance(msg, SourceOutcome):
                answers[task.index] = msg
    except (EOFError, OSError):
        return False
    return True


def _exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"its worker process was killed by {name}"
    return f"its worker process exited with code {code}"


def _debug() -> str:
    return os.environ.get("GONOGO_DEBUG", "")


def _worker(conn: Connection, task: SourceTask, cwd: str, debug: str) -> None:
    """A worker process: ingest ``task``'s source and send the events and the outcome to the driver.

    It works in the driver's folder and with its ``--debug`` (the forkserver it comes from may have started
    earlier, elsewhere), so that relative paths mean what they mean to the driver.
    """
    os.chdir(cwd)
    os.environ["GONOGO_DEBUG"] = debug
    lock = threading.Lock()

    def send(msg: object) -> None:
        with lock:
            conn.send(msg)

    threading.Thread(target=_lifeline, args=(conn,), name="gonogo-lifeline", daemon=True).start()
    outcome = run_task(task, EventBoard(task.index, send))
    send(outcome)
    conn.close()


def _lifeline(conn: Connection) -> None:
    """Kill this worker the moment its driver's end of the pipe closes (the driver died)."""
    try:
        while True:
            conn.recv()  # the driver sends nothing: this returns only when the pipe closes
    except (EOFError, OSError):
        pass
    if not conn.closed:  # closed by this worker itself once it is done
        os.kill(os.getpid(), signal.SIGKILL)
