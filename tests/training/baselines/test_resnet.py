"""ResNet-50/152 in plain PyTorch: torchvision's names and shapes, loading a torchvision state dict."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from training.baselines.errors import BaselineError
from training.baselines.resnet import (
    DEPTHS,
    FEATURE_DIM,
    IMAGENET_MEAN,
    IMAGENET_STD,
    ResNet,
    ResNetBaselineConfig,
    build_backbone,
    file_sha256,
    load_weights,
    preprocess,
)


def _blocks(model: ResNet) -> tuple[int, ...]:
    return tuple(len(getattr(model, f"layer{i}")) for i in range(1, 5))


@pytest.mark.parametrize("depth", [50, 152])
def test_resnet_has_torchvision_names_and_block_counts(depth: int) -> None:
    with torch.device("meta"):
        model = ResNet(depth)
    assert _blocks(model) == DEPTHS[depth] == {50: (3, 4, 6, 3), 152: (3, 8, 36, 3)}[depth]
    shapes = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    # a few of torchvision's own keys and shapes (torchvision.models.resnet50/152 state dicts)
    assert shapes["conv1.weight"] == (64, 3, 7, 7)
    assert shapes["layer1.0.downsample.0.weight"] == (256, 64, 1, 1)
    assert shapes["layer1.0.downsample.1.running_var"] == (256,)
    assert shapes["layer2.0.conv2.weight"] == (128, 128, 3, 3)  # v1.5: the stride sits on the 3x3 conv
    assert shapes["layer4.2.conv3.weight"] == (2048, 512, 1, 1)
    assert shapes["fc.weight"] == (1000, 2048)
    assert "layer1.0.bn3.num_batches_tracked" in shapes
    n_params = sum(v.numel() for k, v in model.state_dict().items() if "running" not in k and "num_batches" not in k)
    # torchvision: resnet50 25,557,032 parameters, resnet152 60,192,808
    assert n_params == {50: 25_557_032, 152: 60_192_808}[depth]


def test_preprocess_resizes_and_normalises_like_imagenet() -> None:
    x = torch.zeros(1, 3, 128, 128)  # model input 0 = uint8 128
    out = preprocess(x)
    assert out.shape == (1, 3, 224, 224)
    for c in range(3):
        expected = (128 / 255 - IMAGENET_MEAN[c]) / IMAGENET_STD[c]
        assert out[0, c].mean().item() == pytest.approx(expected, abs=1e-5)


def test_load_weights_accepts_a_torchvision_state_dict(tmp_path: Path) -> None:
    torch.manual_seed(1)
    source = ResNet(50).eval()
    assert source.layer2[0].conv2.stride == (2, 2) and source.layer2[0].conv1.stride == (1, 1)
    for m in source.modules():  # non-trivial BN statistics, so running stats matter
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    state = {f"module.{k}": v for k, v in source.state_dict().items()}  # DataParallel prefix, ImageNet fc kept
    path = tmp_path / "resnet50-imagenet.pth"
    torch.save({"state_dict": state}, path)
    target, sha = build_backbone(ResNetBaselineConfig(depth=50, weights=str(path)))
    assert sha == file_sha256(path)
    x = torch.randn(2, 3, 32, 32)
    with torch.no_grad():
        f = target.features(x)
        assert torch.allclose(f, source.features(x))
    assert f.shape == (2, FEATURE_DIM) and bool((f >= 0).all())  # ReLU before global average pooling
    info = load_weights(target, path)
    assert info.loaded == len([k for k in source.state_dict() if not k.startswith("fc.")])
    assert set(info.ignored) == {"fc.weight", "fc.bias"}
    with pytest.raises(BaselineError, match="weights file changed"):
        build_backbone(ResNetBaselineConfig(depth=50, weights=str(path)), expect_sha256="0" * 64)


def test_load_weights_reports_bad_files(tmp_path: Path) -> None:
    with torch.device("meta"):
        model = ResNet(50)
    model = model.to_empty(device="cpu")
    with pytest.raises(BaselineError, match="not found"):
        load_weights(model, tmp_path / "absent.pth")
    bad = tmp_path / "bad.pth"
    torch.save({"epoch": 3}, bad)
    with pytest.raises(BaselineError, match="not a state dict of tensors"):
        load_weights(model, bad)
    partial = {k: v for k, v in model.state_dict().items() if not k.startswith("layer3.5.")}
    torch.save(partial, bad)
    with pytest.raises(BaselineError, match=r"backbone tensors missing.*not a ResNet-50"):
        load_weights(model, bad)
    wrong = dict(model.state_dict())
    wrong["conv1.weight"] = torch.zeros(64, 3, 3, 3)
    torch.save(wrong, bad)
    with pytest.raises(BaselineError, match="shape mismatch"):
        load_weights(model, bad)
    bad.write_bytes(b"not a torch file")
    with pytest.raises(BaselineError, match="cannot read weights"):
        load_weights(model, bad)
