"""Config profiles and overrides: unknown keys and bad values are errors."""

from __future__ import annotations

import pytest

from training.config import FEATURE_SUBSETS, TrainConfig, resolve_config
from training.errors import ConfigError
from training.runtime import cpu_bf16_supported, make_runtime


def test_config_paper_profile_is_tables_1_to_3() -> None:
    cfg = resolve_config("paper")
    assert (cfg.model.image_size, cfg.model.width, cfg.model.nz) == (128, 64, 100)
    assert cfg.gan.batch_size == 100 and cfg.gan.budget_s == 0
    assert cfg.invgen.lam == 0.1 and cfg.features.lam == 0.1
    assert cfg.fc.subsets == FEATURE_SUBSETS


def test_config_paper_profile_computes_in_float32_and_bf16_stays_an_option() -> None:
    paper = resolve_config("paper")
    assert paper.precision == "fp32"
    assert not make_runtime("cpu", paper.precision, threads=1).bf16  # even where the CPU has bf16
    assert resolve_config("paper", ["precision=bf16"]).precision == "bf16"
    assert resolve_config("paper", ["precision=auto"]).precision == "auto"
    cpu = resolve_config("cpu")
    assert cpu.precision == "auto"  # the cpu profile's choice: bf16 where the CPU has it
    assert make_runtime("cpu", cpu.precision, threads=1).bf16 == cpu_bf16_supported()


def test_config_cpu_profile_has_fixed_steps_and_no_budget() -> None:
    cfg = resolve_config("cpu")
    assert (cfg.gan.steps, cfg.invgen.steps) == (1200, 1100)  # a run is the same run however busy the machine
    assert cfg.gan.budget_s == cfg.invgen.budget_s == cfg.fc.budget_s == 0  # a budget is an opt-in guard
    assert cfg.gan.exclude_labeled and cfg.augment.channel_shuffle > 0
    assert not resolve_config("paper").augment.stages and not resolve_config("paper").gan.exclude_labeled
    # batches sized so that the schedules end inside their budgets on 2 idle AVX2 cores (docs/gan_speed.md)
    assert (cfg.gan.batch_size, cfg.invgen.batch_size) == (40, 32)
    assert resolve_config("paper").gan.batch_size == 100
    assert (cfg.model.image_size, cfg.model.width, cfg.model.gen_output, cfg.gan.real_label) == (64, 32, "tanh", 0.9)


def test_config_overrides_are_typed() -> None:
    cfg = resolve_config("cpu", ["gan.steps=7", "features.saliency_weight=3", "fc.flips=false",
                                 "fc.subsets=R,RDF", "seed=4"])
    assert cfg.gan.steps == 7 and cfg.features.saliency_weight == 3.0 and cfg.fc.flips is False
    assert cfg.fc.subsets == ("R", "RDF") and cfg.seed == 4


@pytest.mark.parametrize("bad, match", [
    ("gan.stepz=3", "unknown config key"),
    ("gam.steps=3", "unknown config section"),
    ("gan.steps=many", "not a valid int"),
    ("gan.steps", "not key=value"),
    ("fc.subsets=RX", "not a subset"),
    ("model.image_size=100", "not one of"),
    ("precision=fp16", "unknown"),
    ("gan.real_label=0.4", "not in"),
    ("features.lam=2", "not in"),
])
def test_config_override_errors(bad: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        resolve_config("cpu", [bad])


def test_config_unknown_profile() -> None:
    with pytest.raises(ConfigError, match="unknown"):
        resolve_config("gpu")


def test_config_roundtrip_and_unknown_keys() -> None:
    cfg = resolve_config("cpu", ["gan.steps=9"])
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    data = cfg.to_dict()
    data["gan"]["extra"] = 1
    with pytest.raises(ConfigError, match="unknown keys"):
        TrainConfig.from_dict(data)


def test_config_augmentation_on_in_cpu_off_in_paper() -> None:
    cpu, paper = resolve_config("cpu"), resolve_config("paper")
    # the GAN and Gen^-1 train with the paper's augmentation (flipped twins only); the jitter is the FC layer's
    assert cpu.augment.on("fc") and not cpu.augment.on("gan") and not cpu.augment.on("invgen")
    assert cpu.augment.fc_copies > 0
    assert resolve_config("cpu", ["augment.stages=gan,invgen,fc"]).augment.on("gan")
    assert paper.augment.stages == () and not any(paper.augment.on(s) for s in ("gan", "invgen", "fc"))
    only_fc = resolve_config("cpu", ["augment.stages=fc", "augment.gain=0.1"])
    assert only_fc.augment.stages == ("fc",) and only_fc.augment.gain == 0.1 and not only_fc.augment.on("gan")
    assert TrainConfig.from_dict(only_fc.to_dict()) == only_fc


@pytest.mark.parametrize("bad", ["augment.stages=fc,test", "augment.contrast=1.5", "augment.fc_copies=-1"])
def test_config_augmentation_errors(bad: str) -> None:
    with pytest.raises(ConfigError):
        resolve_config("cpu", [bad])


def test_config_without_augment_section_reads_as_off() -> None:
    data = resolve_config("paper").to_dict()
    del data["augment"]  # a config.json written before the section existed
    assert TrainConfig.from_dict(data).augment.stages == ()
