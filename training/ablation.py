"""The full Table IV ablation: train whatever is missing in a run directory, then write the table.

``gonogo-train ablation --dataset DIR --out RUN_DIR`` runs, in order, each part that has no
``RUN_DIR/<variant>/metrics.json`` yet (``--retrain`` redoes the baselines):

1. GONet (the GAN, Gen^-1, the FC layers and the unsupervised thresholds, then their evaluation) through the
   trainers of :mod:`training` (each stage resumes from its checkpoint or is skipped when complete);
2. the trivial baseline (16x16 thumbnails, :mod:`training.baselines.trivial`);
3. ResNet-50 and ResNet-152 features + a final FC layer (:mod:`training.baselines.resnet`), from the ImageNet
   weights files given, or from random initialisation, loudly flagged;
4. AnoGAN R / D / R+D on the run's GAN (:mod:`training.baselines.anogan`), on a seeded balanced subset of the
   test set under the ``cpu`` profile;
5. :func:`training.table4.write_table4`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from schemas.layout import RunLayout
from training.baselines.anogan import AnoGANConfig, train_anogan
from training.baselines.common import BaselineInputs, BaselineOutcome
from training.baselines.errors import AblationError
from training.baselines.probe import ProbeConfig
from training.baselines.resnet import ResNetBaselineConfig, train_resnet
from training.baselines.trivial import train_trivial
from training.config import PROFILES, TrainConfig, apply_overrides, resolve_config
from training.data import load_labeled
from training.loop import Log, default_log
from training.pipeline import train_all
from training.run import RunContext, open_run, read_run_info
from training.runtime import busy_warning, make_runtime
from training.table4 import Table4Report, write_table4
from training.train_gan import train_gan
from training.variants import CANONICAL_VARIANTS

ANOGAN_VARIANTS = ("anogan-R", "anogan-D", "anogan-RD")
RESNET_VARIANTS = ("resnet50", "resnet152")
GONET_PREFIXES = ("fc-", "unsup-")


@dataclass(frozen=True)
class ProfileDefaults:
    """Baseline sizes per profile (the cpu profile keeps the whole ablation under an hour on 2 cores)."""

    anogan_test_images: int  # seeded balanced subset of the test set; 0 = all
    anogan_threshold_images: int  # training positives searched for the percentile threshold; 0 = all
    anogan_batch: int
    resnet_batch: int


PROFILE_DEFAULTS = {
    "cpu": ProfileDefaults(anogan_test_images=120, anogan_threshold_images=60, anogan_batch=30, resnet_batch=32),
    "paper": ProfileDefaults(anogan_test_images=0, anogan_threshold_images=0, anogan_batch=100, resnet_batch=64),
}


@dataclass(frozen=True)
class AblationOptions:
    """What `gonogo-train ablation` was asked to do."""

    dataset: Path
    run_dir: Path
    profile: str = "cpu"
    anogan_steps: int = 500
    anogan_images: int | None = None  # None = the profile's default
    resnet_weights_50: Path | None = None
    resnet_weights_152: Path | None = None
    resnet_input_size: int = 224  # the paper's; smaller only for smoke tests
    variants: tuple[str, ...] = ()  # empty = every Table IV variant
    retrain: bool = False  # re-run baselines whose metrics exist
    seed: int = 0
    overrides: tuple[str, ...] = ()  # `section.key=value` config overrides for the GONet stages


@dataclass(frozen=True)
class AblationResult:
    """What the ablation trained, reused and wrote."""

    trained: tuple[str, ...]
    reused: tuple[str, ...]
    seconds: dict[str, float]
    warnings: tuple[str, ...]
    table: Table4Report

    def summary_lines(self) -> list[str]:
        """Lines for the terminal: the table's rows, timings, warnings and files written."""
        lines = [f"{'variant':<11} {'accuracy':>8} {'paper':>6} {'Hz b1':>8} {'Hz batch':>9}  notes"]
        for r in self.table.rows:
            paper = f"{r.paper_accuracy:.3f}" if r.paper_accuracy is not None else "–"
            hz1 = f"{r.hz_batch1:.1f}" if r.hz_batch1 is not None else "–"
            hzb = f"{r.hz_batched:.1f}" if r.hz_batched is not None else "–"
            note = (r.notes or "")[:60]
            lines.append(f"{r.variant:<11} {r.accuracy:>8.3f} {paper:>6} {hz1:>8} {hzb:>9}  {note}")
        if self.table.missing:
            lines.append("not run: " + ", ".join(self.table.missing))
        lines.append(f"trained now: {', '.join(self.trained) or 'nothing'}; reused: {', '.join(self.reused) or 'none'}")
        lines.append("time: " + ", ".join(f"{k} {v:.0f} s" for k, v in self.seconds.items()))
        lines += [f"WARNING: {w}" for w in self.warnings]
        lines += [f"wrote {self.table.markdown}", f"wrote {self.table.parquet}", f"wrote {self.table.figure}"]
        return lines


