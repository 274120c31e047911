"""README.md's "The workflow" shell block, run line by line on a tiny world, as a new user would type it.

The block is read from the README itself (so a changed example is the one tested), each line run in order in one
temporary folder through a shell, with the venv's ``bin`` first on ``PATH`` (the console commands ``pip install -e``
gives). Every line must exit 0 and leave the files the README says it makes. To fit a test (about 3 minutes on 2
cores) a few arguments are substituted, each listed in :data:`SUBSTITUTIONS` with why; nothing else is changed:

- the world is smaller (``--minutes 0.3`` for ``--minutes 2``, the camera at the 3 Hz ingest samples at, seed 1);
- the split's targets are ``--positives 5 --negatives 5`` (the README's are the defaults, 400 + 400);
- ``gonogo-data label`` starts the real labelling app on a free port; the test waits for it to answer, stops it,
  and stands in for the person with ``gonogo-data labels import sim/truth_labels.csv --queue ...`` (the README's
  "Labels from elsewhere"), as ``make demo`` does;
- training is ``--profile smoke`` (for ``cpu``), on the fc-RDF and unsup-RD variants only;
- the fold sweep (``--folds 3`` as written) runs with the same smoke profile and targets.
"""

from __future__ import annotations

import os
import re
import shlex
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SMOKE = "--profile smoke --set fc.subsets=RDF --set eval.unsup_subsets=RD"
TARGETS = "--positives 5 --negatives 5"

# (the README's text, what the test runs instead, why): each must occur in the block, so a README change that
# drops one fails here rather than silently testing the full-size world
SUBSTITUTIONS: tuple[tuple[str, str, str], ...] = (
    ("--minutes 2", "--minutes 0.3 --fps 3 --seed 1",
     "a tiny world: 10 recordings of 18 s, rendered at the ingest rate; seed 1, since 18 s of seed 0's drives reach "
     "almost no obstacle in building_c, and a fold needs NO GO frames in every split"),
    ("--val-buildings building_d", f"--val-buildings building_d {TARGETS}", "5 + 5 frames per split, not 400 + 400"),
    ("all -d ds --out runs/r1 --profile cpu", f"all -d ds --out runs/r1 {SMOKE}", "the smoke profile, 2 variants"),
    ("--folds 3 --seeds 0", f"--folds 3 --seeds 0 {TARGETS} {SMOKE}", "smoke folds with small sets"),
)
# what each step (by its command) leaves behind, as the README says
OUTPUTS = {
    "gonogo-data simulate": ["sim/world.json", "sim/truth_labels.csv", "sim/building_e/rec_000.bag"],
    "gonogo-data ingest": ["ds/recordings.parquet", "ds/frames"],
    "gonogo-data split": ["ds/split.json"],
    "gonogo-data sets": [f"ds/sets/{s}/labeled.parquet" for s in ("train", "val", "test")],
    "gonogo-train all": ["runs/r1/table4.md", "runs/r1/fc-RDF/README.md", "runs/r1/fc-RDF/metrics.json"],
    "gonogo-train sweep": ["cv/sweep.json", "cv/table4.md"],
    "gonogo-train export": ["fc-RDF.onnx"],
    "gonogo-map live": ["live/e0/costmap.png", "live/e0/live.parquet"],
}


def workflow_lines() -> list[str]:
    """The commands of the ```bash block(s) of README.md's "The workflow" section, comments dropped."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## The workflow\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```bash\n(.*?)^```", section, flags=re.S | re.M)
    lines = [ln.split("#", 1)[0].strip() for b in blocks for ln in b.splitlines()]
    return [ln for ln in lines if ln]


def substituted(lines: list[str]) -> list[str]:
    joined = "\n".join(lines)
    for old, new, _why in SUBSTITUTIONS:
        assert joined.count(old) == 1, f"README workflow no longer has {old!r}: update SUBSTITUTIONS"
        joined = joined.replace(old, new)
    return joined.splitlines()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _label_app(line: str, cwd: Path, env: dict[str, str]) -> None:
    """Start `gonogo-data label` as written (plus a free --port), wait until the app answers, stop it; then label
    every queue with the simulation's truth, as a person would."""
    port = _free_port()
    proc = subprocess.Popen([*shlex.split(line), "--port", str(port)], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline, ok = time.monotonic() + 60, False
        while time.monotonic() < deadline and proc.poll() is None and not ok:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/_stcore/health", timeout=2) as r:
                    ok = r.status == 200
            except OSError:
                time.sleep(0.5)
        assert ok, f"{line}: the labelling app did not answer on port {port} (exit {proc.poll()})"
    finally:
        proc.terminate()
        out = proc.communicate(timeout=30)[0]
    assert "error" not in out.lower(), out
    for queue in ("train", "val", "test"):
        _run(f"gonogo-data labels import sim/truth_labels.csv -d ds --annotator alice --queue {queue}", cwd, env)


def _run(line: str, cwd: Path, env: dict[str, str]) -> None:
    proc = subprocess.run(line, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=400,
                          check=False)
    assert proc.returncode == 0, f"README line failed (exit {proc.returncode}): {line}\n{proc.stdout}\n{proc.stderr}"


@pytest.mark.slow
def test_readme_workflow_runs_as_written_on_a_tiny_world(tmp_path: Path) -> None:
    lines = workflow_lines()
    assert lines[0].startswith("gonogo-data simulate") and len(lines) == 10, lines
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", "HF_HUB_OFFLINE": "1"}
    for line in substituted(lines):
        command = " ".join(line.split()[:2])
        if command == "gonogo-data label":
            _label_app(line, tmp_path, env)
        else:
            _run(line, tmp_path, env)
        for rel in OUTPUTS.get(command, []):
            assert (tmp_path / rel).exists(), f"{line}: the README says it makes {rel}; it is not there"
