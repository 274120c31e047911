"""Every on-disk path of GoNoGo Data, defined once.

No other module builds a path inside a dataset, a simulator output, a training run or a map
folder: they ask one of these layouts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from schemas.errors import GoNoGoError


def _safe_name(value: str) -> str:
    return value.replace("/", "_").replace("\\", "_").replace(":", "_")


@dataclass(frozen=True)
class DatasetLayout:
    """The dataset directory ``DIR`` (contracts.md)."""

    root: Path

    @property
    def dataset_json(self) -> Path:
        return self.root / "dataset.json"

    @property
    def recordings(self) -> Path:
        return self.root / "recordings.parquet"

    @property
    def frames_dir(self) -> Path:
        return self.root / "frames"

    def frames_part(self, recording_id: str) -> Path:
        return self.frames_dir / f"{recording_id}.parquet"

    @property
    def images_root(self) -> Path:
        return self.root / "images"

    def images_dir(self, recording_id: str) -> Path:
        return self.images_root / recording_id

    def image_relpath(self, recording_id: str, stamp_ns: int, lens: str, crop_key: str = "") -> str:
        """Relative (POSIX) path of a frame's PNG, as stored in ``frames.image_path``.

        ``crop_key`` names the crop geometry and size, so a re-ingest with other crop parameters writes new
        files and never replaces the pixels under a manifest that still describes the old ones.
        """
        suffix = f"_{crop_key}" if crop_key else ""
        return str(PurePosixPath("images", recording_id, f"{stamp_ns}_{lens}{suffix}.png"))

    def resolve(self, relpath: str) -> Path:
        """Absolute path of a dataset-relative path; refuses anything that escapes the dataset."""
        rel = PurePosixPath(relpath)
        root = self.root.resolve()
        target = (root / Path(*rel.parts)).resolve() if rel.parts else root
        if rel.is_absolute() or ".." in rel.parts or not target.is_relative_to(root):
            raise GoNoGoError(relpath, "path escapes the dataset directory", "fix or re-create the manifest")
        return target

    @property
    def labels_db(self) -> Path:
        return self.root / "labels.sqlite"

    @property
    def split_json(self) -> Path:
        return self.root / "split.json"

    def sets_dir(self, split: str) -> Path:
        return self.root / "sets" / split

    def positives(self, split: str) -> Path:
        return self.sets_dir(split) / "positives.parquet"

    def candidates(self, split: str) -> Path:
        return self.sets_dir(split) / "candidates.parquet"

    def labeled(self, split: str) -> Path:
        return self.sets_dir(split) / "labeled.parquet"

    @property
    def gan_pool(self) -> Path:
        return self.sets_dir("train") / "gan_pool.parquet"

    @property
    def sets_json(self) -> Path:
        return self.root / "sets" / "sets.json"

    @property
    def figures_dir(self) -> Path:
        return self.root / "figures"

    @property
    def lock(self) -> Path:
        return self.root / ".ingest.lock"

    def ingest_preview(self, recording_id: str) -> Path:
        """Contact sheet + speed trace of one ingested recording (written by `gonogo-data ingest`)."""
        return self.figures_dir / "ingest" / f"{recording_id}.png"


@dataclass(frozen=True)
class ExportLayout:
    """An export ``OUT`` written by `gonogo-data export` (data/README.md, "Exports").

    ``name`` is an exported image's file-system-safe name (see ``pipeline.labels.keys.export_name``).
    """

    root: Path

    @property
    def marker(self) -> Path:
        """What was exported, with which options and counts: marks a folder a later export may replace."""
        return self.root / "gonogo_export.json"

    # -- hf: a Hugging Face `datasets` folder
    @property
    def hf_card(self) -> Path:
        return self.root / "README.md"

    @staticmethod
    def hf_shard_relpath(split: str, index: int, count: int) -> str:
        return f"data/{split}-{index:05d}-of-{count:05d}.parquet"

    @staticmethod
    def hf_shard_glob(split: str) -> str:
        return f"data/{split}-*.parquet"

    def hf_shard(self, split: str, index: int, count: int) -> Path:
        return self.root / self.hf_shard_relpath(split, index, count)

    # -- imagefolder: split/class/*.png
    def imagefolder_split(self, split: str) -> Path:
        return self.root / split

    @staticmethod
    def imagefolder_relpath(label: str, name: str) -> str:
        """An image's path relative to its split folder (``metadata.csv``'s ``file_name``)."""
        return f"{label}/{name}.png"

    def imagefolder_metadata(self, split: str) -> Path:
        return self.imagefolder_split(split) / "metadata.csv"

    # -- labelstudio: tasks + labelling config + images
    @property
    def ls_tasks(self) -> Path:
        return self.root / "tasks.json"

    @property
    def ls_config(self) -> Path:
        return self.root / "label_config.xml"

    @staticmethod
    def ls_image_relpath(name: str) -> str:
        return f"images/{name}.png"

    # -- cvat: entries of the CVAT for images 1.1 zip
    CVAT_ANNOTATIONS = "annotations.xml"

    @staticmethod
    def cvat_image_entry(name: str) -> str:
        return f"images/{name}.png"


@dataclass(frozen=True)
class SimLayout:
    """Simulator output ``OUT`` (contracts.md)."""

    root: Path

    def building_dir(self, building: str) -> Path:
        return self.root / building

    def recording(self, building: str, name: str, ext: str) -> Path:
        """A recording file (``ext`` like ``.bag``) or ROS2 bag folder (``ext`` empty)."""
        return self.building_dir(building) / f"{name}{ext}"

    def truth(self, building: str, name: str) -> Path:
        return self.building_dir(building) / f"{name}.truth.parquet"

    def odometry_csv(self, building: str, name: str) -> Path:
        return self.building_dir(building) / f"{name}.odometry.csv"

    def map_pgm(self, building: str) -> Path:
        return self.building_dir(building) / "map.pgm"

    def map_yaml(self, building: str) -> Path:
        return self.building_dir(building) / "map.yaml"

    def odom_to_map(self, building: str) -> Path:
        return self.building_dir(building) / "odom_to_map.yaml"

    @property
    def truth_labels_csv(self) -> Path:
        return self.root / "truth_labels.csv"

    @property
    def contact_sheet(self) -> Path:
        return self.root / "contact_sheet.png"

    @property
    def world_json(self) -> Path:
        return self.root / "world.json"


@dataclass(frozen=True)
class RunLayout:
    """A training run ``RUN_DIR`` (contracts.md)."""

    root: Path

    @property
    def config_json(self) -> Path:
        return self.root / "config.json"

    @property
    def gan_checkpoint(self) -> Path:
        return self.root / "gan" / "checkpoint.pt"

    @property
    def invgen_checkpoint(self) -> Path:
        return self.root / "invgen" / "checkpoint.pt"

    def variant_dir(self, variant: str) -> Path:
        return self.root / _safe_name(variant)

    def checkpoint(self, variant: str) -> Path:
        return self.variant_dir(variant) / "checkpoint.pt"

    def metrics(self, variant: str) -> Path:
        return self.variant_dir(variant) / "metrics.json"

    def predictions(self, variant: str) -> Path:
        """The variant's per-frame scores (schemas.tables.EVAL_PREDICTIONS)."""
        return self.variant_dir(variant) / "predictions.parquet"

    def model_card(self, variant: str) -> Path:
        return self.variant_dir(variant) / "README.md"

    @property
    def table4_md(self) -> Path:
        return self.root / "table4.md"

    @property
    def table4_parquet(self) -> Path:
        return self.root / "table4.parquet"

    @property
    def figures_dir(self) -> Path:
        return self.root / "figures"

    def figure(self, name: str) -> Path:
        return self.figures_dir / f"{name}.png"

    def seed_dir(self, seed: int) -> Path:
        """``RUN_DIR/seed-K``: one seed's complete run of a `gonogo-train sweep`."""
        return self.root / f"seed-{seed}"

    def seed_run(self, seed: int) -> RunLayout:
        """The run layout of one seed of a sweep."""
        return RunLayout(self.seed_dir(seed))

    @property
    def sweep_json(self) -> Path:
        """``RUN_DIR/sweep.json``: a sweep's settings and which seeds finished (with what config)."""
        return self.root / "sweep.json"

    @property
    def sweep_lock(self) -> Path:
        """``RUN_DIR/.sweep.lock``: held while a fold sweep's process updates ``sweep.json`` (``--jobs N`` runs
        several at once)."""
        return self.root / ".sweep.lock"


