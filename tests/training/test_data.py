"""Photometric augmentation, random mirroring, and the images the GAN and Gen^-1 train on."""

from __future__ import annotations

import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch

from schemas.layout import DatasetLayout
from tests.factories import FactoryDataset
from training.config import AugmentConfig, GanConfig
from training.data import GanTrainingPool, augment, photometric, random_flip


def _images(n: int = 16, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(30, 220, (n, 3, 8, 8), generator=g, dtype=torch.uint8)


def test_photometric_zero_strength_is_identity() -> None:
    x = _images()
    out = photometric(x, 0.0, 0.0, 0.0, torch.Generator().manual_seed(1))
    assert out.dtype == torch.uint8 and out.shape == x.shape
    assert torch.equal(out, x)


def test_photometric_is_seeded_per_image_and_bounded() -> None:
    x = _images()
    a = photometric(x, 0.2, 0.3, 0.2, torch.Generator().manual_seed(3))
    b = photometric(x, 0.2, 0.3, 0.2, torch.Generator().manual_seed(3))
    c = photometric(x, 0.2, 0.3, 0.2, torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)
    # every image changes, and by different amounts (per-image parameters, not one global jitter)
    shift = (a.float() - x.float()).mean(dim=(1, 2, 3))
    assert (shift.abs() > 0).all() and shift.std() > 1.0
    # per-channel gains change the colour balance, not only the brightness
    ratio = a.float().mean(dim=(2, 3)) / x.float().mean(dim=(2, 3)).clamp(min=1)
    assert (ratio.max(dim=1).values - ratio.min(dim=1).values).mean() > 0.02


def test_photometric_brightness_only_shifts_within_range() -> None:
    x = torch.full((200, 3, 2, 2), 128, dtype=torch.uint8)
    out = photometric(x, 0.2, 0.0, 0.0, torch.Generator().manual_seed(0)).float()
    d = out[:, :, 0, 0] - 128.0
    assert torch.allclose(d, d[:, :1].expand_as(d))  # the same shift on every channel
    assert d.abs().max() <= 0.2 * 255 + 1 and d.abs().max() > 0.15 * 255  # uses the range, stays inside it


def test_photometric_clips_instead_of_wrapping() -> None:
    x = torch.full((50, 3, 2, 2), 250, dtype=torch.uint8)
    out = photometric(x, 0.5, 0.0, 0.0, torch.Generator().manual_seed(0))
    assert int(out.min()) >= 250 - int(0.5 * 255) - 1  # no uint8 wrap-around to small values
    assert int(out.max()) == 255


def test_photometric_rejects_wrong_input() -> None:
    with pytest.raises(ValueError, match="uint8"):
        photometric(torch.zeros(2, 3, 4, 4), 0.1, 0.1, 0.1, torch.Generator())


def test_augment_uses_the_config_strengths() -> None:
    x = _images()
    cfg = AugmentConfig(stages=("fc",), brightness=0.1, contrast=0.2, gain=0.05)
    assert torch.equal(augment(x, cfg, torch.Generator().manual_seed(5)),
                       photometric(x, 0.1, 0.2, 0.05, torch.Generator().manual_seed(5)))


def test_random_flip_mirrors_about_half() -> None:
    x = _images(200)
    out = random_flip(x, torch.Generator().manual_seed(0))
    mirrored = torch.tensor([torch.equal(o, i.flip(-1)) for o, i in zip(out, x, strict=True)])
    same = torch.tensor([torch.equal(o, i) for o, i in zip(out, x, strict=True)])
    assert bool((mirrored | same).all())
    assert 60 < int(mirrored.sum()) < 140


def test_shuffled_batches_cover_each_epoch_once_and_handle_small_pools() -> None:
    import torch

    from training.data import shuffled_batches

    images = torch.arange(10).view(10, 1)
    stream = shuffled_batches(images, 4, torch.Generator().manual_seed(0))
    epoch = [next(stream) for _ in range(2)]  # 2 full batches per epoch; the remainder waits for the next one
    seen = torch.cat(epoch).flatten().tolist()
    assert len(seen) == 8 and len(set(seen)) == 8
    small = shuffled_batches(images[:3], 4, torch.Generator().manual_seed(0))
    assert sorted(next(small).flatten().tolist()) == [0, 1, 2]


def test_photometric_channel_shuffle_permutes_the_palette_of_some_images() -> None:
    x = torch.zeros(200, 3, 2, 2, dtype=torch.uint8)
    x[:, 0], x[:, 1], x[:, 2] = 200, 100, 10
    out = photometric(x, 0.0, 0.0, 0.0, torch.Generator().manual_seed(0), channel_shuffle=0.5)[:, :, 0, 0]
    # every output is a permutation of the input's channel values; about half are a new order
    assert bool((out.sort(dim=1).values == torch.tensor([10, 100, 200], dtype=torch.uint8)).all())
    changed = int((out != torch.tensor([200, 100, 10], dtype=torch.uint8)).any(dim=1).sum())
    assert 50 < changed < 150  # p = 0.5, and one in six drawn orders is the identity
    same = photometric(x, 0.0, 0.0, 0.0, torch.Generator().manual_seed(0), channel_shuffle=0.0)
    assert torch.equal(same, x)


def test_photometric_grayscale_makes_channels_equal() -> None:
    x = _images(300)
    out = photometric(x, 0.0, 0.0, 0.0, torch.Generator().manual_seed(2), grayscale=0.3)
    grey = (out[:, 0] == out[:, 1]).all(dim=(1, 2)) & (out[:, 1] == out[:, 2]).all(dim=(1, 2))
    assert 50 < int(grey.sum()) < 130
    expected = x[grey].float().mean(dim=1).round()
    assert torch.allclose(out[grey][:, 0].float(), expected, atol=1.0)  # the channel mean
    assert torch.equal(out[~grey], x[~grey])


def test_augment_config_rejects_bad_probabilities() -> None:
    from training.errors import ConfigError

    with pytest.raises(ConfigError, match="probabilities"):
        AugmentConfig(channel_shuffle=1.5)


def test_gan_pool_leaves_out_the_labeled_frames_and_their_twins(gonet_dataset: FactoryDataset) -> None:
    from pipeline.labels.store import unflipped_id
    from training.data import labeled_frame_ids, load_gan_pool

    root = gonet_dataset.layout.root
    every = labeled_frame_ids(root, "train")
    labeled = frozenset(sorted(every)[: len(every) // 2])  # half of them, so that some pool is left
    full = load_gan_pool(root, 32)
    kept = load_gan_pool(root, 32, exclude=labeled)
    in_pool = {unflipped_id(f) for f in full.frame_ids} & labeled
    assert in_pool  # the labeled positives come from the pool
    assert not {unflipped_id(f) for f in kept.frame_ids} & labeled
    dropped = sum(unflipped_id(f) in labeled for f in full.frame_ids)
    assert len(kept) == len(full) - dropped and dropped == 2 * len(in_pool)  # each with its flipped twin
    assert labeled_frame_ids(root, "no-such-split") == frozenset()


def _check_threshold_positives_unseen(root: Path, cfg: GanConfig) -> GanTrainingPool:
    """The pool the GAN and Gen^-1 get under ``cfg``: a_th's positives are labeled GO frames, none in it."""
    from pipeline.labels.store import unflipped_id
    from training.data import gan_training_pool

    selected = gan_training_pool(root, 32, cfg, 0)
    train = pq.read_table(DatasetLayout(root).labeled("train"), columns=["frame_id", "label"]).to_pydict()
    go = {f for f, lab in zip(train["frame_id"], train["label"], strict=True) if lab == "go"}
    assert selected.threshold_ids and set(selected.threshold_ids) <= go
    assert not set(selected.threshold_ids) & {unflipped_id(f) for f in selected.pool.frame_ids}  # twins too
    return selected


@pytest.mark.parametrize("profile", ["cpu", "paper"])
def test_gan_training_pool_keeps_positives_out_for_a_th_in_every_profile(
        gonet_dataset: FactoryDataset, profile: str) -> None:
    from training.config import resolve_config
    from training.data import load_gan_pool

    root = gonet_dataset.layout.root  # every positive of this dataset is in the labeled set
    full = load_gan_pool(root, 32)
    cfg = resolve_config(profile).gan
    selected = _check_threshold_positives_unseen(root, cfg)
    # the cpu profile keeps the pool (the labeled set is most of it) and the paper one leaves the labeled set
    # in it: either way a seeded quarter of the labeled positives is held out, with their flipped twins
    n_go_in_pool = len({f.removesuffix(":flip") for f in full.frame_ids})
    assert len(selected.threshold_ids) == math.ceil(cfg.threshold_holdout * n_go_in_pool)
    assert len(selected.pool) == len(full) - 2 * len(selected.threshold_ids)
    assert f"{len(selected.threshold_ids)} of the labeled set's" in selected.note
    assert ("so they stay in the pool, but" in selected.note) == (profile == "cpu")
    assert "GO frames in the pool held out for a_th (fitted on images the GAN has not seen)" in selected.note


def test_gan_training_pool_leaves_the_labeled_set_out_when_the_pool_allows(tmp_path: Path) -> None:
    from tests.training.gonet_fixtures import make_sets_dataset
    from training.config import resolve_config
    from training.data import labeled_frame_ids

    ds = make_sets_dataset(tmp_path / "ds", frames_per_recording=48, positives=4, negatives=4)
    selected = _check_threshold_positives_unseen(ds.layout.root, resolve_config("cpu").gan)
    labeled = labeled_frame_ids(ds.layout.root, "train")
    assert not {f.removesuffix(":flip") for f in selected.pool.frame_ids} & labeled  # the whole labeled set
    assert "images of the labeled set left out" in selected.note


def test_gan_config_refuses_no_threshold_holdout() -> None:
    from training.errors import ConfigError

    with pytest.raises(ConfigError, match="a_th needs train positives the GAN never saw"):
        GanConfig(threshold_holdout=0.0)


def test_degrade_blurs_then_adds_seeded_noise() -> None:
    from training.data import degrade

    x = torch.zeros(4, 3, 9, 9, dtype=torch.uint8)
    x[:, :, 4, 4] = 160
    assert torch.equal(degrade(x, False, 0.0, torch.Generator()), x)
    blurred = degrade(x, True, 0.0, torch.Generator())
    assert int(blurred[0, 0, 4, 4]) == 40 and int(blurred[0, 0, 4, 5]) == 20 and int(blurred[0, 0, 3, 3]) == 10
    assert int(blurred.sum()) == int(x.sum())  # the binomial kernel keeps the mean away from the borders
    flat = torch.full((2, 3, 64, 64), 128, dtype=torch.uint8)
    a = degrade(flat, False, 8.0, torch.Generator().manual_seed(1))
    b = degrade(flat, False, 8.0, torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    assert 7.0 < float((a.float() - 128).std()) < 9.0
