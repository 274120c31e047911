"""Model cards: Hugging Face front matter that parses and states exactly the metrics of metrics.json."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from schemas.layout import RunLayout
from training.card import (
    CARD_METRICS,
    HUB_METRICS,
    architecture_notes,
    backbone_stages,
    check_hub_dataset_id,
    read_front_matter,
    write_model_card,
)
from training.checkpoint import load_backbone
from training.config import ModelConfig, resolve_config


def _check(card: Path, metrics: dict[str, object]) -> dict[str, object]:
    text = card.read_text()
    assert text.startswith("---\n")
    header = yaml.safe_load(text.split("\n---\n", 1)[0][4:])
    assert header == read_front_matter(card)
    assert header["license"] and header["tags"] and header["datasets"] and header["metrics"]
    results = header["model-index"][0]["results"][0]
    assert results["task"]["type"] == "image-classification" and results["dataset"]["split"] == "test"
    by_name = {m["name"]: m for m in results["metrics"]}
    # every metric a Hub metric id, told apart by its name (recall of GO, recall of NO GO: both `recall`)
    assert len(by_name) == len(results["metrics"])
    assert {m["type"] for m in results["metrics"]} <= set(HUB_METRICS) and set(header["metrics"]) <= set(HUB_METRICS)
    for key, (mtype, name) in CARD_METRICS.items():
        if metrics.get(key) is not None:
            assert by_name[name]["type"] == mtype and by_name[name]["value"] == metrics[key]
    return header


def test_cards_of_every_variant_match_metrics(tiny_run: Path) -> None:
    run = RunLayout(tiny_run)
    for variant in ("fc-RDF", "fc-R", "unsup-RD"):
        metrics = json.loads(run.metrics(variant).read_text())
        _check(run.model_card(variant), metrics)
        body = run.model_card(variant).read_text()
        info = json.loads(run.config_json.read_text())
        for split in ("train", "test"):
            assert info["data"]["splits"][split]["labels_fingerprint"] in body
            assert info["data"]["splits"][split]["split_fingerprint"] in body
        assert "v_th" in body and "| past | 5 |" in body  # Algorithm 1 parameters from recordings.parquet
        assert '"image_size": 32' in body  # the full config
        assert "gonogo-data 0.1.0" in body and "Intended use" in body and "Limitations" in body
        assert "gamma" in body  # the held-out building


def test_write_model_card_for_a_baseline(run_copy: Path) -> None:
    run = RunLayout(run_copy)
    metrics = {"variant": "trivial", "method": "trivial", "features": "pixels", "accuracy": 0.5,
               "precision": 0.25, "recall": 1.0, "f1": 0.4, "recall_go": 1.0, "recall_no_go": 0.0,
               "auroc": None, "hz_batch1": 10.0, "hz_batched": 100.0, "peak_mem_mb": 3.0, "n_test": 10,
               "notes": "a baseline"}
    card = write_model_card(run, "trivial", metrics, summary="Thumbnail pixels and a logistic regression.")
    header = _check(card, metrics)
    names = [m["name"] for m in header["model-index"][0]["results"][0]["metrics"]]
    assert "AUROC" not in names and "Test accuracy" in names
    assert {"Recall of GO", "Recall of NO GO"} <= set(names)
    by_name = {m["name"]: m for m in header["model-index"][0]["results"][0]["metrics"]}
    assert by_name["Recall of NO GO"]["type"] == by_name["Recall of GO"]["type"] == "recall"
    assert by_name["Recall of NO GO"]["args"] == {"pos_label": "no_go"}
    assert by_name["Recall of GO"]["args"] == {"pos_label": "go"} and "args" not in by_name["Test accuracy"]
    body = card.read_text().split("\n---\n", 1)[1]
    assert body.startswith("\n# Baseline `trivial` of Table IV")
    assert "Thumbnail pixels" in body and "baseline" in header["tags"] and "gonet" not in header["tags"]
    assert "GAN" not in body.split("<details>")[0] and "Gen^-1" not in body  # no GONet text on a baseline


def test_gonet_cards_list_where_they_follow_the_authors_code(tiny_run: Path) -> None:
    body = RunLayout(tiny_run).model_card("fc-RDF").read_text()
    assert "# GONet variant `fc-RDF`" in body and "GAN pool:" in body
    for note in architecture_notes(resolve_config("cpu").to_dict()["model"]):
        assert note in body
    assert "Generator output: tanh" in body  # the cpu profile's, stated as neither the table's nor the code's


def test_architecture_notes_name_every_difference_from_tables_1_to_3() -> None:
    paper = architecture_notes(resolve_config("paper").to_dict()["model"])
    text = "\n".join(paper)
    assert len(paper) == 4 and all(n.startswith("- ") for n in paper)
    assert "Generator output: linear, as in the authors' code" in text
    assert "Gen^-1 activations: ReLU, as in the authors' code" in text
    assert "Batch norm after the generator's first FC layer" in text
    assert "No batch norm on the first convolution of Dis and Gen^-1" in text and "last deconvolution" in text
    other = "\n".join(architecture_notes({**ModelConfig(gen_output="tanh", invgen_activation="elu").__dict__}))
    assert "Generator output: tanh" in other and "Gen^-1 activations: ELU, as Table III" in other


def test_card_names_the_hub_dataset_id_or_says_the_folder_is_a_fallback(run_copy: Path) -> None:
    run = RunLayout(run_copy)
    metrics = {"variant": "trivial", "method": "trivial", "features": "pixels", "accuracy": 0.5, "n_test": 10}
    folder = Path(json.loads(run.config_json.read_text())["data"]["path"]).name
    header = read_front_matter(write_model_card(run, "trivial", metrics))
    assert header["datasets"] == [folder]
    entry = header["model-index"][0]["results"][0]["dataset"]
    assert entry["type"] == folder and "is a local folder name, not a Hub dataset id" in entry["name"]
    assert "not a Hub dataset id (none was given: pass `--hub-dataset-id OWNER/NAME`" in run.model_card(
        "trivial").read_text()

    info = json.loads(run.config_json.read_text())
    run.config_json.write_text(json.dumps({**info, "hub_dataset_id": "my-lab/gonogo-office"}))
    card = write_model_card(run, "trivial", metrics)
    header = read_front_matter(card)
    assert header["datasets"] == ["my-lab/gonogo-office"]
    entry = header["model-index"][0]["results"][0]["dataset"]
    assert entry["type"] == "my-lab/gonogo-office" and "folder" not in entry["name"]
    assert "- Dataset: `my-lab/gonogo-office` on the Hub, made from" in card.read_text()


def test_check_hub_dataset_id() -> None:
    for good in ("my-lab/gonogo-office", "gonogo", "a.b_c/d-e.f"):
        assert check_hub_dataset_id(good) == good
    for bad in ("", "a/b/c", "/x", "x/", "my lab/x", "-x/y", "x/y-", "x--y/z", "x/y..z", "ds/../etc"):
        with pytest.raises(ValueError, match="is not a Hugging Face dataset id; use OWNER/NAME"):
            check_hub_dataset_id(bad)


def test_the_card_says_when_x_prime_comes_from_a_search_of_z(tiny_run: Path) -> None:
    run = RunLayout(tiny_run)
    backbone = load_backbone(run)
    assert "search of z" not in backbone_stages(backbone)  # the paper's X' = Gen(Gen^-1(X)): no line
    searched = load_backbone(run, replace(backbone.module.feature_cfg, refine_steps=50))
    line = backbone_stages(searched).splitlines()[-1]
    assert line == ("- X': Gen(z*) after a search of z from Gen^-1(X), 50 Adam steps (lr 0.02) a frame on its "
                    "weighted R_s (ours; the paper uses Gen^-1 alone)")
