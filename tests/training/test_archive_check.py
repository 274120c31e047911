"""A `.pt2` model file from someone else never runs code: archives that torch would unpickle are refused unread.

Each hostile archive is built here from a real export of the tiny run (``gonogo-train export --format pt2``),
rewritten as a zip: a weight marked ``use_pickle`` and replaced by a pickle whose ``__reduce__`` runs a command
that creates a file, the same in the sample inputs (which torch re-reads with ``weights_only=False`` when the
restricted load fails), a custom-object constant, an AOTInductor folder.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from costmap.cli import app as map_app
from schemas.model_contract import ContractError
from training.archive_check import check_pt2_archive
from training.export import export_variant
from training.exported import open_exported

pytestmark = pytest.mark.slow


class _Touch:
    """Unpickling this runs ``touch <path>`` (what a hostile model file would do)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return os.system, (f"touch {self.path}",)


def _pickle_of(obj: object) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _rewrite(src: Path, dst: Path, edit: dict[str, bytes | None], add: dict[str, bytes] | None = None) -> None:
    """A copy of the zip ``src`` with the records named in ``edit`` (relative to its root folder) replaced (None:
    dropped) and ``add`` added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        root = zin.namelist()[0].split("/")[0]
        for info in zin.infolist():
            rel = info.filename.split("/", 1)[1] if "/" in info.filename else info.filename
            if rel in edit:
                if edit[rel] is not None:
                    zout.writestr(info.filename, edit[rel])  # type: ignore[arg-type]
                continue
            zout.writestr(info, zin.read(info))
        for rel, data in (add or {}).items():
            zout.writestr(f"{root}/{rel}", data)


@pytest.fixture(scope="module")
def good_pt2(tiny_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pt2") / "fc-RDF.pt2"
    export_variant(tiny_run, "fc-RDF", "pt2", out)
    return out


def _pickled_weight(good: Path, dst: Path, marker: Path) -> Path:
    with zipfile.ZipFile(good) as zf:
        cfg_name = next(n for n in zf.namelist() if n.endswith("data/weights/model_weights_config.json"))
        cfg = json.loads(zf.read(cfg_name))
    _, meta = sorted(cfg["config"].items())[0]
    meta["use_pickle"] = True
    _rewrite(good, dst, {"data/weights/model_weights_config.json": json.dumps(cfg).encode(),
                         f"data/weights/{meta['path_name']}": _pickle_of(_Touch(marker))})
    return dst


def test_a_weight_marked_use_pickle_runs_code_under_torch_and_is_refused_here(good_pt2: Path, tmp_path: Path
                                                                              ) -> None:
    marker = tmp_path / "pwned"
    bad = _pickled_weight(good_pt2, tmp_path / "m.pt2", marker)
    with pytest.raises(Exception):  # noqa: B017 - torch itself runs the command, then fails
        torch.export.load(str(bad))
    assert marker.exists(), "the test archive must really run code under torch.export.load"
    marker.unlink()
    with pytest.raises(ContractError, match=r"m\.pt2: refused: loading this \.pt2 would unpickle or run code .*"
                                            r"model_weights_config\.json marks .* use_pickle") as err:
        open_exported(bad)
    assert "take a model from others as ONNX" in str(err.value) and "re-export" in str(err.value)
    assert not marker.exists()


def test_gonogo_map_live_refuses_the_pickled_pt2_without_running_it(good_pt2: Path, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    bad = _pickled_weight(good_pt2, tmp_path / "m.pt2", marker)
    log = tmp_path / "log.mcap"
    log.write_bytes(b"\x89MCAP0\r\n")
    result = CliRunner().invoke(map_app, ["live", str(log), "--model", str(bad), "--out", str(tmp_path / "o")])
    assert result.exit_code == 1, result.output
    assert result.stderr.startswith(f"error: {bad}: refused: loading this .pt2 would unpickle")
    assert "Traceback" not in result.output
    assert not marker.exists() and not (tmp_path / "o" / "costmap.yaml").exists()


def test_sample_inputs_that_need_the_unrestricted_unpickler_are_refused(good_pt2: Path, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    bad = tmp_path / "s.pt2"
    _rewrite(good_pt2, bad, {"data/sample_inputs/model.pt": _pickle_of((_Touch(marker),))})
    with pytest.raises(ContractError, match=r"data/sample_inputs/model\.pt needs the unrestricted unpickler"):
        open_exported(bad)
    assert not marker.exists()


def test_pickled_constants_native_code_and_the_legacy_layout_are_refused(good_pt2: Path, tmp_path: Path) -> None:
    with zipfile.ZipFile(good_pt2) as zf:
        cfg = json.loads(zf.read(next(n for n in zf.namelist() if n.endswith("model_constants_config.json"))))
    cfg["config"]["evil"] = {"path_name": "custom_obj_0", "is_param": False, "use_pickle": False,
                             "tensor_meta": None}
    cases = {
        "c.pt2": ({"data/constants/model_constants_config.json": json.dumps(cfg).encode()},
                  {"data/constants/custom_obj_0": b"x"}, "stores 'evil' as a pickled object"),
        "a.pt2": ({}, {"data/aotinductor/model/model.so": b"\x7fELF"}, "compiled native code"),
        "l.pt2": ({"models/model.json": None}, {"serialized_state_dict.pt": b"x"}, "no exported program"),
    }
    for name, (edit, add, why) in cases.items():
        bad = tmp_path / name
        _rewrite(good_pt2, bad, edit, add)
        with pytest.raises(ContractError, match=why):
            check_pt2_archive(bad)


def test_a_clean_export_passes_the_check_and_loads(good_pt2: Path) -> None:
    check_pt2_archive(good_pt2)
    assert open_exported(good_pt2).image_size == 32
