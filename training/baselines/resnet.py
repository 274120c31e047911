"""ResNet-50 / ResNet-152 feature baselines (the paper's ref. [38]) in plain PyTorch.

torchvision is not importable beside this project's CPU build of torch, so the networks are written here.
The module and parameter names are torchvision's (``conv1``, ``bn1``, ``layer1.0.conv1``, ...,
``layer1.0.downsample.0``, ``fc``), so a torchvision (or timm) ImageNet state dict loads directly.

**Weights file format.** A ``.pth`` file holding a torchvision-style state dict (``{name: tensor}``), or a
dict with that state dict under ``"state_dict"`` or ``"model"``; a ``module.`` prefix (DataParallel) is
stripped. The ImageNet classifier ``fc.*`` is ignored (only the global-pool features are used). To make one on
a machine with torchvision::

    import torch, torchvision
    m = torchvision.models.resnet50(weights="IMAGENET1K_V2")   # or resnet152(weights="IMAGENET1K_V2")
    torch.save(m.state_dict(), "resnet50-imagenet.pth")

Without a file the backbone starts from random initialisation: the result is then *not* the paper's
ImageNet-feature baseline, and every output (log line, metrics notes, table, model card) says so.

Only a final FC (logistic) layer is trained, on the global-pool features of the train split's ``labeled`` set
(224x224 inputs, ImageNet normalisation), exactly like the paper's ResNet rows.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from schemas.progress import note, report_progress
from training.baselines.common import (
    RANDOM_INIT_WARNING,
    BaselineInputs,
    BaselineOutcome,
    evaluate_classifier,
    finish_variant,
    holdout_rows,
)
from training.baselines.errors import BaselineError
from training.baselines.probe import LinearProbe, ProbeConfig, fit_probe
from training.checkpoint import Checkpoint, new_checkpoint, save_checkpoint
from training.classifier import GoNoGoClassifier
from training.model import to_model_input
from training.runtime import Runtime

#: Bottleneck blocks per stage.
DEPTHS: Mapping[int, tuple[int, int, int, int]] = {50: (3, 4, 6, 3), 101: (3, 4, 23, 3), 152: (3, 8, 36, 3)}
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
INPUT_SIZE = 224
FEATURE_DIM = 2048


class Bottleneck(nn.Module):
    """torchvision's ``Bottleneck`` (v1.5: the stride sits on the 3x3 convolution)."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * self.expansion, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        result: Tensor = self.relu(out + identity)
        return result


