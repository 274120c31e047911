"""A CPU-bound neighbour for the kill tests: they must hold on a busy machine, not only an idle one.

The load is one separate Python process spinning in ``while True: pass`` (one core of the CI's two, at the
default priority), started before the module's first test and killed after its last. Timing windows that a kill
test relies on then move the way they do on a loaded machine (the reference ingest, which sets the kill times,
runs under the same load).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

SPIN = "while True:\n    pass\n"


@pytest.fixture(scope="module")
def cpu_load() -> Iterator[subprocess.Popen[bytes]]:
    """One busy process beside the tests of a module."""
    proc = subprocess.Popen([sys.executable, "-c", SPIN])
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()
