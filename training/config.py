"""Training configuration: frozen dataclasses of plain, commented values, and the two profiles.

``paper`` is the paper's architecture (Tables I-III, with the authors' code where the two differ: see
:mod:`training.model`) at 128x128 with batch 100, in float32 for training and evaluation (meant for a GPU;
``precision=bf16`` or ``auto`` is an override away). ``cpu`` (:func:`cpu_profile`) is the same pipeline at
reduced size and schedule for two CPU cores, in bf16 autocast where the CPU has it. Overrides are dotted
``section.key=value`` strings; an unknown key or a value of the wrong type is an error.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

from training.errors import ConfigError

PROFILES = ("cpu", "paper", "smoke")
# per-building calibration of the features (training.calibration): "none" (the paper's pipeline); "shift" (each
# unit less its median on the building's auto-positives), "map" (and divided by one spread per map), "features"
# (and divided by its own spread)
CALIBRATIONS = ("none", "shift", "map", "features")
FEATURES = ("R", "D", "F")
# every non-empty subset of {R, D, F}, in the paper's order
FEATURE_SUBSETS = ("R", "D", "F", "RD", "RF", "DF", "RDF")
GO_RESAMPLE = ("none", "view")  # fc.go_resample (training.view_balance)
UNSUP_SUBSETS = ("R", "D", "RD")
# a_th rules of the unsupervised variants (training.threshold_rule): ours, the paper's fixed 0.17, chosen on val
UNSUP_THRESHOLD_RULES = ("percentile", "paper", "val")


@dataclass(frozen=True)
class ModelConfig:
    """The GONet networks (Tables I-III). ``width`` 64 and ``image_size`` 128 are the paper's."""

    image_size: int = 128  # side of the square RGB input; 128 (paper) or 64 (the halved structure)
    width: int = 64  # channels of the first discriminator conv; doubles at each of the 4 stride-2 layers
    nz: int = 100  # latent size of z
    gen_output: str = "linear"  # generator output: "linear" (reference code) or "tanh"
    invgen_activation: str = "relu"  # Gen^-1 conv activation: "relu" (reference code) or "elu" (as in Dis)

    def __post_init__(self) -> None:
        if self.image_size not in (32, 64, 128, 256):
            raise ConfigError("model.image_size", f"{self.image_size} is not one of 32, 64, 128, 256",
                              "use 128 (paper) or 64")
        if self.width < 1 or self.nz < 1:
            raise ConfigError("model", "width and nz must be positive", "fix the config")
        if self.gen_output not in ("linear", "tanh"):
            raise ConfigError("model.gen_output", f"{self.gen_output!r} unknown", "use linear or tanh")
        if self.invgen_activation not in ("relu", "elu"):
            raise ConfigError("model.invgen_activation", f"{self.invgen_activation!r} unknown", "use relu or elu")

    @property
    def feature_channels(self) -> int:
        """Channels of f(X), the discriminator's last conv (512 in the paper)."""
        return self.width * 8

    @property
    def feature_size(self) -> int:
        """Side of f(X) (8 in the paper)."""
        return self.image_size // 16


@dataclass(frozen=True)
class GanConfig:
    """DCGAN training on ``gan_pool`` (eq. 1)."""

    steps: int = 20000  # generator/discriminator updates (upper bound when budget_s is set)
    batch_size: int = 100  # the paper's batch
    lr: float = 2e-4  # Adam learning rate (DCGAN)
    beta1: float = 0.5  # Adam beta1 (DCGAN)
    budget_s: float = 0.0  # total wall-clock training budget across resumptions; 0 = none
    pool_limit: int = 0  # use a seeded subset of this many pool images; 0 = the whole pool
    exclude_labeled: bool = False  # leave the train labeled set's frames out of the GAN and Gen^-1 training
    threshold_holdout: float = 0.25  # else: share of the labeled set's positives kept out of the pool for a_th
    real_label: float = 1.0  # Dis's target for real images; 0.9 = one-sided label smoothing (keeps Dis from winning)
    checkpoint_every_s: float = 60.0  # write a checkpoint at least this often
    # torch.compile the GAN's and Gen^-1's networks (training.gan_step; same maths, the first steps compile)
    compile: bool = False

    def __post_init__(self) -> None:
        if not 0.5 < self.real_label <= 1.0:
            raise ConfigError("gan.real_label", f"{self.real_label} not in (0.5, 1]", "use 1.0 or e.g. 0.9")
        if not 0.0 < self.threshold_holdout <= 1.0:
            raise ConfigError("gan.threshold_holdout", f"{self.threshold_holdout} not in (0, 1]",
                              "use e.g. 0.25: a_th needs train positives the GAN never saw")