class ResNet(nn.Module):
    """A torchvision-compatible bottleneck ResNet; ``features`` returns the global-pool vector (N x 2048)."""

    def __init__(self, depth: int = 50, num_classes: int = 1000) -> None:
        super().__init__()
        if depth not in DEPTHS:
            raise ValueError(f"depth {depth} not one of {sorted(DEPTHS)}")
        self.depth = depth
        self.inplanes = 64
        self.conv1 = nn.Conv2d(3, 64, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        blocks = DEPTHS[depth]
        self.layer1 = self._make_layer(64, blocks[0])
        self.layer2 = self._make_layer(128, blocks[1], stride=2)
        self.layer3 = self._make_layer(256, blocks[2], stride=2)
        self.layer4 = self._make_layer(512, blocks[3], stride=2)
        self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
        self.fc = nn.Linear(512 * Bottleneck.expansion, num_classes)
        for m in self.modules():  # torchvision's initialisation
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def _make_layer(self, planes: int, blocks: int, stride: int = 1) -> nn.Sequential:
        downsample: nn.Module | None = None
        if stride != 1 or self.inplanes != planes * Bottleneck.expansion:
            downsample = nn.Sequential(
                nn.Conv2d(self.inplanes, planes * Bottleneck.expansion, 1, stride=stride, bias=False),
                nn.BatchNorm2d(planes * Bottleneck.expansion),
            )
        layers: list[nn.Module] = [Bottleneck(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes * Bottleneck.expansion
        layers += [Bottleneck(self.inplanes, planes) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def features(self, x: Tensor) -> Tensor:
        """Global-average-pool features (N x 2048) of normalised 3 x H x W images."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        out: Tensor = torch.flatten(self.avgpool(x), 1)
        return out

    def forward(self, x: Tensor) -> Tensor:
        out: Tensor = self.fc(self.features(x))
        return out


def preprocess(x: Tensor, size: int = INPUT_SIZE) -> Tensor:
    """Model input N x 3 x H x W in [-1, 1] (``(u8 - 128) / 128``) -> N x 3 x size x size, bilinear resize to
    ``size`` and ImageNet normalisation of the [0, 1] RGB values."""
    x = (x.float() * 128.0 + 128.0) / 255.0
    if x.shape[-1] != size or x.shape[-2] != size:
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=False)
    mean = torch.tensor(IMAGENET_MEAN, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


@dataclass(frozen=True)
class LoadedWeights:
    """What :func:`load_weights` loaded: the file, the tensors loaded and the ones ignored."""

    path: Path
    loaded: int
    ignored: tuple[str, ...]


def _extract_state_dict(obj: object, path: Path) -> dict[str, Tensor]:
    if isinstance(obj, nn.Module):
        obj = obj.state_dict()
    if isinstance(obj, dict):
        for key in ("state_dict", "model", "model_state_dict"):
            inner = obj.get(key)
            if isinstance(inner, dict) and inner and all(isinstance(v, Tensor) for v in inner.values()):
                obj = inner
                break
    if not isinstance(obj, dict) or not obj or not all(isinstance(v, Tensor) for v in obj.values()):
        raise BaselineError(path, "not a state dict of tensors",
                            "save one with torch.save(model.state_dict(), FILE) (see training/baselines/resnet.py)")
    out: dict[str, Tensor] = {}
    for k, v in obj.items():
        name = str(k)
        name = name.removeprefix("module.")
        out[name] = v
    return out


def load_weights(model: ResNet, path: Path) -> LoadedWeights:
    """Load an ImageNet state dict with torchvision's names into ``model`` (the ``fc`` classifier is ignored).

    Raises:
        BaselineError: the file is missing or unreadable, is not a state dict, is for another depth, or
            lacks / mis-shapes a backbone tensor.
    """
    if not path.is_file():
        raise BaselineError(path, "ResNet weights file not found", "give an existing .pth state dict")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for bad files
        raise BaselineError(path, f"cannot read weights ({type(err).__name__}: {err})",
                            "give a .pth saved with torch.save(state_dict)") from err
    state = _extract_state_dict(obj, path)
    own = {k: v for k, v in model.state_dict().items() if not k.startswith("fc.")}
    ignored = tuple(sorted(k for k in state if k.startswith("fc.") or k not in own))
    missing = sorted(k for k in own if k not in state)
    if missing:
        hint = ""
        deepest = max((int(k.split(".")[1]) for k in state if k.startswith("layer3.") and k.split(".")[1].isdigit()),
                      default=-1)
        if deepest >= 0 and deepest + 1 != DEPTHS[model.depth][2]:
            hint = f" (the file has {deepest + 1} blocks in layer3: not a ResNet-{model.depth})"
        raise BaselineError(path, f"{len(missing)} backbone tensors missing, e.g. {missing[:3]}{hint}",
                            f"give a torchvision-style ResNet-{model.depth} state dict")
    bad = [k for k, v in own.items() if tuple(state[k].shape) != tuple(v.shape)]
    if bad:
        raise BaselineError(path, f"shape mismatch for {bad[:3]}", f"give a ResNet-{model.depth} state dict")
    model.load_state_dict({k: state[k] for k in own}, strict=False)
    return LoadedWeights(path=path, loaded=len(own), ignored=ignored)


class ResNetPipeline(nn.Module):
    """The whole ResNet baseline: model input in [-1, 1] -> 224x224 ImageNet-normalised -> pool features ->
    linear probe -> logit of GO (N,)."""

    def __init__(self, backbone: ResNet, probe: nn.Module, input_size: int = INPUT_SIZE) -> None:
        super().__init__()
        self.backbone = backbone
        self.probe = probe
        self.input_size = input_size

    def forward(self, x: Tensor) -> Tensor:
        out: Tensor = self.probe(self.backbone.features(preprocess(x, self.input_size)).float())
        return out


@dataclass(frozen=True)
class ResNetBaselineConfig:
    """The ResNet baseline: which network, which weights, how features are extracted."""

    depth: int = 50  # 50 or 152
    weights: str | None = None  # path to an ImageNet state dict (.pth, torchvision names); None = random init
    init_seed: int = 0  # seed of the random initialisation when there are no weights
    batch_size: int = 32  # images per batch of the feature extraction
    input_size: int = INPUT_SIZE  # side of the network's input; 224 as in the paper (smaller only for smoke tests)


def variant_name(depth: int) -> str:
    """``resnet50`` / ``resnet152``."""
    return f"resnet{depth}"


def file_sha256(path: Path) -> str:
    """SHA-256 of a file (to tell whether a weights file changed since training)."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def build_backbone(cfg: ResNetBaselineConfig, expect_sha256: str | None = None) -> tuple[ResNet, str | None]:
    """The ResNet with its ImageNet weights, or seeded random weights when ``cfg.weights`` is None.

    Returns:
        The eval-mode network and the SHA-256 of the weights file (None for random init).

    Raises:
        BaselineError: the weights file is bad, or differs from the one the probe was trained on.
    """
    if cfg.weights is None:
        torch.manual_seed(cfg.init_seed)
        return ResNet(cfg.depth).eval(), None
    with torch.device("meta"):  # no random init of weights that are about to be overwritten
        model = ResNet(cfg.depth)
    model = model.to_empty(device="cpu")
    nn.init.zeros_(model.fc.weight)  # the ImageNet classifier is not used (pool features only)
    nn.init.zeros_(model.fc.bias)
    path = Path(cfg.weights)
    sha = file_sha256(path) if path.is_file() else None
    if expect_sha256 is not None and sha is not None and sha != expect_sha256:
        raise BaselineError(path, "weights file changed since the FC layer was trained on its features",
                            f"restore the original file or re-run `gonogo-train ablation --retrain` for "
                            f"{variant_name(cfg.depth)}")
    load_weights(model, path)
    return model.eval(), sha


@torch.no_grad()
def extract_features(backbone: ResNet, images_u8: Tensor, runtime: Runtime, batch_size: int = 32,
                     what: str = "images", input_size: int = INPUT_SIZE) -> Tensor:
    """Global-pool features (float32 N x 2048, on the CPU) of uint8 images, batched, bf16 where supported."""
    runtime.prepare(backbone)
    backbone.eval()
    out = torch.empty((images_u8.shape[0], FEATURE_DIM), dtype=torch.float32)
    with report_progress(transient=True) as progress:
        task = progress.add_task(f"ResNet-{backbone.depth} features of {what}", total=images_u8.shape[0], info="")
        for start in range(0, images_u8.shape[0], batch_size):
            x = runtime.batch(preprocess(to_model_input(images_u8[start:start + batch_size]), input_size))
            with runtime.autocast():
                f = backbone.features(x)
            out[start:start + f.shape[0]] = f.float().cpu()
            progress.advance(task, f.shape[0])
    return out


def build_classifier(backbone: ResNet, probe: LinearProbe, runtime: Runtime, image_size: int = 128,
                     input_size: int = INPUT_SIZE) -> GoNoGoClassifier:
    """The ResNet pipeline as a :class:`~training.classifier.GoNoGoClassifier` (uint8 RGB in, P(GO) out)."""
    model = ResNetPipeline(backbone, probe, input_size).eval()
    runtime.prepare(model)

    def forward(x: Tensor) -> Tensor:
        return torch.sigmoid(model(x).float())

    return GoNoGoClassifier(variant_name(backbone.depth), forward, [model], image_size, runtime)


def train_resnet(inputs: BaselineInputs, cfg: ResNetBaselineConfig, probe_cfg: ProbeConfig | None = None,
                 ) -> BaselineOutcome:
    """Extract ResNet features once, fit the final FC (logistic) layer, evaluate and save the baseline.

    Without ImageNet weights the network is randomly initialised; that is stated loudly in the log, the
    metrics' notes (hence Table IV) and the model card.
    """
    t0 = time.perf_counter()
    variant = variant_name(cfg.depth)
    pcfg = probe_cfg or ProbeConfig()
    warnings: list[str] = []
    if cfg.weights is None:
        warnings.append(f"{variant}: {RANDOM_INIT_WARNING}")
        note(f"WARNING {variant}: {RANDOM_INIT_WARNING}. Give --resnet-weights-{cfg.depth} "
                      "FILE (see training/baselines/resnet.py for the format).")
    backbone, sha = build_backbone(cfg)
    rows = holdout_rows(inputs.train, inputs.config, inputs.seed)
    t_feat = time.perf_counter()
    f_fit = extract_features(backbone, rows.fit_images, inputs.runtime, cfg.batch_size, "the train set",
                             cfg.input_size)
    f_val = extract_features(backbone, rows.val_images, inputs.runtime, cfg.batch_size, "the hold-out",
                             cfg.input_size)
    feat_rate = (f_fit.shape[0] + f_val.shape[0]) / max(time.perf_counter() - t_feat, 1e-9)
    probe, fit = fit_probe(f_fit, rows.fit_go, f_val, rows.val_go, pcfg, inputs.seed)
    clf = build_classifier(backbone, probe, inputs.runtime, inputs.train.images.shape[-1], cfg.input_size)
    probs, speed = evaluate_classifier(clf, inputs)
    ckpt = new_checkpoint("resnet", inputs.config)
    ckpt.modules = {"probe": probe.state_dict()}
    ckpt.step, ckpt.done = fit.steps, True
    ckpt.extra = {"variant": variant, "resnet": asdict(cfg), "weights_sha256": sha, "random_init": sha is None,
                  "probe": asdict(pcfg), "fit": asdict(fit)}
    save_checkpoint(inputs.run.checkpoint(variant), ckpt)
    weights_line = (RANDOM_INIT_WARNING if sha is None
                    else f"ImageNet weights {Path(str(cfg.weights)).name} (sha256 {sha[:12]})")
    notes = [weights_line,
             f"only the final FC layer trained, on global-pool features of {cfg.input_size}x{cfg.input_size} "
             f"inputs; {fit.n_fit} fit / {fit.n_val} held-out rows"]
    summary = (f"The ResNet-{cfg.depth} baseline of Table IV (the paper's ref. [38]): {cfg.input_size}x"
               f"{cfg.input_size} ImageNet-normalised inputs, features from the global pooling layer (2048), and "
               "only a final FC (logistic) layer trained on the train split's labeled set.")
    if sha is None:
        summary = (f"**WARNING: RANDOM INITIALISATION.** {RANDOM_INIT_WARNING}. Re-run with "
                   f"`--resnet-weights-{cfg.depth} FILE` (a torchvision-style ImageNet state dict).\n\n" + summary)
    stages = (f"- Backbone: ResNet-{cfg.depth} ({weights_line}), frozen; features extracted once "
              f"({feat_rate:.1f} images/s, {inputs.runtime.description}).\n"
              f"- Final FC layer: full-batch Adam (lr {pcfg.lr}, L2 {pcfg.weight_decay}) on standardised features, "
              f"{fit.steps} steps, best held-out loss {fit.val_loss:.4f} at step {fit.best_step} (held-out accuracy "
              f"{fit.val_accuracy:.3f}).")
    path, row, card = finish_variant(
        inputs, variant, probs >= 0.5, probs, speed, notes, summary=summary, stages=stages,
        extra_tags=["resnet", "random-init" if sha is None else "imagenet"],
        fit=asdict(fit), probe=asdict(pcfg), resnet=asdict(cfg), weights_sha256=sha, random_init=sha is None,
        feature_images_per_s=feat_rate)
    return BaselineOutcome(variant, row, path, inputs.run.checkpoint(variant), card, tuple(warnings),
                           time.perf_counter() - t0)


def load_resnet(ckpt: Checkpoint, runtime: Runtime) -> GoNoGoClassifier:
    """Rebuild a ResNet baseline from its checkpoint (plus the ImageNet weights file it names, if any).

    Raises:
        BaselineError: the weights file is gone or changed.
    """
    cfg = ResNetBaselineConfig(**ckpt.extra["resnet"])
    backbone, _ = build_backbone(cfg, ckpt.extra.get("weights_sha256"))
    probe = LinearProbe(FEATURE_DIM)
    probe.load_state_dict(ckpt.modules["probe"])
    return build_classifier(backbone, probe, runtime, 128, cfg.input_size)
