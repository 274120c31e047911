"""Per-building calibration of GONet's features from the building's own auto-positives (``calibration=...``).

On a building the model has never seen, R and D shift by a building-specific amount (on the demo data the R
branch's contribution to the logit fell by 10-17 for both classes: ``docs/cpu_profile.md``), so the FC layer's
0.5 cut lands elsewhere. A robot in a new building produces GO examples on its own (Algorithm 1's
auto-positives need no person), so each building's features can be standardised on them:

* statistics, per unit of each feature map (every element of R, D and F): the median and the interquartile range
  (IQR / 1.349, a robust standard deviation, floored at :data:`SCALE_FLOOR` of the map's median scale so that a
  unit that hardly varies on GO frames cannot blow up) of the building's auto-positive images, flipped twins
  included, at most :data:`MAX_FRAMES` unflipped frames (the first by sha256 of the frame id: no seed, no label);
* a train building: its auto-positives in ``sets/train/gan_pool.parquet`` minus the train labeled set's frames and
  their twins, so the FC layer's fit and hold-out frames never enter the statistics they are standardised with
  (as a validation or test building's evaluated frames never enter its own);
* a validation or test building: only the auto-positives of its calibration part
  (:func:`pipeline.curation.sets.calibration_frames`), fixed and fingerprinted at split time: no label event is read,
  and no calibration frame or twin is in the building's queues or sets;
* the FC layer is trained on, and applied to, each building's standardised maps ``(x - median_b) / scale_b``;
* the unsupervised variants compare A with a per-building a_th: the ``eval.unsup_percentile`` percentile of A on
  the same frames (the train buildings keep the a_th of the positives kept out of the GAN's pool).

Which kind it is: a *feature* calibration for the FC variants. The per-unit scale changes the weight each unit has
in the FC layer's linear maps, so the ranking of a building's frames (the AUROC) changes, not only the cut. For the
unsupervised variants it is a *cut* calibration: per building, A meets another a_th, which cannot change the AUROC
on a one-building set.

The statistics live in ``RUN_DIR/calibration/checkpoint.pt`` (kind ``calibration``): the train buildings' are
written by `gonogo-train fc` (and their token recorded in every calibrated FC checkpoint), the validation and test
buildings' are recomputed by `gonogo-train evaluate` from the split's calibration parts.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import torch
from torch import Tensor

from pipeline.curation.sets import calibration_frames
from pipeline.curation.split import load_split
from pipeline.labels.store import unflipped_id
from schemas.errors import GoNoGoError
from schemas.io import read_parquet
from schemas.layout import DatasetLayout, RunLayout
from schemas.tables import GAN_POOL
from training.checkpoint import Backbone, load_checkpoint, new_checkpoint, save_checkpoint
from training.config import TrainConfig
from training.data import LabeledSet, labeled_frame_ids, load_images
from training.errors import CalibrationError, CheckpointError, TrainingDataError
from training.features import ExtractedFeatures, FeatureStandardiser, anomaly_score, extract_features
from training.metrics import percentile_threshold
from training.runtime import Runtime

STAGE = "calibration"  # RUN_DIR/calibration/checkpoint.pt
STATISTICS = {  # calibration mode -> what each unit x of a map becomes
    "shift": "x - median per unit",
    "map": "(x - median per unit) / (median over the map's units of IQR / 1.349)",
    "features": "(x - median per unit) / (IQR / 1.349 per unit)",
}
KINDS = {  # calibration mode -> its kind for an FC variant (the unsupervised variants' is always a cut)
    "shift": "shift",
    "map": "map scale",
    "features": "features",
}
SCALE_FLOOR = 0.1  # a unit's scale is at least this share of the median scale of its map
MIN_FRAMES = 10  # fewer unflipped auto-positives than this cannot calibrate a building
MAX_FRAMES = 1000  # at most this many unflipped frames (with their twins) per building
IQR_TO_SD = 1.349  # IQR of a normal distribution in standard deviations
TRAIN_SOURCE = "its auto-positives in sets/train/gan_pool.parquet, the train labeled set's frames and twins left out"
PART_SOURCE = "the auto-positives of its calibration part (split.json), no label read"


class CalibrationWarning(UserWarning):
    """A calibrated variant was loaded without a building: it uses the train buildings' pooled statistics."""


