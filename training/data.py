"""The trainers' inputs: ``sets/<split>/labeled.parquet`` and ``sets/train/gan_pool.parquet``, loaded once.

Images are read with :func:`pipeline.dataset.images.load_frame_image` (never outside the dataset), resized to the
model's input side when it is not the stored 128 (``cv2.INTER_AREA``) and kept as one uint8 tensor
N x 3 x S x S in memory; batches are converted to [-1, 1] floats on the fly (:func:`training.model.to_model_input`).
Nothing else of the dataset is read here: the sets are what `gonogo-data sets` materialised.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow as pa
import torch

from pipeline.dataset.directory import open_dataset
from pipeline.dataset.images import load_frame_image
from pipeline.labels.store import unflipped_id
from schemas.errors import GoNoGoError
from schemas.io import read_parquet
from schemas.layout import DatasetLayout
from schemas.progress import report_progress
from schemas.tables import GAN_POOL, LABELED
from training.config import AugmentConfig, GanConfig
from training.errors import TrainingDataError


@dataclass(frozen=True)
class LabeledSet:
    """A split's labeled set in memory (GO is the positive class)."""

    split: str
    images: torch.Tensor  # uint8 N x 3 x S x S, RGB
    go: torch.Tensor  # bool N
    frame_ids: tuple[str, ...]
    buildings: tuple[str, ...]
    recording_ids: tuple[str, ...]
    stamps_ns: tuple[int, ...]  # each frame's time on its recording's time base
    roles: tuple[str, ...]
    split_fingerprint: str
    labels_fingerprint: str

    def __len__(self) -> int:
        return int(self.images.shape[0])

    @property
    def n_go(self) -> int:
        return int(self.go.sum())

    @property
    def n_no_go(self) -> int:
        return len(self) - self.n_go

    def subset(self, index: Sequence[int] | torch.Tensor) -> LabeledSet:
        """The rows at ``index`` (same split and fingerprints)."""
        idx = torch.as_tensor(index, dtype=torch.long)
        pick = idx.tolist()
        return LabeledSet(
            split=self.split, images=self.images[idx], go=self.go[idx],
            frame_ids=tuple(self.frame_ids[i] for i in pick), buildings=tuple(self.buildings[i] for i in pick),
            recording_ids=tuple(self.recording_ids[i] for i in pick), stamps_ns=tuple(self.stamps_ns[i] for i in pick),
            roles=tuple(self.roles[i] for i in pick), split_fingerprint=self.split_fingerprint,
            labels_fingerprint=self.labels_fingerprint,
        )


@dataclass(frozen=True)
class GanPool:
    """The GAN's training images (train-split auto-positives, flipped twins mirrored)."""

    images: torch.Tensor  # uint8 N x 3 x S x S
    frame_ids: tuple[str, ...]
    split_fingerprint: str

    def __len__(self) -> int:
        return int(self.images.shape[0])


def resize_rgb(img: npt.NDArray[np.uint8], size: int) -> npt.NDArray[np.uint8]:
    """Resize an H x W x 3 RGB image to size x size (area interpolation when shrinking)."""
    if img.shape[0] == size and img.shape[1] == size:
        return img
    interp = cv2.INTER_AREA if img.shape[0] > size else cv2.INTER_LINEAR
    return np.asarray(cv2.resize(img, (size, size), interpolation=interp), dtype=np.uint8)


def images_to_tensor(images: npt.NDArray[np.uint8] | Sequence[npt.NDArray[np.uint8]], size: int) -> torch.Tensor:
    """N x H x W x 3 uint8 RGB (array or list) -> uint8 tensor N x 3 x size x size.

    Raises:
        ValueError: the images are not H x W x 3 uint8.
    """
    arrs = list(images)
    out = np.empty((len(arrs), 3, size, size), np.uint8)
    for i, img in enumerate(arrs):
        a = np.asarray(img)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"image {i}: expected H x W x 3 uint8 RGB, got {a.shape} {a.dtype}")
        out[i] = resize_rgb(a, size).transpose(2, 0, 1)
    return torch.from_numpy(out)


