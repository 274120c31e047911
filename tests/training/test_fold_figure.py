"""The fold sweep's picture: drawn from the per-building scores, nothing written without a drawn variant."""

from __future__ import annotations

from pathlib import Path

from training.fold_figure import buildings_figure
from training.fold_table import BuildingScore


def _score(variant: str, building: str, seed: int, acc: float, split: str = "test", rule: str = "own") -> BuildingScore:
    return BuildingScore(variant=variant, method="near-unsupervised", rule=rule, fold=0, seed=seed,
                         building=building, split=split, n=20, n_go=10, n_no_go=10, accuracy=acc, recall_go=acc,
                         recall_no_go=acc, auroc=acc, chance_flagged=acc < 0.5)


def test_the_figure_draws_every_test_building_of_the_drawn_variants(tmp_path: Path) -> None:
    scores = [_score(v, b, s, a) for v in ("fc-RDF", "unsup-RD") for s in (0, 1)
              for b, a in (("building_a", 0.9), ("building_b", 0.6), ("building_c", 0.4))]
    scores += [_score("fc-RDF", "building_d", 0, 0.8, split="val"), _score("fc-RDF", "building_d", 0, 0.9, "val",
                                                                        "p05-down")]
    scores += [_score("fc-RDF", b, s, 0.95, rule="p05-down") for s in (0, 1) for b in ("building_a", "building_b")]
    path = buildings_figure(tmp_path / "figures" / "buildings.png", scores, "a title")
    assert path is not None and path.read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in path.parent.iterdir()] == ["buildings.png"]  # written atomically, no temp file left


def test_nothing_is_written_without_a_drawn_variant(tmp_path: Path) -> None:
    path = tmp_path / "buildings.png"
    assert buildings_figure(path, [_score("trivial-x", "building_a", 0, 0.7)], "t") is None
    assert not path.exists()
