"""The kit's place in the package graph: it imports no stage, and no stage imports another's CLI kit.

The command lines of every stage use :mod:`clikit`, and ``gonogo-data`` mounts the simulator's command; a kit
inside one stage would make the stages import each other (``pipeline`` -> ``simulator`` -> ``pipeline``).
"""

from __future__ import annotations

import ast
from pathlib import Path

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