def load_images(layout: DatasetLayout, paths: Sequence[str], flipped: Sequence[bool], size: int,
                what: str) -> torch.Tensor:
    """Dataset images (relative ``paths``, mirrored where ``flipped``) as one uint8 tensor N x 3 x size x size.

    Raises:
        GoNoGoError: an image is missing or unreadable (the pipeline's own error).
    """
    out = torch.empty((len(paths), 3, size, size), dtype=torch.uint8)
    with report_progress(transient=True) as progress:
        task = progress.add_task(f"loading {what}", total=len(paths), info="")
        for i, (p, f) in enumerate(zip(paths, flipped, strict=True)):
            img = resize_rgb(load_frame_image(layout, p, f), size)
            out[i] = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))
            progress.advance(task)
    return out


def _read(schema_name: str, path: Path) -> pa.Table:
    schema = LABELED if schema_name == "labeled" else GAN_POOL
    if not path.exists():
        raise TrainingDataError(path, f"{schema_name} set not found",
                                "run `gonogo-data split` and `gonogo-data sets` on the dataset first")
    return read_parquet(schema, path)


def _one(values: list[str], path: Path, column: str) -> str:
    uniq = sorted(set(values))
    if len(uniq) > 1:
        raise TrainingDataError(path, f"mixed {column} values {uniq[:3]}", "re-run `gonogo-data sets`")
    return uniq[0] if uniq else ""


def load_labeled(dataset: Path | DatasetLayout, split: str, image_size: int = 128) -> LabeledSet:
    """Load ``sets/<split>/labeled.parquet`` and its images.

    Raises:
        TrainingDataError: the set is missing or empty.
    """
    layout = dataset if isinstance(dataset, DatasetLayout) else open_dataset(Path(dataset))
    path = layout.labeled(split)
    table = _read("labeled", path)
    if table.num_rows == 0:
        raise TrainingDataError(path, "labeled set is empty", "label frames, then re-run `gonogo-data sets`")
    d = table.to_pydict()
    try:
        images = load_images(layout, d["image_path"], [False] * table.num_rows, image_size, f"{split} set")
    except GoNoGoError as err:
        raise TrainingDataError(path, f"an image of the set is unreadable ({err})",
                                "re-ingest the recording or re-run `gonogo-data sets`") from err
    return LabeledSet(
        split=split, images=images, go=torch.tensor([lab == "go" for lab in d["label"]], dtype=torch.bool),
        frame_ids=tuple(d["frame_id"]), buildings=tuple(d["building"]), recording_ids=tuple(d["recording_id"]),
        stamps_ns=tuple(int(t) for t in d["stamp_ns"]), roles=tuple(d["role"]),
        split_fingerprint=_one(d["split_fingerprint"], path, "split_fingerprint"),
        labels_fingerprint=_one(d["labels_fingerprint"], path, "labels_fingerprint"),
    )


def labeled_frame_ids(dataset: Path | DatasetLayout, split: str) -> frozenset[str]:
    """The frame ids of ``sets/<split>/labeled.parquet`` (images not loaded); empty when the set is absent."""
    layout = dataset if isinstance(dataset, DatasetLayout) else open_dataset(Path(dataset))
    path = layout.labeled(split)
    if not path.exists():
        return frozenset()
    return frozenset(str(v) for v in _read("labeled", path).column("frame_id").to_pylist())


def load_gan_pool(dataset: Path | DatasetLayout, image_size: int = 128, limit: int = 0, seed: int = 0,
                  exclude: frozenset[str] = frozenset()) -> GanPool:
    """Load ``sets/train/gan_pool.parquet`` (a seeded subset of ``limit`` images when > 0).

    Args:
        exclude: unflipped frame ids to leave out, with their flipped twins (e.g. the labeled set's frames).

    Raises:
        TrainingDataError: the pool is missing or empty.
    """
    layout = dataset if isinstance(dataset, DatasetLayout) else open_dataset(Path(dataset))
    path = layout.gan_pool
    table = _read("gan_pool", path)
    if table.num_rows == 0:
        raise TrainingDataError(path, "GAN pool is empty (no auto-positive frames in the train split)",
                                "ingest more driving or check Algorithm 1's v_th")
    d = table.to_pydict()
    index = [i for i, fid in enumerate(d["frame_id"]) if unflipped_id(fid) not in exclude]
    if not index:
        raise TrainingDataError(path, "every GAN pool image is excluded", "exclude fewer frames")
    if 0 < limit < len(index):
        pick = np.random.default_rng(seed).choice(len(index), size=limit, replace=False)
        index = [index[i] for i in sorted(pick.tolist())]
    try:
        images = load_images(layout, [d["image_path"][i] for i in index], [d["flipped"][i] for i in index],
                              image_size, "GAN pool")
    except GoNoGoError as err:
        raise TrainingDataError(path, f"an image of the pool is unreadable ({err})",
                                "re-ingest the recording or re-run `gonogo-data sets`") from err
    return GanPool(images=images, frame_ids=tuple(d["frame_id"][i] for i in index),
                   split_fingerprint=_one(d["split_fingerprint"], path, "split_fingerprint"))


