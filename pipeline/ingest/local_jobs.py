"""``--jobs N``: N sources at once on this machine, in N worker processes.

The workers are forked from a ``forkserver`` that has the ingest imported once (it starts in about a second;
each worker then in milliseconds, without the driver's threads) and live for the whole call: each takes one
source at a time from the driver through a pipe of its own, runs :func:`pipeline.ingest.tasks.run_task` on it and
sends back its progress events and then its outcome
(the readers' one-time set-up is paid once per worker, not per source).

Killed, a worker takes only the source it was ingesting with it: the driver sees the process end before the
outcome came, reports that source as failed (re-running resumes it), starts another worker if sources are left
and goes on. What a killed worker leaves are temporary files named for it (see :mod:`schemas.io`), which the next
ingest sweeps, and perhaps images or a part that no row references yet, which the re-run rewrites: the row is
only ever written by the driver. Each worker also holds a *lifeline*, a pipe the driver never writes to: when the
driver dies (killed, too) the pipe closes and the worker kills itself at once, so that no orphan keeps writing
into the dataset.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import threading
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path

from pipeline.ingest.tasks import EventBoard, OnProgress, ProgressEvent, SourceOutcome, SourceTask, lost, run_task

_CTX = mp.get_context("forkserver")
_CTX.set_forkserver_preload(["pipeline.ingest.local_jobs"])


@dataclass
class _Worker:
    """A worker process, its pipe for tasks and messages, its lifeline and the task it is on (None: idle)."""

    proc: BaseProcess
    conn: Connection
    lifeline: Connection
    task: SourceTask | None = None
    answer: SourceOutcome | None = None

    def close(self) -> None:
        self.proc.join()
        self.conn.close()
        self.lifeline.close()


class LocalProcesses:
    """Up to ``jobs`` sources at once, in as many worker processes."""

    concurrent = True

    def __init__(self, jobs: int) -> None:
        self.jobs = max(1, jobs)

    def run(self, tasks: Sequence[SourceTask], on_progress: OnProgress) -> Iterator[SourceOutcome]:
        queue = deque(tasks)
        workers: list[_Worker] = []
        try:
            while queue or any(w.task is not None for w in workers):
                for w in [w for w in workers if w.task is None]:
                    if queue and not _give(w, queue):  # it died while idle: another takes its place
                        w.close()
                        workers.remove(w)
                while queue and len(workers) < min(self.jobs, len(tasks)):
                    w = _start()
                    workers.append(w)
                    _give(w, queue)
                owner: dict[Connection | int, _Worker] = {w.conn: w for w in workers if w.task is not None}
                owner.update({w.proc.sentinel: w for w in workers if w.task is not None})
                for ready in wait(list(owner)):
                    w = owner[ready]  # type: ignore[index]
                    if w.task is None:  # its pipe and its process were both ready: seen already
                        continue
                    if _read(w, on_progress) and w.answer is None:
                        continue  # progress only: still at work
                    task, out = w.task, w.answer
                    w.task = w.answer = None
                    if out is None:  # the process ended without an answer: it died
                        w.close()
                        workers.remove(w)
                        out = lost(task, _exit_reason(w.proc.exitcode))
                    yield out
        finally:
            for w in workers:
                if w.task is None and w.proc.is_alive():
                    try:
                        w.conn.send(None)  # done: the worker returns
                    except OSError:
                        w.proc.terminate()
                elif w.proc.is_alive():  # interrupted mid-task
                    w.proc.terminate()
                w.close()


def _start() -> _Worker:
    mine, theirs = _CTX.Pipe(duplex=True)
    life_r, life_w = _CTX.Pipe(duplex=False)
    proc = _CTX.Process(target=_worker, args=(theirs, life_r, str(Path.cwd()), os.environ.get("GONOGO_DEBUG", "")),
                        name="gonogo-ingest-worker", daemon=True)
    proc.start()
    theirs.close()
    life_r.close()
    return _Worker(proc, mine, life_w)


def _give(w: _Worker, queue: deque[SourceTask]) -> bool:
    """Send the next task to an idle worker; False (the task stays queued) if its pipe is closed."""
    task = queue.popleft()
    try:
        w.conn.send(task)
    except OSError:
        queue.appendleft(task)
        return False
    w.task = task
    return True


def _read(w: _Worker, on_progress: OnProgress) -> bool:
    """Take every message waiting from a worker; False once its pipe is closed (the worker ended)."""
    try:
        while w.conn.poll():
            msg = w.conn.recv()
            if isinstance(msg, ProgressEvent):
                on_progress(msg)
            elif isinstance(msg, SourceOutcome):
                w.answer = msg
                return True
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


def _worker(conn: Connection, lifeline: Connection, cwd: str, debug: str) -> None:
    """A worker process: ingest the sources the driver sends, one at a time, until it sends None.

    It works in the driver's folder and with its ``--debug`` (the forkserver it comes from may have started
    earlier, elsewhere), so that relative paths mean what they mean to the driver.
    """
    os.chdir(cwd)
    os.environ["GONOGO_DEBUG"] = debug
    threading.Thread(target=_hold, args=(lifeline,), name="gonogo-lifeline", daemon=True).start()
    lock = threading.Lock()

    def send(msg: object) -> None:
        with lock:
            conn.send(msg)

    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        send(run_task(task, EventBoard(task.index, send)))


def _hold(lifeline: Connection) -> None:
    """Kill this worker the moment the driver's end of its lifeline closes (the driver died)."""
    with contextlib.suppress(EOFError, OSError):
        lifeline.recv()  # the driver sends nothing: this returns only when the pipe closes
    os.kill(os.getpid(), signal.SIGKILL)