@dataclass(frozen=True)
class BuildingStats:
    """One building's calibration: per-unit center and scale of each map, and the scalar residuals of its frames."""

    building: str
    split: str  # train, val or test
    source: str  # where the frames came from (TRAIN_SOURCE or PART_SOURCE)
    frame_ids: tuple[str, ...]  # the images the statistics were computed on (flipped twins end in :flip)
    center: Mapping[str, Tensor]  # map -> C x H x W
    scale: Mapping[str, Tensor]  # map -> C x H x W, > 0
    r_s: npt.NDArray[np.float64]  # R_s of each image (for the per-building a_th)
    d_s: npt.NDArray[np.float64]

    @property
    def n_images(self) -> int:
        return len(self.frame_ids)

    @property
    def n_frames(self) -> int:
        """Distinct unflipped frames."""
        return len({unflipped_id(f) for f in self.frame_ids})

    @property
    def fingerprint(self) -> str:
        """sha256 of the sorted frame ids."""
        return hashlib.sha256("\n".join(sorted(self.frame_ids)).encode()).hexdigest()

    def standardiser(self) -> FeatureStandardiser:
        return FeatureStandardiser(dict(self.center), dict(self.scale))

    def threshold(self, subset: str, lam: float, percentile: float) -> tuple[float, float]:
        """(a_th, scale) of an unsupervised variant on this building: the percentile of A on its frames, and the
        standard deviation of A there."""
        a = anomaly_score(self.r_s, self.d_s, lam, subset)
        return percentile_threshold(a, percentile), float(np.std(a)) or 1e-3

    def describe(self) -> str:
        return (f"{self.building} ({self.split}): {self.n_images} images ({self.n_frames} auto-positive frames and "
                "their twins)")

    def summary(self) -> dict[str, Any]:
        """JSON-able facts for metrics.json and the card."""
        return {"split": self.split, "source": self.source, "n_frames": self.n_frames, "n_images": self.n_images,
                "fingerprint": self.fingerprint, "median_R_s": float(np.median(self.r_s)),
                "median_D_s": float(np.median(self.d_s))}


@dataclass(frozen=True)
class RunCalibration:
    """A run's calibration: every building's statistics on one backbone; ``token`` names the train statistics the
    FC layers were fitted on."""

    mode: str  # shift, map or features (STATISTICS)
    token: str
    gan_token: str
    invgen_token: str
    buildings: Mapping[str, BuildingStats] = field(default_factory=dict)

    def stats(self, building: str) -> BuildingStats:
        """The statistics of ``building``.

        Raises:
            CalibrationError: the building has none.
        """
        if building not in self.buildings:
            raise CalibrationError(building, f"no calibration in this run (calibrated: {sorted(self.buildings)})",
                                   "run `gonogo-train evaluate` on the run (it calibrates the validation and test "
                                   "buildings), or pick a calibrated building")
        return self.buildings[building]

    def with_stats(self, stats: Sequence[BuildingStats]) -> RunCalibration:
        """A copy with ``stats`` added (replacing those of the same buildings)."""
        return replace(self, buildings={**self.buildings, **{s.building: s for s in stats}})

    def train_buildings(self) -> list[str]:
        return sorted(b for b, s in self.buildings.items() if s.split == "train")

    def pooled_train(self) -> BuildingStats:
        """The mean of the train buildings' centers and scales: what a building without a calibration gets."""
        train = [self.buildings[b] for b in self.train_buildings()]
        if not train:
            raise CalibrationError("calibration", "holds no train building", "re-run `gonogo-train fc`")
        maps = list(train[0].center)
        return BuildingStats(
            building="(train buildings pooled)", split="train", source="mean of the train buildings' statistics",
            frame_ids=tuple(f for s in train for f in s.frame_ids),
            center={k: torch.stack([s.center[k] for s in train]).mean(0) for k in maps},
            scale={k: torch.stack([s.scale[k] for s in train]).mean(0) for k in maps},
            r_s=np.concatenate([s.r_s for s in train]), d_s=np.concatenate([s.d_s for s in train]))


def check_mode(mode: str) -> str:
    """Refuse anything but a calibration mode of :data:`STATISTICS`."""
    if mode not in STATISTICS:
        raise CalibrationError(repr(mode), "not a calibration mode", f"use one of {', '.join(STATISTICS)}")
    return mode


def robust_stats(values: Tensor, mode: str = "features") -> tuple[Tensor, Tensor]:
    """Center and scale (each C x H x W) of N x C x H x W values (N >= 1): the per-unit median, and per ``mode``
    a scale of 1 (``shift``), the median over the units of IQR / 1.349 (``map``) or each unit's own IQR / 1.349
    floored at :data:`SCALE_FLOOR` of that median (``features``)."""
    check_mode(mode)
    x = values.detach().float().cpu().flatten(1).numpy()
    q25, q50, q75 = np.quantile(x, [0.25, 0.5, 0.75], axis=0)
    spread = (q75 - q25) / IQR_TO_SD
    typical = max(float(np.median(spread)), 1e-6)
    if mode == "shift":
        scale = np.ones_like(spread)
    elif mode == "map":
        scale = np.full_like(spread, typical)
    else:
        scale = np.maximum(spread, max(typical * SCALE_FLOOR, 1e-6))
    shape = values.shape[1:]
    center = torch.from_numpy(q50.astype(np.float32)).view(shape)
    return center, torch.from_numpy(scale.astype(np.float32)).view(shape)