def photometric(images: torch.Tensor, brightness: float, contrast: float, gain: float,
                generator: torch.Generator, channel_shuffle: float = 0.0, grayscale: float = 0.0) -> torch.Tensor:
    """Random per-image photometric jitter of uint8 N x 3 x H x W RGB images (a new uint8 tensor).

    With probability ``channel_shuffle`` an image's colour channels are first put in a random order (a new
    palette with the same structure), and with probability ``grayscale`` it becomes grey (its channel mean
    in all three). Then each image gets per-channel gains uniform in [1 - gain, 1 + gain], a contrast factor
    about its mean uniform in [1 - contrast, 1 + contrast] and an additive shift uniform in
    [-brightness, brightness] of the full range, in that order; the result is clipped to [0, 255] and rounded.
    """
    if images.ndim != 4 or images.shape[1] != 3 or images.dtype != torch.uint8:
        raise ValueError(f"expected uint8 N x 3 x H x W, got {tuple(images.shape)} {images.dtype}")
    n = images.shape[0]

    def uniform(*shape: int, spread: float) -> torch.Tensor:
        return 1.0 + spread * (2.0 * torch.rand(*shape, generator=generator) - 1.0)

    x = images.float() / 255.0
    if channel_shuffle > 0:
        order = torch.argsort(torch.rand(n, 3, generator=generator), dim=1)
        keep = torch.rand(n, generator=generator) >= channel_shuffle
        order[keep] = torch.arange(3)
        x = torch.gather(x, 1, order.view(n, 3, 1, 1).expand_as(x))
    if grayscale > 0:
        grey = torch.rand(n, generator=generator) < grayscale
        x = torch.where(grey.view(n, 1, 1, 1), x.mean(dim=1, keepdim=True).expand_as(x), x)
    x = x * uniform(n, 3, 1, 1, spread=gain)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * uniform(n, 1, 1, 1, spread=contrast) + mean
    x = x + (uniform(n, 1, 1, 1, spread=brightness) - 1.0)
    return (x.clamp(0.0, 1.0) * 255.0).round().to(torch.uint8)


def shuffled_batches(images: torch.Tensor, batch_size: int, generator: torch.Generator) -> Iterator[torch.Tensor]:
    """Endless batches of ``images``: a new seeded permutation whenever the next batch would run past the end."""
    n = len(images)
    while True:
        order = torch.randperm(n, generator=generator)
        for start in range(0, max(n - batch_size, 0) + 1, batch_size):
            yield images[order[start:start + batch_size]]


