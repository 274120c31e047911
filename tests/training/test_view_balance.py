"""fc.go_resample=view: the FC layer's GO examples redrawn so that r (upper over lower half luminance) follows the
NO GO examples'."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from schemas.layout import RunLayout
from tests.training.gonet_fixtures import TINY
from training.checkpoint import load_checkpoint
from training.cli import app
from training.config import FCConfig
from training.errors import ConfigError
from training.view_balance import BINS, resample_go, upper_lower_ratio


def test_upper_lower_ratio_reads_the_two_halves() -> None:
    img = torch.zeros(2, 3, 8, 8, dtype=torch.uint8)
    img[0, :, :4] = 200  # a bright upper half over a darker floor
    img[0, :, 4:] = 50
    img[1] = 100  # even
    assert upper_lower_ratio(img) == pytest.approx([4.0, 1.0])


def test_resample_go_follows_the_no_go_views_and_keeps_the_counts() -> None:
    rng = np.random.default_rng(0)
    r = np.concatenate([rng.normal(0.85, 0.15, 600), rng.normal(1.0, 0.15, 400)])  # GO lower, NO GO higher
    go = np.arange(1000) < 600
    keep = resample_go(r, go, seed=3)
    assert keep.size == 1000 and sorted(keep[:400]) == list(range(600, 1000))  # every NO GO once, first
    picked = keep[400:]
    assert go[picked].all() and picked.size == 600
    edges = np.quantile(r, np.linspace(0, 1, BINS + 1))[1:-1]
    hist = [np.bincount(np.searchsorted(edges, r[ix]), minlength=BINS) / ix.size
            for ix in (np.flatnonzero(go), picked, np.flatnonzero(~go))]
    before, after = np.abs(hist[0] - hist[2]).sum(), np.abs(hist[1] - hist[2]).sum()
    assert after < 0.3 * before  # the GO examples' views move to the NO GO examples'
    assert np.median(r[picked]) > np.median(r[go]) + 0.1
    assert np.array_equal(resample_go(r, go, seed=3), keep)  # seeded
    with pytest.raises(ValueError, match="both classes"):
        resample_go(r, np.ones(1000, bool), seed=0)
    with pytest.raises(ValueError, match="ratios for"):
        resample_go(r[:5], go, seed=0)


def test_go_resample_is_a_checked_setting() -> None:
    assert FCConfig().go_resample == "none"
    with pytest.raises(ConfigError, match=r"fc\.go_resample"):
        FCConfig(go_resample="colour")


def test_fc_stage_with_go_resample_view_refits_on_the_same_backbone(run_copy: Path) -> None:
    before = load_checkpoint(RunLayout(run_copy).checkpoint("fc-RDF"), "fc")
    args = ["fc", "--out", str(run_copy)]
    for item in (*TINY, "fc.go_resample=view", "fc.subsets=RDF"):
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "GO fit examples redrawn to the NO GO examples' views (fc.go_resample=view)" in result.output
    after = load_checkpoint(RunLayout(run_copy).checkpoint("fc-RDF"), "fc")
    assert after.train_config.fc.go_resample == "view" and before.train_config.fc.go_resample == "none"
