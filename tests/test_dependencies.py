"""Every runtime dependency in ``pyproject.toml`` is imported by the package; a library only tests use is ``dev``.

A distribution counts as imported when some module of the installed packages (lazy imports inside functions
included) imports one of the modules that distribution installs (from its ``RECORD``).
"""

from __future__ import annotations

import ast
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement

from schemas.extras import EXTRAS

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]


def _imported_modules(packages: list[str]) -> set[str]:
    """Every module named by an absolute import in ``packages``, with each ``from M import x`` as M and M.x."""
    names: set[str] = set()
    for package in packages:
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    names.update(a.name for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names.add(node.module)
                    names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _modules_of(distribution: str) -> set[str]:
    """Dotted names of the modules a distribution installs."""
    out: set[str] = set()
    for file in metadata.distribution(distribution).files or []:
        parts = file.parts
        if file.suffix == ".py":
            parts = (*parts[:-1], file.stem) if file.stem != "__init__" else parts[:-1]
        elif file.suffix == ".so" or ".cpython-" in file.name:
            parts = (*parts[:-1], file.name.split(".")[0])
        else:
            continue
        if parts and not parts[0].endswith((".dist-info", ".data")) and parts[0] != "..":
            out.add(".".join(parts))
    return out


def _requirements(key: str) -> list[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    if key == "dependencies":
        return [Requirement(r).name for r in project["dependencies"]]
    return [Requirement(r).name for r in project["optional-dependencies"][key]]


def test_every_runtime_dependency_is_imported_by_the_package() -> None:
    imported = _imported_modules(PACKAGES)
    unused = [name for name in _requirements("dependencies") if not _modules_of(name) & imported]
    assert unused == [], (f"runtime dependencies no package module imports: {unused}; move them to the dev extra "
                          "(or drop them) and run python scripts/lock.py")


def test_every_optional_extra_is_imported_by_the_package() -> None:
    # an extra's modules are imported by schemas.extras.require_extra (by name), the rest by plain imports
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert set(EXTRAS) == set(project["optional-dependencies"]) - {"dev"}
    for extra, modules in EXTRAS.items():
        imported = _imported_modules(PACKAGES) | set(modules)
        unused = [name for name in _requirements(extra) if not _modules_of(name) & imported]
        assert unused == [], f"the {extra} extra holds {unused}, which no package module imports"
        # dask[distributed] installs `distributed` through dask's own extra: any installed distribution will do
        missing = [m for m in modules if m not in metadata.packages_distributions()]
        assert missing == [], f"schemas.extras.EXTRAS[{extra!r}] names {missing}, which nothing installs"


def test_the_mcap_decoders_are_for_the_tests_only() -> None:
    runtime, dev = set(_requirements("dependencies")), set(_requirements("dev"))
    assert {"mcap-ros1-support", "mcap-ros2-support"} <= dev
    assert not {"mcap-ros1-support", "mcap-ros2-support"} & runtime