def _check(options: AblationOptions) -> tuple[str, ...]:
    if options.profile not in PROFILES:
        raise AblationError("--profile", f"{options.profile!r} unknown", f"use one of {list(PROFILES)}")
    unknown = [v for v in options.variants if v not in CANONICAL_VARIANTS]
    if unknown:
        raise AblationError("--variants", f"unknown variants {unknown}", f"use some of {list(CANONICAL_VARIANTS)}")
    for flag, path in (("--resnet-weights-50", options.resnet_weights_50),
                       ("--resnet-weights-152", options.resnet_weights_152)):
        if path is not None and not Path(path).is_file():
            raise AblationError(path, f"{flag}: file not found", "give an existing .pth state dict")
    return options.variants or CANONICAL_VARIANTS


def _gonet_config(options: AblationOptions, wanted: tuple[str, ...]) -> TrainConfig:
    """The run's stored config when RUN_DIR is a run already (plus overrides), else the profile's."""
    run = RunLayout(options.run_dir)
    if run.config_json.is_file():
        config = apply_overrides(TrainConfig.from_dict(read_run_info(run)["config"]), list(options.overrides))
    else:
        config = resolve_config(options.profile, list(options.overrides))
    fc_subsets = tuple(v.removeprefix("fc-") for v in wanted if v.startswith("fc-"))
    unsup_subsets = tuple(v.removeprefix("unsup-") for v in wanted if v.startswith("unsup-"))
    if options.variants:  # train only the GONet variants asked for
        config = replace(config, fc=replace(config.fc, subsets=fc_subsets or config.fc.subsets),
                         eval=replace(config.eval, unsup_subsets=unsup_subsets or config.eval.unsup_subsets))
    if options.seed != config.seed and "seed" not in {o.split("=", 1)[0] for o in options.overrides}:
        config = replace(config, seed=options.seed)
    return config


def _train_gonet(ctx: RunContext, need_fc: bool, log: Log) -> None:
    """GAN -> Gen^-1 -> FC layers + unsupervised thresholds -> evaluation (the GONet rows of Table IV), each
    stage resumed or skipped as `gonogo-train all` does; only the GAN when AnoGAN alone needs it."""
    if need_fc:
        train_all(ctx, log=log)
    else:
        train_gan(ctx, log=log)


