"""A missing extra is one line saying what to install, shown by making its module fail to import in a subprocess.

Nothing is uninstalled: a ``sitecustomize`` on ``PYTHONPATH`` puts a finder first on ``sys.meta_path`` that refuses
the named modules, as a machine without the extra would.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from schemas.extras import EXTRAS, MissingExtraError, require_extra

SHIM = '''
import os, sys
BLOCKED = set(os.environ["GONOGO_TEST_BLOCKED"].split(","))
class _Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _Refuse())
'''


def _run_without(tmp_path: Path, blocked: str, args: list[str]) -> subprocess.CompletedProcess[str]:
    shim = tmp_path / "shim"
    shim.mkdir(exist_ok=True)
    (shim / "sitecustomize.py").write_text(SHIM)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shim), os.environ.get("PYTHONPATH", "")]),
           "GONOGO_TEST_BLOCKED": blocked}
    env.pop("GONOGO_DEBUG", None)
    return subprocess.run(args, capture_output=True, text=True, env=env, check=False, timeout=300, cwd=tmp_path)


def test_export_to_onnx_without_the_deploy_extra_says_what_to_install(tmp_path: Path) -> None:
    script = Path(sys.executable).parent / "gonogo-train"
    proc = _run_without(tmp_path, "onnxscript", [str(script), "export", "--model", str(tmp_path / "run"),
                                                  "--variant", "fc-RDF", "--format", "onnx",
                                                  "--out", str(tmp_path / "m.onnx")])
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == ["error: --format onnx: needs the deploy extra (No module named 'onnxscript'); install it with "
                     "pip install -e '.[deploy]' in the gonogo-data clone"]
    assert not (tmp_path / "m.onnx").exists()


def test_the_dask_executor_without_the_cluster_extra_says_what_to_install(tmp_path: Path) -> None:
    code = ("from pipeline.ingest.dask_jobs import DaskExecutor\n"
            "from schemas.extras import MissingExtraError\n"
            "try:\n    DaskExecutor(jobs=1, scheduler=None).__enter__()\n"
            "except MissingExtraError as err:\n    print(err)\n")
    proc = _run_without(tmp_path, "distributed", [sys.executable, "-c", code])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == ("--executor dask: needs the cluster extra (No module named 'distributed'); "
                                   "install it with pip install -e '.[cluster]' in the gonogo-data clone")


def test_require_extra_passes_when_installed() -> None:
    require_extra("deploy", "--format onnx", ("onnxruntime",))


def test_an_unimportable_module_is_a_missing_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(EXTRAS, "deploy", ("no_such_module_of_gonogo",))
    with pytest.raises(MissingExtraError, match=r"^x: needs the deploy extra .*pip install -e '\.\[deploy\]'"):
        require_extra("deploy", "x")