@dataclass(frozen=True)
class MapLayout:
    """A costmap folder ``MAP_DIR``."""

    root: Path

    @property
    def costmap_yaml(self) -> Path:
        return self.root / "costmap.yaml"

    @property
    def costmap_pgm(self) -> Path:
        return self.root / "costmap.pgm"

    @property
    def costmap_npy(self) -> Path:
        return self.root / "costmap.npy"

    @property
    def log_odds_npy(self) -> Path:
        return self.root / "log_odds.npy"

    @property
    def costmap_png(self) -> Path:
        return self.root / "costmap.png"

    @property
    def meta_json(self) -> Path:
        return self.root / "costmap.json"

    @property
    def detections_parquet(self) -> Path:
        return self.root / "predictions.parquet"

    @property
    def path_csv(self) -> Path:
        return self.root / "path.csv"

    @property
    def plan_png(self) -> Path:
        return self.root / "plan.png"

    @property
    def replay_gif(self) -> Path:
        return self.root / "replay.gif"

    @property
    def evaluation_json(self) -> Path:
        return self.root / "evaluation.json"


def export_manifest_path(model_file: Path) -> Path:
    """The JSON manifest beside an exported model file (``fc-RDF.onnx`` -> ``fc-RDF.onnx.json``)."""
    return model_file.with_name(model_file.name + ".json")


@dataclass(frozen=True)
class LiveLayout(MapLayout):
    """The output folder of `gonogo-map live`: a costmap folder (``MapLayout``) plus the live run's own files."""

    @property
    def live_parquet(self) -> Path:
        """Per classified frame: pose, speed, p_go and the latency of each step (table ``live_frames``)."""
        return self.root / "live.parquet"

    @property
    def live_mcap(self) -> Path:
        """Probability of GO over time, the costmap (foxglove.Grid), the crops and the poses, for Foxglove."""
        return self.root / "live.mcap"

    @property
    def live_json(self) -> Path:
        """What the live run read, dropped, calibrated and measured (written last)."""
        return self.root / "live.json"