def stats_from_features(feats: ExtractedFeatures, *, building: str, split: str, source: str,
                        frame_ids: Sequence[str], mode: str = "features") -> BuildingStats:
    """A building's statistics from the features of its calibration images."""
    center, scale = {}, {}
    for k, v in feats.feats.items():
        center[k], scale[k] = robust_stats(v, mode)
    return BuildingStats(building=building, split=split, source=source, frame_ids=tuple(frame_ids), center=center,
                         scale=scale, r_s=np.asarray(feats.r_s, np.float64), d_s=np.asarray(feats.d_s, np.float64))


def _cap(frames: pa.Table, what: str) -> pa.Table:
    """At most MAX_FRAMES unflipped frames (with their twins), the first by sha256 of the frame id; refuses fewer
    than MIN_FRAMES."""
    ids = [str(v) for v in frames.column("frame_id").to_pylist()]
    unflipped = sorted({unflipped_id(f) for f in ids}, key=lambda f: hashlib.sha256(f.encode()).hexdigest())
    if len(unflipped) < MIN_FRAMES:
        raise CalibrationError(what, f"{len(unflipped)} auto-positive frames, fewer than the {MIN_FRAMES} a "
                               "calibration needs", "record more driving in the building, or train with "
                               "`--set calibration=none`")
    keep = set(unflipped[:MAX_FRAMES])
    return frames.filter(pa.array([unflipped_id(f) in keep for f in ids], pa.bool_()))


def _stats_of_frames(layout: DatasetLayout, backbone: Backbone, rt: Runtime, frames: pa.Table, image_size: int, *,
                     building: str, split: str, source: str, mode: str) -> BuildingStats:
    frames = _cap(frames, f"{building} ({split})")
    paths = [str(p) for p in frames.column("image_path").to_pylist()]
    flipped = [bool(f) for f in frames.column("flipped").to_pylist()]
    try:
        images = load_images(layout, paths, flipped, image_size, f"calibration of {building}")
    except GoNoGoError as err:
        raise TrainingDataError(building, f"a calibration image is unreadable ({err})",
                                "re-ingest the recording or re-run `gonogo-data sets`") from err
    feats = extract_features(backbone.module, images, rt, batch_size=100)
    return stats_from_features(feats, building=building, split=split, source=source, mode=mode,
                               frame_ids=[str(f) for f in frames.column("frame_id").to_pylist()])


def train_frames(layout: DatasetLayout, building: str) -> pa.Table:
    """A train building's calibration frames: its GAN pool rows (twins included) whose frame is not in the train
    labeled set.

    Raises:
        TrainingDataError: no GAN pool.
    """
    if not layout.gan_pool.exists():
        raise TrainingDataError(layout.gan_pool, "GAN pool not found", "run `gonogo-data sets` first")
    pool = read_parquet(GAN_POOL, layout.gan_pool)
    pool = pool.filter(pc.equal(pool.column("building"), building))
    labeled = labeled_frame_ids(layout, "train")
    keep = [unflipped_id(str(f)) not in labeled for f in pool.column("frame_id").to_pylist()]
    return pool.filter(pa.array(keep, pa.bool_())).select(["frame_id", "image_path", "flipped"])


def train_building_stats(layout: DatasetLayout, backbone: Backbone, rt: Runtime, train: LabeledSet,
                         image_size: int, mode: str) -> list[BuildingStats]:
    """The statistics of every building of the train labeled set (:func:`train_frames`).

    Raises:
        CalibrationError: a building has too few frames.
    """
    return [_stats_of_frames(layout, backbone, rt, train_frames(layout, b), image_size, building=b, split="train",
                             source=TRAIN_SOURCE, mode=mode) for b in sorted(set(train.buildings))]


def part_stats(layout: DatasetLayout, backbone: Backbone, rt: Runtime, building: str, image_size: int,
               mode: str) -> BuildingStats:
    """A validation or test building's statistics, from the auto-positives of its calibration part alone (flipped
    twins included); reads no label.

    Raises:
        SplitError: the split has no calibration parts or ``building`` is neither a validation nor a test building.
        CalibrationError: too few calibration frames.
    """
    split = load_split(layout).split_of(building) or "?"
    frames = calibration_frames(layout, building, flipped_twins=True)
    return _stats_of_frames(layout, backbone, rt, frames, image_size, building=building, split=split,
                            source=PART_SOURCE, mode=mode)


