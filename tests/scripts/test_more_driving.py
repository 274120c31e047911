"""``scripts/more_driving.py``'s seed ensemble: the mean logit over seeds, cut at 0, per building and part."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("more_driving", ROOT / "scripts" / "more_driving.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["more_driving"] = module
    spec.loader.exec_module(module)
    return module


def _p(logit: float) -> float:
    return 1.0 / (1.0 + math.exp(-logit))


def _frames(logits: dict[int, list[float]]) -> pd.DataFrame:
    """Two GO frames and one NO GO frame of one test building, part ``sweep``, a row per seed and frame."""
    rows = []
    for seed, ls in logits.items():
        for i, (go, lg) in enumerate(zip((True, True, False), ls, strict=True)):
            rows.append({"run": f"fold-0/seed-{seed}", "building": "b1", "split": "test", "part": "sweep",
                         "frame_id": f"r:{i}", "go": go, "p_go": _p(lg), "cut": 0.5, "seed": seed})
    return pd.DataFrame(rows)


def test_the_ensemble_cuts_the_mean_logit_at_zero() -> None:
    md = _script()
    # seed 0 calls frame 1 NO GO (-1), seed 1 GO (+3): mean +1, GO; the NO GO frame: -2 and +1, mean -0.5, NO GO
    rows = md.ensemble_rows(_frames({0: [2.0, -1.0, -2.0], 1: [2.0, 3.0, 1.0]}))
    assert len(rows) == 1
    row = rows[0]
    assert (row["run"], row["building"], row["split"]) == ("fold-0/ensemble", "b1", "test")
    assert row["sweep_accuracy"] == pytest.approx(1.0)
    assert row["sweep_n"] == 3 and row["pooled_n"] == 3 and row["extra_n"] == 0
    assert math.isnan(row["extra_accuracy"])
    assert row["sweep_auroc"] == pytest.approx(1.0)
    # each seed alone is wrong on one frame
    for seed, ls in {0: [2.0, -1.0, -2.0], 1: [2.0, 3.0, 1.0]}.items():
        alone = md.ensemble_rows(_frames({seed: ls}))[0]
        assert alone["sweep_accuracy"] == pytest.approx(2 / 3)
    assert "sweep_encounters" not in row  # not counted: no seed rows given


def test_the_ensemble_takes_the_seeds_encounters() -> None:
    md = _script()
    seed_row = {"run": "fold-0/seed-1", "building": "b1", "sweep_encounters": 1, "extra_encounters": 0,
                "pooled_encounters": 1}
    row = md.ensemble_rows(_frames({0: [2.0, -1.0, -2.0], 1: [2.0, 3.0, 1.0]}), [seed_row])[0]
    assert (row["sweep_encounters"], row["extra_encounters"], row["pooled_encounters"]) == (1, 0, 1)
    summary = "\n".join(md.summary([row]))
    assert "1 below 0.75" not in summary and "accuracy 1.000" in summary and "median 1" in summary


def test_seeds_that_scored_other_frames_give_no_ensemble() -> None:
    md = _script()
    frames = _frames({0: [2.0, -1.0, -2.0], 1: [2.0, 3.0, 1.0]})
    frames = frames[~((frames.seed == 1) & (frames.frame_id == "r:2"))]
    with pytest.raises(SystemExit, match="not every seed scored the same frames"):
        md.ensemble_rows(frames)