def run_ablation(options: AblationOptions, log: Log = default_log) -> AblationResult:
    """Train every missing Table IV variant of a run and write ``table4.md`` / ``.parquet`` / the bar chart.

    Raises:
        AblationError: unknown profile or variant, or a weights file that does not exist.
        TrainingDataError: the dataset's sets are missing (run `gonogo-data sets`).
        CheckpointError / RunError: the run directory holds something else.
        BaselineError: a baseline cannot run (bad weights file, too few labels, ...).
    """
    wanted = _check(options)
    config = _gonet_config(options, wanted)
    ctx = open_run(options.dataset, options.run_dir, config)
    run = ctx.run
    seconds: dict[str, float] = {}
    trained: list[str] = []
    reused: list[str] = []
    warnings: list[str] = []

    def missing(variant: str) -> bool:
        return options.retrain or not run.metrics(variant).is_file()

    gonet_wanted = [v for v in wanted if v.startswith(GONET_PREFIXES)]
    gonet_missing = [v for v in gonet_wanted if not run.metrics(v).is_file()]
    anogan_missing = [v for v in wanted if v in ANOGAN_VARIANTS and missing(v)]
    t0 = time.perf_counter()
    if gonet_missing or (anogan_missing and not run.gan_checkpoint.is_file()):
        log(f"ablation: GONet stages for {', '.join(gonet_missing) or 'the GAN (AnoGAN needs it)'}")
        _train_gonet(ctx, bool(gonet_missing), log)
        seconds["GONet"] = time.perf_counter() - t0
    trained += gonet_missing
    reused += [v for v in gonet_wanted if v not in gonet_missing]

    baseline_missing = [v for v in wanted if not v.startswith(GONET_PREFIXES) and missing(v)]
    reused += [v for v in wanted if not v.startswith(GONET_PREFIXES) and v not in baseline_missing]
    if baseline_missing:
        defaults = PROFILE_DEFAULTS[options.profile]
        runtime = make_runtime(config.device, config.precision, config.threads)
        busy = busy_warning()
        if busy:
            log(f"warning: {busy}")
        t_load = time.perf_counter()
        train_set = load_labeled(ctx.dataset, "train", 128)
        test_set = load_labeled(ctx.dataset, "test", 128)
        seconds["loading"] = time.perf_counter() - t_load
        inputs = BaselineInputs(run=run, config=config, runtime=runtime, train=train_set, test=test_set,
                                dataset=ctx.dataset.root, seed=options.seed)
        steps: list[tuple[str, Callable[[], list[BaselineOutcome]]]] = []
        if "trivial" in baseline_missing:
            steps.append(("trivial", lambda: [train_trivial(inputs, ProbeConfig())]))
        for depth, weights in ((50, options.resnet_weights_50), (152, options.resnet_weights_152)):
            if f"resnet{depth}" in baseline_missing:
                rcfg = ResNetBaselineConfig(depth=depth, weights=str(weights) if weights else None,
                                            init_seed=options.seed, batch_size=defaults.resnet_batch,
                                            input_size=options.resnet_input_size)
                steps.append((f"resnet{depth}", lambda rcfg=rcfg: [train_resnet(inputs, rcfg)]))  # type: ignore[misc]
        if anogan_missing:
            n_test = defaults.anogan_test_images if options.anogan_images is None else options.anogan_images
            acfg = AnoGANConfig(
                steps=options.anogan_steps, lam=config.features.lam, batch_size=defaults.anogan_batch,
                test_images=n_test,
                threshold_images=defaults.anogan_threshold_images if options.anogan_images is None
                else (max(2, n_test // 2) if n_test else 0),
                percentile=config.eval.unsup_percentile, paper_threshold=config.eval.paper_threshold,
            )
            subsets = tuple(v.removeprefix("anogan-") for v in anogan_missing)
            steps.append(("AnoGAN", lambda: train_anogan(inputs, acfg, subsets)))
        for name, fn in steps:
            t = time.perf_counter()
            log(f"ablation: {name}")
            for outcome in fn():
                trained.append(outcome.variant)
                warnings += outcome.warnings
                log(f"ablation: {outcome.variant} accuracy {outcome.metrics['accuracy']:.3f} "
                    f"({outcome.seconds:.0f} s) -> {outcome.metrics_path}")
            seconds[name] = time.perf_counter() - t
    table = write_table4(run, str(options.dataset))
    return AblationResult(trained=tuple(trained), reused=tuple(reused), seconds=seconds, warnings=tuple(warnings),
                          table=table)