@dataclass(frozen=True)
class InvGenConfig:
    """Gen^-1 training on positives with Gen and Dis fixed (eq. 2)."""

    steps: int = 10000
    batch_size: int = 100
    lr: float = 2e-4
    beta1: float = 0.5
    lam: float = 0.1  # lambda of eq. 2: (1 - lam) ||X - Gen(z)|| + lam ||f(X) - f(Gen(z))||
    budget_s: float = 0.0
    checkpoint_every_s: float = 60.0


@dataclass(frozen=True)
class FeatureConfig:
    """R, D, F and the anomaly score (eq. 5, 7-8)."""

    saliency_weight: float = 2.0  # weight of the bottom rows of R and D (1.0 = no weighting)
    saliency_fraction: float = 0.125  # the bottom eighth of the image (and of the 8x8 feature map)
    lam: float = 0.1  # lambda of eq. 5: A = (1 - lam) R_s + lam D_s
    refine_steps: int = 0  # ours, off: Adam steps of a search of z from Gen^-1(X) on R_s (training.refine)
    refine_lr: float = 0.02  # that search's learning rate

    def __post_init__(self) -> None:
        if self.refine_steps < 0 or self.refine_lr <= 0:
            raise ConfigError("features.refine_steps", f"steps {self.refine_steps}, lr {self.refine_lr}: need steps "
                              ">= 0 and lr > 0", "use e.g. refine_steps=0 (off) or 50 with refine_lr=0.02")
        if not 0.0 <= self.saliency_fraction <= 1.0 or self.saliency_weight < 0:
            raise ConfigError("features", "saliency_fraction must be in [0, 1] and the weight >= 0",
                              "fix the config")
        if not 0.0 <= self.lam <= 1.0:
            raise ConfigError("features.lam", f"{self.lam} not in [0, 1]", "use e.g. 0.1")


