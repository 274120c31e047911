"""The kit's place in the package graph: it imports no stage, and no stage imports another's CLI kit; the import
contracts of ``pyproject.toml`` (``lint-imports``) hold, and break when a forbidden import is added.

The command lines of every stage use :mod:`clikit`, and ``gonogo-data`` mounts the simulator's command; a kit
inside one stage would make the stages import each other (``pipeline`` -> ``simulator`` -> ``pipeline``).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STAGES = ("pipeline", "simulator", "labeling_app", "training", "costmap")


def _imported_packages(package: str) -> dict[str, set[str]]:
    """Top-level package of every absolute import in ``package``'s modules, per module path."""
    out: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
        out[str(path.relative_to(ROOT))] = names
    return out


def test_clikit_imports_no_stage_package() -> None:
    offenders = {m: sorted(n & set(STAGES)) for m, n in _imported_packages("clikit").items() if n & set(STAGES)}
    assert offenders == {}


def test_the_simulator_imports_nothing_from_the_pipeline() -> None:
    # pipeline/cli.py mounts `gonogo-data simulate`, so the simulator importing the pipeline would be a cycle
    offenders = [m for m, n in _imported_packages("simulator").items() if "pipeline" in n]
    assert offenders == []


def test_no_module_imports_the_old_kit_location() -> None:
    hits = [str(p.relative_to(ROOT)) for pkg in (*STAGES, "clikit", "benchmarks", "scripts", "tests")
            for p in (ROOT / pkg).rglob("*.py") if "pipeline.cli_common" in p.read_text(encoding="utf-8")
            and p != Path(__file__).resolve()]
    assert hits == []


PACKAGES = ("simulator", "pipeline", "labeling_app", "training", "costmap", "schemas", "clikit")


def _lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run([str(exe), "--config", str(root / "pyproject.toml"), "--no-cache", "--no-logo"], cwd=root,
                          env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True, text=True, timeout=300,
                          check=False)


def test_the_import_contracts_hold() -> None:
    # the README's directions, the command-line kit only in command lines, no circle (pyproject.toml)
    res = _lint_imports(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "3 kept, 0 broken" in res.stdout


@pytest.mark.parametrize(("module", "added", "broken"), [
    ("pipeline/curation/ranking.py", "import training.ranking", "Stages import down the data flow only"),
    ("schemas/tables.py", "import pipeline.errors", "Stages import down the data flow only"),
    ("training/data.py", "import labeling_app.data", "Stages import down the data flow only"),
    ("pipeline/curation/sets.py", "from clikit import make_progress", "Only command lines import the command-line kit"),
    ("pipeline/labels/store.py", "import pipeline.labels.io", "No import circle"),
])
def test_an_added_forbidden_import_breaks_the_contract(tmp_path: Path, module: str, added: str, broken: str) -> None:
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    assert _lint_imports(tmp_path).returncode == 0  # the copy as it is keeps them
    target = tmp_path / module
    target.write_text(target.read_text(encoding="utf-8") + f"\n{added}  # noqa\n", encoding="utf-8")
    res = _lint_imports(tmp_path)
    assert res.returncode == 1, res.stdout
    assert "1 broken" in res.stdout
    assert f"{broken}" in res.stdout.split("Broken contracts")[-1]