def split_has_calibration(layout: DatasetLayout) -> bool:
    """Whether the dataset's split set calibration parts aside (a split with validation buildings does)."""
    return load_split(layout).calibration is not None


def standardise(feats: ExtractedFeatures, buildings: Sequence[str], cal: RunCalibration) -> ExtractedFeatures:
    """The maps of ``feats`` standardised row by row with the statistics of each row's building (``buildings``, one
    per row); the scalar residuals stay as they are.

    Raises:
        CalibrationError: a building has no statistics.
    """
    if len(buildings) != len(feats):
        raise ValueError(f"{len(buildings)} buildings for {len(feats)} rows")
    names = np.asarray(buildings, dtype=object)
    out = {k: torch.empty_like(v, dtype=torch.float32) for k, v in feats.feats.items()}
    for b in sorted(set(buildings)):
        s = cal.stats(b)
        idx = torch.as_tensor(np.flatnonzero(names == b), dtype=torch.long)
        for k, v in feats.feats.items():
            out[k][idx] = (v[idx].float() - s.center[k]) / s.scale[k]
    return ExtractedFeatures(feats=out, r_s=feats.r_s, d_s=feats.d_s)


def save_calibration(run: RunLayout, cal: RunCalibration, config: TrainConfig) -> None:
    """Write ``RUN_DIR/calibration/checkpoint.pt`` atomically."""
    ckpt = new_checkpoint(STAGE, config)
    ckpt.token, ckpt.done = cal.token, True
    ckpt.modules = {b: {**{f"{k}.center": v for k, v in s.center.items()},
                        **{f"{k}.scale": v for k, v in s.scale.items()},
                        "r_s": torch.from_numpy(s.r_s), "d_s": torch.from_numpy(s.d_s)}
                    for b, s in cal.buildings.items()}
    ckpt.extra = {"gan_token": cal.gan_token, "invgen_token": cal.invgen_token, "mode": cal.mode,
                  "statistic": STATISTICS[cal.mode], "scale_floor": SCALE_FLOOR, "max_frames": MAX_FRAMES,
                  "buildings": {b: {"split": s.split, "source": s.source, "frame_ids": list(s.frame_ids)}
                                for b, s in cal.buildings.items()}}
    save_checkpoint(run.checkpoint(STAGE), ckpt)


def load_calibration(run: RunLayout, backbone: Backbone) -> RunCalibration:
    """Read the run's calibration and check it was made on ``backbone``.

    Raises:
        CheckpointError: missing, or made on another GAN / Gen^-1.
    """
    path = run.checkpoint(STAGE)
    ckpt = load_checkpoint(path, STAGE)
    if ckpt.extra.get("gan_token") != backbone.gan.token or ckpt.extra.get("invgen_token") != backbone.invgen.token:
        raise CheckpointError(path, "calibrated on another GAN / Gen^-1 than the run's current ones",
                              "re-run `gonogo-train fc` on this run")
    out = {}
    for b, meta in ckpt.extra.get("buildings", {}).items():
        m = ckpt.modules[b]
        maps = [k.split(".")[0] for k in m if k.endswith(".center")]
        out[b] = BuildingStats(building=b, split=str(meta["split"]), source=str(meta["source"]),
                               frame_ids=tuple(str(f) for f in meta["frame_ids"]),
                               center={k: m[f"{k}.center"] for k in maps}, scale={k: m[f"{k}.scale"] for k in maps},
                               r_s=m["r_s"].double().numpy(), d_s=m["d_s"].double().numpy())
    return RunCalibration(mode=check_mode(str(ckpt.extra.get("mode", "features"))), token=ckpt.token,
                          gan_token=str(ckpt.extra["gan_token"]),
                          invgen_token=str(ckpt.extra["invgen_token"]), buildings=out)


def stats_for(cal: RunCalibration, building: str | None) -> BuildingStats:
    """The statistics a calibrated variant uses on ``building``; without one, the train buildings' pooled statistics
    (with a :class:`CalibrationWarning`: a new building should be calibrated on its own auto-positives).

    Raises:
        CalibrationError: ``building`` has no statistics.
    """
    if building is not None:
        return cal.stats(building)
    warnings.warn("a calibrated variant without a building uses the train buildings' pooled statistics; pass the "
                  "building of the frames (load_classifier(..., building=B)) to use its own calibration",
                  CalibrationWarning, stacklevel=4)
    return cal.pooled_train()