def augment(images: torch.Tensor, cfg: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    """:func:`photometric` with the strengths of ``cfg`` (uint8 in, uint8 out)."""
    return photometric(images, cfg.brightness, cfg.contrast, cfg.gain, generator,
                       channel_shuffle=cfg.channel_shuffle, grayscale=cfg.grayscale)


@dataclass(frozen=True)
class GanTrainingPool:
    """The images the GAN and Gen^-1 train on, and the train positives kept out of them for a_th."""

    pool: GanPool
    threshold_ids: tuple[str, ...]  # unflipped ids of the train labeled set's GO frames the pool does not hold
    note: str  # what was left out, for logs and cards ("" when nothing)


def _labeled_go(layout: DatasetLayout) -> tuple[frozenset[str], frozenset[str]]:
    """(every frame id, the GO frame ids) of what the train labeled set holds or will hold.

    That is the labeled set's frames together with the first ``target_positives`` of the split's
    ``positives.parquet``: the seeded positives the set takes before any label. So a GAN trained before anyone
    labels (to rank the NO GO candidates) leaves out the positives the labeled set will hold, as one trained after
    does (an auto-positive rejected since by a hand NO GO stays out of the pool too). Empty without a split or set.
    """
    from pipeline.curation.queues import read_queue_ids
    from pipeline.curation.split import load_split

    ids: list[str] = []
    go: set[str] = set()
    if layout.split_json.exists() and layout.positives("train").exists():
        first = read_queue_ids(layout, "train", "positives")[: load_split(layout).target_positives]
        ids += first
        go.update(first)
    path = layout.labeled("train")
    if path.exists():
        d = _read("labeled", path).select(["frame_id", "label"]).to_pydict()
        labeled = [str(v) for v in d["frame_id"]]
        ids += labeled
        go.update(f for f, lab in zip(labeled, d["label"], strict=True) if lab == "go")
    return frozenset(ids), frozenset(go)


def gan_training_pool(dataset: Path | DatasetLayout, image_size: int, cfg: GanConfig, seed: int) -> GanTrainingPool:
    """The images the GAN and Gen^-1 train on, with train positives always kept out of them for a_th.

    The unsupervised threshold a_th (eq. 6) is a percentile of A on train positives, which must be images the
    GAN and Gen^-1 never saw. With ``cfg.exclude_labeled`` the train labeled set's frames (and their flipped
    twins) are all left out of the pool, so that the FC layer also sees its GO frames as new images, as it
    will see a new building's. When that would leave less than half of the pool, or without
    ``exclude_labeled``, only a seeded ``cfg.threshold_holdout`` share of the labeled set's positives that
    the pool holds is left out (at least one). ``cfg.pool_limit`` then takes a seeded subset of the rest.

    Raises:
        TrainingDataError: the pool is missing, empty, or wholly excluded.
    """
    layout = dataset if isinstance(dataset, DatasetLayout) else open_dataset(Path(dataset))
    labeled, labeled_go = _labeled_go(layout)
    ids = [str(v) for v in _read("gan_pool", layout.gan_pool).column("frame_id").to_pylist()]
    in_pool = {unflipped_id(f) for f in ids}
    dropped = sum(unflipped_id(f) in labeled for f in ids)
    exclude: frozenset[str]
    if dropped == 0:  # the labeled set's frames are not in the pool: its positives are unseen already
        exclude, note = frozenset(), ""
    elif cfg.exclude_labeled and 2 * dropped <= len(ids):
        exclude, note = labeled, f"{dropped} images of the labeled set left out"
    else:
        go_in_pool = sorted(labeled_go & in_pool)
        n_hold = min(len(go_in_pool), max(1, math.ceil(cfg.threshold_holdout * len(go_in_pool))))
        pick = np.random.default_rng(seed + 13).choice(len(go_in_pool), size=n_hold, replace=False) \
            if go_in_pool else np.empty(0, np.int64)
        exclude = frozenset(go_in_pool[i] for i in pick.tolist())
        note = (f"{len(exclude)} of the labeled set's {len(go_in_pool)} GO frames in the pool held out for a_th "
                "(fitted on images the GAN has not seen)")
        if cfg.exclude_labeled:
            note = (f"{dropped} of the GAN pool's {len(ids)} images are in the labeled set; leaving them out would "
                    f"leave fewer than half, so they stay in the pool, but {note}")
    pool = load_gan_pool(layout, image_size, cfg.pool_limit, seed, exclude)
    used = {unflipped_id(f) for f in pool.frame_ids}
    return GanTrainingPool(pool=pool, threshold_ids=tuple(sorted(labeled_go - used)), note=note)


def degrade(images: torch.Tensor, blur: bool, noise: float, generator: torch.Generator) -> torch.Tensor:
    """Optionally blur (3 x 3 binomial kernel) uint8 N x 3 x H x W images, then add Gaussian pixel noise of
    standard deviation ``noise`` grey levels; clipped and rounded back to uint8 (a new tensor)."""
    if not blur and noise <= 0:
        return images.clone()
    x = images.float()
    if blur:
        k = torch.tensor([1.0, 2.0, 1.0])
        kernel = (k[:, None] * k[None, :] / 16.0).expand(x.shape[1], 1, 3, 3).contiguous()
        x = torch.nn.functional.conv2d(torch.nn.functional.pad(x, (1, 1, 1, 1), mode="replicate"), kernel,
                                       groups=x.shape[1])
    if noise > 0:
        x = x + noise * torch.randn(x.shape, generator=generator)
    return x.round().clamp(0.0, 255.0).to(torch.uint8)


def random_flip(images: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Mirror each of N x C x H x W images left-right with probability 1/2."""
    mask = torch.rand(images.shape[0], generator=generator) < 0.5
    return torch.where(mask.view(-1, 1, 1, 1), images.flip(-1), images)


def flip(images: torch.Tensor) -> torch.Tensor:
    """Mirror N x C x H x W images left-right (a flipped twin)."""
    return images.flip(-1)