@dataclass(frozen=True)
class FCConfig:
    """The FC layer of Fig. 5, trained on the train split's labeled set."""

    subsets: tuple[str, ...] = FEATURE_SUBSETS  # which feature subsets to train (fc-<subset>)
    epochs: int = 300  # upper bound; early stopping usually ends sooner
    batch_size: int = 64
    lr: float = 1e-3  # Adam
    weight_decay: float = 1e-4
    val_fraction: float = 0.2  # share of frames in the early-stopping hold-out (whole recordings, see holdout.py)
    holdout_guard_s: float = 30.0  # one recording only: seconds of frames dropped each side of the hold-out block
    patience: int = 30  # epochs without a better validation loss before stopping
    min_epochs: int = 20  # the budget never stops a subset before this many epochs
    flips: bool = True  # add each training frame's mirrored twin (it inherits the label)
    budget_s: float = 0.0  # wall-clock budget for all subsets together; 0 = none
    go_resample: str = "none"  # view: GO fit examples redrawn to NO GO's upper/lower luminance (training.view_balance)

    def __post_init__(self) -> None:
        if self.go_resample not in GO_RESAMPLE:
            raise ConfigError("fc.go_resample", f"{self.go_resample!r} unknown", f"use one of {', '.join(GO_RESAMPLE)}")
        for s in self.subsets:
            if s not in FEATURE_SUBSETS:
                raise ConfigError("fc.subsets", f"{s!r} is not a subset of R, D, F", f"use {FEATURE_SUBSETS}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ConfigError("fc.val_fraction", f"{self.val_fraction} not in (0, 1)", "use e.g. 0.2")
        if self.holdout_guard_s < 0:
            raise ConfigError("fc.holdout_guard_s", f"{self.holdout_guard_s} < 0", "use e.g. 30")


AUGMENT_STAGES = ("gan", "invgen", "fc")


@dataclass(frozen=True)
class AugmentConfig:
    """Photometric augmentation of training images (the paper has none: the paper profile keeps it off).

    Each augmented image gets its own random per-channel colour gains, contrast (about its mean) and
    brightness shift, in that order, then is clipped to [0, 255]: the robot meets new buildings under other
    lighting and palettes, and the FC layer otherwise learns the train buildings' colours along with the
    free floor. Training images only; hold-out, test and inference images are never altered.
    """

    stages: tuple[str, ...] = ()  # where it applies: any of "gan", "invgen", "fc"; () = off (paper)
    brightness: float = 0.2  # additive shift uniform in [-b, b] of the full range
    contrast: float = 0.3  # factor about the image mean uniform in [1 - c, 1 + c]
    gain: float = 0.2  # per-channel factor uniform in [1 - g, 1 + g] (colour cast)
    channel_shuffle: float = 0.0  # probability of a random order of the colour channels (a new palette)
    grayscale: float = 0.0  # probability of a grey image
    fc_copies: int = 4  # augmented (and randomly mirrored) copies of the fit frames added for the FC layer
    fc_blur: bool = False  # blur the FC layer's copies (3 x 3 binomial) before their noise
    fc_noise: float = 0.0  # Gaussian pixel noise (std, grey levels) on the FC layer's copies

    def __post_init__(self) -> None:
        for s in self.stages:
            if s not in AUGMENT_STAGES:
                raise ConfigError("augment.stages", f"{s!r} unknown", f"use any of {AUGMENT_STAGES}")
        if not (0.0 <= self.brightness <= 1.0 and 0.0 <= self.contrast < 1.0 and 0.0 <= self.gain < 1.0):
            raise ConfigError("augment", "brightness must be in [0, 1], contrast and gain in [0, 1)",
                              "use e.g. brightness 0.2, contrast 0.3, gain 0.2")
        if not (0.0 <= self.channel_shuffle <= 1.0 and 0.0 <= self.grayscale <= 1.0):
            raise ConfigError("augment", "channel_shuffle and grayscale are probabilities in [0, 1]",
                              "use e.g. 0.5 and 0.1")
        if self.fc_noise < 0:
            raise ConfigError("augment.fc_noise", f"{self.fc_noise} < 0", "use 0 (off) or e.g. 8")
        if self.fc_copies < 0:
            raise ConfigError("augment.fc_copies", f"{self.fc_copies} < 0", "use 0 or more")

    def on(self, stage: str) -> bool:
        """Whether ``stage`` trains on augmented images."""
        return stage in self.stages


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation on the test split (Table IV)."""

    unsup_subsets: tuple[str, ...] = UNSUP_SUBSETS  # unsupervised variants unsup-<subset> (A of eq. 5)
    # a_th = this percentile of A on the train positives kept out of the GAN pool: OUR rule, not the paper's
    unsup_percentile: float = 95.0
    paper_threshold: float = 0.17  # the paper's fixed a_th ("set to 0.17", section III), on the paper's scale of A
    # which a_th the unsupervised variants and the trivial reconstructors use (training.threshold_rule):
    # "percentile" (ours), "paper" (the fixed 0.17), or "val": the one of the two with the higher accuracy on the
    # validation buildings (ours where there are none)
    unsup_threshold: str = "val"
    reconstructors: bool = True  # also score the trivial reconstructors (mean image, PCA-k, nearest GO frame)
    speed_batch: int = 64  # batch of the batched speed measurement
    speed_seconds: float = 3.0  # seconds per speed measurement
    compile: bool = False  # torch.compile the pipeline for the speed measurement
    n_grid: int = 8  # images per row of the X vs X' grids

    def __post_init__(self) -> None:
        for s in self.unsup_subsets:
            if s not in UNSUP_SUBSETS:
                raise ConfigError("eval.unsup_subsets", f"{s!r} unknown", f"use {UNSUP_SUBSETS}")
        if self.unsup_threshold not in UNSUP_THRESHOLD_RULES:
            raise ConfigError("eval.unsup_threshold", f"{self.unsup_threshold!r} unknown",
                              f"use one of {', '.join(UNSUP_THRESHOLD_RULES)}")


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run needs; stored resolved in ``RUN_DIR/config.json`` and in every checkpoint."""

    profile: str = "paper"
    seed: int = 0
    precision: str = "fp32"  # "fp32" (the paper profile's), "bf16", or "auto" (bf16 where supported: the cpu profile's)
    device: str = "auto"  # "auto" (cuda if present), "cpu" or "cuda"
    threads: int = 0  # CPU threads for torch; 0 = every core whatever the load (the same count, the same model)
    calibration: str = "none"  # R, D, F calibrated per building on its auto-positives (CALIBRATIONS); "none" (paper)
    model: ModelConfig = field(default_factory=ModelConfig)
    gan: GanConfig = field(default_factory=GanConfig)
    invgen: InvGenConfig = field(default_factory=InvGenConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    fc: FCConfig = field(default_factory=FCConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        if self.precision not in ("auto", "bf16", "fp32"):
            raise ConfigError("precision", f"{self.precision!r} unknown", "use auto, bf16 or fp32")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigError("device", f"{self.device!r} unknown", "use auto, cpu or cuda")
        if self.calibration not in CALIBRATIONS:
            raise ConfigError("calibration", f"{self.calibration!r} unknown", f"use one of {', '.join(CALIBRATIONS)}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))  # type: ignore[no-any-return]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        return _build(cls, data, "")


T = TypeVar("T")


def _build(cls: type[T], data: dict[str, Any], prefix: str) -> T:
    if not isinstance(data, dict):
        raise ConfigError(prefix or "config", f"expected a mapping, got {type(data).__name__}", "fix the config")
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(prefix or "config", f"unknown keys {unknown}", f"known: {sorted(known)}")
    kwargs: dict[str, Any] = {}
    defaults = cls()
    for name, value in data.items():
        current = getattr(defaults, name)
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(current):
            kwargs[name] = _build(type(current), value, key + ".")
        else:
            kwargs[name] = _coerce(key, current, value)
    return cls(**kwargs)


def _coerce(key: str, current: Any, value: Any) -> Any:
    """Check/convert ``value`` to the type of the default ``current``."""
    if isinstance(current, bool):
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
    elif isinstance(current, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
    elif isinstance(current, float):
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
    elif isinstance(current, str):
        if isinstance(value, str):
            return value
    elif isinstance(current, tuple):
        if isinstance(value, list | tuple):
            return tuple(str(v) for v in value)
        if isinstance(value, str):
            return tuple(v.strip() for v in value.split(",") if v.strip())
    raise ConfigError(key, f"{value!r} is not a valid {type(current).__name__}", "fix the value")


@dataclass(frozen=True)
class SettingChoice:
    """How a profile's default for one setting was chosen; every model card states it."""

    profile: str
    key: str  # a dotted config key
    value: str  # the profile's default
    how: str  # how it was chosen: on a validation building with the figures, or why it was not


#: Each profile default chosen on a validation building, or said not to be (never on a test score).
SETTING_CHOICES: tuple[SettingChoice, ...] = (
    SettingChoice("cpu", "calibration", "none",
                  "chosen on validation building building_d of the demo world (simulate seed 0, split seed 0; one run, "
                  "GAN 471 steps): fc-RDF validation accuracy 0.670 without calibration against 0.560 (shift), 0.500 "
                  "(map) and 0.600 (features), AUROC 0.990 against 0.984, 0.967 and 0.932 (docs/calibration.md); "
                  "the test building was not looked at for it"),
    SettingChoice("paper", "calibration", "none", "the paper's pipeline, which calibrates nothing per building; not "
                  "measured on a validation building in this profile"),
    SettingChoice("cpu", "features.lam", "0.1",
                  "AnoGAN's lambda (the paper states none for eq. 5), kept as chosen on validation building "
                  "building_d of the second world (simulate seed 1, three seeds): no lambda from 0 to 1, "
                  "percentile (90, 95, 99) or a_th from the building's own auto-positives gave the unsupervised "
                  "variant more than 0.500 there, the AUROC "
                  "of -A being 0.01-0.06 (its NO GO frames reconstruct better than its GO frames), so nothing argued "
                  "for another value (docs/unsupervised.md); the test building was not looked at for it"),
    SettingChoice("cpu", "eval.unsup_percentile", "95.0",
                  "our rule, not the paper's (the paper fixes a_th = 0.17): a_th at the 95th percentile of A on "
                  "train positives kept out of the GAN pool, kept as chosen on validation building building_d of "
                  "the second world with features.lam (docs/unsupervised.md): no percentile did better there"),
    SettingChoice("cpu", "eval.unsup_threshold", "val",
                  "chosen on validation buildings, those of each run: between our percentile rule and the "
                  "paper's fixed a_th = 0.17 (the higher validation accuracy; ours without validation buildings), "
                  "since the paper's 0.17 is on the paper's scale of A and ours on another; the AUROC of A, which "
                  "no cut changes, is the primary figure (training.threshold_rule)"),
    SettingChoice("cpu", "gan.batch_size", "40",
                  "not measured on a validation building in this profile: sized so that the GAN's 1,200 steps end "
                  "within its 480 s budget on 2 idle AVX2 cores (about 130 images/s with the fast step: "
                  "docs/gan_speed.md), where batch 100 needed about 1,000 s and the budget cut it at half its steps; "
                  "the paper's batch is 100"),
    SettingChoice("cpu", "invgen.batch_size", "32",
                  "not measured on a validation building in this profile: sized so that Gen^-1's 1,100 steps end "
                  "within its 240 s budget on 2 idle AVX2 cores (docs/gan_speed.md); the paper's batch is 100"),
    SettingChoice("cpu", "gan.steps", "1200",
                  "not measured on a validation building as the default: sized for `make demo`'s time on 2 cores. "
                  "On the 36-building world (simulate seed 79, 24 train buildings a fold, seed 0) twice the steps "
                  "(2,400 GAN + 2,200 Gen^-1) won on its 12 validation buildings: fc-RDF 0.869 against 0.858 with "
                  "flips only, 0.899 with the jitter (chosen there; test 0.864 against 0.850), reconstruction ratio "
                  "0.53-0.61 against 0.67-0.83 (docs/crossval.md). Four times the steps (4,800 + 4,400, with the "
                  "jitter) then won there over 2x on the validation buildings of seeds 0 and 1 (fc-RDF 0.879 "
                  "against 0.856; unsup-R-own AUROC 0.899 against 0.827), about 25 min a fold on one core. With many "
                  "train buildings, compare with `gonogo-train choose`"),
    SettingChoice("cpu", "invgen.steps", "1100",
                  "not measured on a validation building as the default: set with gan.steps (its entry gives the "
                  "36-building world's trial of 2,200 steps)"),
    SettingChoice("cpu", "augment.stages", "fc",
                  "chosen on validation buildings: the paper's augmentation (the flipped twins of the GAN pool, "
                  "nothing else) for the GAN and Gen^-1, the photometric jitter (gains, contrast, brightness, "
                  "channel shuffle for half and grey for a tenth of the images) only for the FC layer's copies, "
                  "against `augment.stages=gan,invgen,fc` (the jitter for all three). On the 12 validation buildings "
                  "of the 24-building world (simulate seed 67, 4 folds, seed 0): fc-RDF 0.899 against 0.884 at its "
                  "chosen cut, unsup-RD AUROC 0.821 against 0.788; on the 36-building world (seed 79) the jitter won "
                  "(0.872 against 0.858, unsup-RD 0.587 against 0.645). Over the 24 validation buildings of both, "
                  "fc-RDF ties (0.8787 against 0.8781) and unsup-RD's AUROC decides (0.733 against 0.688). With the "
                  "jitter X' is further from X than the mean GO image is (reconstruction ratio 1.09-1.35 against "
                  "0.69-0.73), the reading of the reconstruction probe of issue 24 (docs/unsupervised.md, "
                  "docs/crossval.md)"),
)
#: How the settings of a profile without a SettingChoice entry came about.
PROFILE_PROVENANCE: dict[str, str] = {
    "cpu": ("the profile's other settings were set on the demo world's test building before validation buildings "
            "existed (docs/cpu_profile.md), so they are not validation results"),
    "paper": "the paper's Tables I-III and its schedule, with the authors' code where they differ",
    "smoke": "a set-up check of a few steps per stage at 32x32: nothing was chosen, and its figures mean nothing",
}


def setting_choices(config: dict[str, Any]) -> list[str]:
    """One markdown bullet per chosen setting of the config's profile: its value in this run, whether that is the
    profile's default, and how the default was chosen; then how the profile's other settings came about."""
    profile = str(config.get("profile", ""))
    lines = []
    for c in SETTING_CHOICES:
        if c.profile != profile:
            continue
        node: Any = config
        for part in c.key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        used = "n/a" if node is None else ",".join(map(str, node)) if isinstance(node, list | tuple) else str(node)
        if used == c.value:
            lines.append(f"- `{c.key} = {used}`: the {profile} profile's default, {c.how}.")
        else:
            lines.append(f"- `{c.key} = {used}`: set for this run (the {profile} profile's default is `{c.value}`, "
                         f"{c.how}).")
    if profile in PROFILE_PROVENANCE:
        lines.append(f"- Otherwise {PROFILE_PROVENANCE[profile]}.")
    return lines or [f"- Profile `{profile}`: no record of how its settings were chosen."]


def cpu_profile() -> TrainConfig:
    """A whole run on two CPU cores in about ten minutes: the GONet pipeline at reduced size and schedule.

    What it is, against the paper profile:

    * the layer structure of Tables I-III (with the authors' code where they differ) at 64x64 with halved
      widths (``model.image_size=64``, ``model.width=32``: f(X) is 256 x 4 x 4), batch 100;
    * a tanh generator output and one-sided label smoothing of Dis (real label 0.9), which keep a short GAN
      schedule from being won by Dis;
    * fixed step counts (GAN 1,200 at batch 40, Gen^-1 1,100 at batch 32, FC early stopping within 200 epochs)
      and no wall-clock budget, so a run is the same run however busy the machine is; a budget (``gan.budget_s``
      etc.) is an opt-in guard, and a run it cuts says so on its cards, in Table IV's title and on the command's
      last line (:mod:`training.cut_run`); the batches are sized so that both schedules take about 480 s and
      240 s on 2 idle AVX2 cores (docs/gan_speed.md: at batch 100 the GAN needed about 1,000 s and Gen^-1 about
      650 s there), which keeps `make demo` near its 15 minutes;
    * the GAN and Gen^-1 train with the paper's augmentation, the pool's flipped twins only; photometric
      augmentation (:class:`AugmentConfig`: gains, contrast, brightness, a random channel order for half of the
      images, 10 % grey) for the FC layer's copies only, which are also blurred and noisy
      (``augment.stages=gan,invgen,fc`` puts the GAN and Gen^-1 back on it: :data:`SETTING_CHOICES`); the train
      labeled set's frames are left out of the GAN's pool (``gan.exclude_labeled``);
    * bf16 autocast + channels_last where the CPU has native bf16 (``precision="auto"``), float32 elsewhere;
    * no per-building calibration (``calibration="none"``), chosen on the validation building
      (:data:`SETTING_CHOICES`, ``docs/calibration.md``).

    The paper's sizes stay one override away (``--set model.image_size=128 --set model.width=64``) or
    ``--profile paper``. How these settings were arrived at is in ``docs/cpu_profile.md``.
    """
    return TrainConfig(
        profile="cpu",
        precision="auto",
        calibration="none",
        model=ModelConfig(image_size=64, width=32, gen_output="tanh"),
        gan=GanConfig(steps=1200, batch_size=40, budget_s=0.0, pool_limit=0, real_label=0.9, exclude_labeled=True),
        invgen=InvGenConfig(steps=1100, batch_size=32, budget_s=0.0),
        fc=FCConfig(budget_s=0.0, epochs=200, patience=25),
        augment=AugmentConfig(stages=("fc",), brightness=0.35, contrast=0.4, gain=0.35,
                              channel_shuffle=0.5, grayscale=0.1, fc_blur=True, fc_noise=8.0),
        eval=EvalConfig(speed_seconds=1.0),
    )


def smoke_profile() -> TrainConfig:
    """A set-up check: ``gonogo-train all`` end to end in well under 2 minutes on 2 cores (the cpu profile's
    pipeline at 32x32, width 8, a few steps per stage). Its figures mean nothing: every card, Table IV and the
    command say so (:func:`training.cut_run.smoke_alert`)."""
    cpu = cpu_profile()
    return dataclasses.replace(
        cpu, profile="smoke",
        model=ModelConfig(image_size=32, width=8, gen_output="tanh"),
        gan=dataclasses.replace(cpu.gan, steps=30, batch_size=32, checkpoint_every_s=600.0),
        invgen=dataclasses.replace(cpu.invgen, steps=30, batch_size=32, checkpoint_every_s=600.0),
        fc=dataclasses.replace(cpu.fc, epochs=8, patience=4, min_epochs=1),
        augment=dataclasses.replace(cpu.augment, fc_copies=1),
        eval=dataclasses.replace(cpu.eval, speed_seconds=0.1, speed_batch=16, n_grid=4),
    )


def paper_profile() -> TrainConfig:
    """The paper's architecture (Tables I-III, with the authors' code where they differ), 128x128, batch 100,
    float32, no budgets (for a GPU)."""
    return TrainConfig(profile="paper")


def resolve_config(profile: str = "cpu", overrides: list[str] | None = None) -> TrainConfig:
    """A profile with ``section.key=value`` overrides applied (e.g. ``gan.steps=50``).

    Raises:
        ConfigError: unknown profile, malformed override, unknown key or bad value.
    """
    if profile == "cpu":
        base = cpu_profile()
    elif profile == "paper":
        base = paper_profile()
    elif profile == "smoke":
        base = smoke_profile()
    else:
        raise ConfigError("--profile", f"{profile!r} unknown", f"use one of {list(PROFILES)}")
    return apply_overrides(base, overrides)


def apply_overrides(base: TrainConfig, overrides: list[str] | None) -> TrainConfig:
    """``base`` with ``section.key=value`` overrides applied.

    Raises:
        ConfigError: malformed override, unknown key or bad value.
    """
    data = base.to_dict()
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(item, "override is not key=value", "write e.g. gan.steps=50")
        key, value = item.split("=", 1)
        parts = key.strip().split(".")
        node: Any = data
        for p in parts[:-1]:
            if not isinstance(node, dict) or p not in node or not isinstance(node[p], dict):
                raise ConfigError(key, f"unknown config section {p!r}", "see `gonogo-train all --help`")
            node = node[p]
        if parts[-1] not in node:
            raise ConfigError(key, "unknown config key", f"known here: {sorted(node)}")
        node[parts[-1]] = value.strip()
    return TrainConfig.from_dict(data)
