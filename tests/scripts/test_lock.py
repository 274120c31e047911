"""``scripts/lock.py --check``: the locks agree with ``pyproject.toml``, and each way they can disagree is named."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _copy(tmp_path: Path) -> Path:
    """A copy of what the check reads: pyproject.toml, both locks and the script."""
    (tmp_path / "scripts").mkdir()
    shutil.copy(ROOT / "scripts" / "lock.py", tmp_path / "scripts" / "lock.py")
    for name in ("pyproject.toml", "requirements.lock", "requirements-dev.lock"):
        shutil.copy(ROOT / name, tmp_path / name)
    return tmp_path


def _check(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(root / "scripts" / "lock.py"), "--check"], capture_output=True,
                          text=True, check=False, timeout=60)


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_the_locks_agree_with_pyproject() -> None:
    proc = _check(ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "agree with pyproject.toml" in proc.stdout


def test_the_old_zstandard_conflict_cannot_come_back(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    _edit(root / "pyproject.toml", '"lz4>=4.4,<5",', '"lz4>=4.4,<5",\n    "zstandard>=0.25,<0.26",')
    proc = _check(root)
    assert proc.returncode == 1
    assert "zstandard==0.26.0 does not satisfy zstandard<0.26,>=0.25 (needed by pyproject.toml)" in proc.stderr


def test_a_requirement_without_a_pin_is_named(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    lock = root / "requirements.lock"
    lock.write_text("".join(line + "\n" for line in lock.read_text().splitlines()
                            if not line.startswith("typer==")))
    proc = _check(root)
    assert proc.returncode == 1
    assert "requirements.lock: typer" in proc.stderr and "is not pinned" in proc.stderr


def test_a_dev_tool_in_the_runtime_lock_is_refused(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    dev = (root / "requirements-dev.lock").read_text()
    pytest_pin = next(line for line in dev.splitlines() if line.startswith("pytest=="))
    with (root / "requirements.lock").open("a") as fh:
        fh.write(pytest_pin + "\n")
    proc = _check(root)
    assert proc.returncode == 1
    assert "pytest: pinned in both" in proc.stderr


@pytest.mark.parametrize("name", ["requirements.lock", "requirements-dev.lock"])
def test_a_missing_lock_says_how_to_make_it(tmp_path: Path, name: str) -> None:
    root = _copy(tmp_path)
    (root / name).unlink()
    proc = _check(root)
    assert proc.returncode == 1
    assert f"error: {name}: missing; run python scripts/lock.py" in proc.stderr
