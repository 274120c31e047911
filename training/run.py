"""A training run's ``RUN_DIR/config.json``: the resolved config and what it was trained on.

The data section records, per split, the fingerprints of the split and of the label snapshot taken from
``sets/<split>/labeled.parquet`` (and of the GAN pool), the counts per label and the buildings, so a model
card can state exactly what a model saw. A stage refuses to add to a run made on other sets or with another
architecture (``--restart`` starts it over), with one exception: the labels may change after the GAN and Gen^-1
were trained and before any variant is (the ranked-labelling workflow: train the unsupervised networks, rank the
NO GO candidates with them, label, then train the FC layers), since those two learn from the GAN pool alone.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from pipeline import __version__
from pipeline.dataset.directory import open_dataset
from schemas.io import atomic_write_json, sweep_dead_temps
from schemas.layout import DatasetLayout, RunLayout
from schemas.tables import SPLITS
from training.config import TrainConfig
from training.errors import RunError, TrainingDataError


@dataclass(frozen=True)
class RunContext:
    """What a stage needs: the dataset, the run directory and the resolved config."""

    dataset: DatasetLayout
    run: RunLayout
    config: TrainConfig
    info: dict[str, Any]  # the content of config.json


def code_version() -> str:
    """``gonogo-data <version>`` plus the git commit of the source tree when there is one."""
    version = f"gonogo-data {__version__}"
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5, check=False)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=here, capture_output=True,
                               text=True, timeout=5, check=False)
        if out.returncode == 0 and out.stdout.strip():
            version += f" (git {out.stdout.strip()}{'+dirty' if dirty.stdout.strip() else ''})"
    except (OSError, subprocess.SubprocessError):
        pass
    return version


def summarise_sets(layout: DatasetLayout) -> dict[str, Any]:
    """Fingerprints, counts per label and buildings of each split's labeled set and of the GAN pool.

    Raises:
        TrainingDataError: the train split's labeled set or the GAN pool is missing.
    """
    out: dict[str, Any] = {"path": str(layout.root), "splits": {}}
    for split in SPLITS:
        path = layout.labeled(split)
        if not path.exists():
            if split == "train":
                raise TrainingDataError(path, "labeled set not found",
                                        "run `gonogo-data split` and `gonogo-data sets` first")
            continue
        d = pq.read_table(path, columns=["label", "building", "split_fingerprint", "labels_fingerprint"]).to_pydict()
        out["splits"][split] = {
            "n": len(d["label"]), "n_go": sum(v == "go" for v in d["label"]),
            "n_no_go": sum(v == "no_go" for v in d["label"]), "buildings": sorted(set(d["building"])),
            "split_fingerprint": (d["split_fingerprint"] or [""])[0],
            "labels_fingerprint": (d["labels_fingerprint"] or [""])[0],
        }
    if not layout.gan_pool.exists():
        raise TrainingDataError(layout.gan_pool, "GAN pool not found", "run `gonogo-data sets` first")
    pool = pq.read_table(layout.gan_pool, columns=["building", "split_fingerprint"]).to_pydict()
    out["gan_pool"] = {"n": len(pool["building"]), "buildings": sorted(set(pool["building"])),
                       "split_fingerprint": (pool["split_fingerprint"] or [""])[0]}
    return out


def _fingerprints(data: dict[str, Any]) -> dict[str, str]:
    fp = {f"{s}.{k}": v[k] for s, v in data.get("splits", {}).items()
          for k in ("split_fingerprint", "labels_fingerprint")}
    fp["gan_pool"] = data.get("gan_pool", {}).get("split_fingerprint", "")
    return fp


def labels_only_change(old: dict[str, Any], new: dict[str, Any]) -> bool:
    """True when two runs' data differ only in their label snapshots (same splits and GAN pool)."""
    def frozen(d: dict[str, Any]) -> dict[str, str]:
        return {k: v for k, v in _fingerprints(d).items() if not k.endswith(".labels_fingerprint")}

    return frozen(old) == frozen(new) and set(old.get("splits", {})) == set(new.get("splits", {}))


def variants_trained(run: RunLayout) -> list[str]:
    """The variant folders of a run that hold a checkpoint (anything but the GAN and Gen^-1 stages)."""
    return sorted(p.parent.name for p in run.root.glob("*/checkpoint.pt") if p.parent.name not in ("gan", "invgen"))


def read_run_info(run: RunLayout) -> dict[str, Any]:
    """The content of ``config.json``.

    Raises:
        RunError: missing or unreadable.
    """
    try:
        info: dict[str, Any] = json.loads(run.config_json.read_text())
    except FileNotFoundError as err:
        raise RunError(run.root, "not a training run (no config.json)", "run `gonogo-train gan` or `all` first") \
            from err
    except json.JSONDecodeError as err:
        raise RunError(run.config_json, f"unreadable ({err})", "delete the run directory and train again") from err
    return info


def open_run(dataset: Path, out: Path, config: TrainConfig, *, restart: bool = False,
             hub_dataset_id: str | None = None) -> RunContext:
    """Create or reopen a run; checks that an existing run used the same sets and architecture.

    ``hub_dataset_id`` (the dataset's Hugging Face id, for the model cards) is kept in ``config.json``; without it,
    a reopened run keeps the id it had.

    Raises:
        RunError: the run holds a model made on other sets or with another architecture (without ``restart``).
        TrainingDataError: the sets are missing.
    """
    layout = open_dataset(Path(dataset))
    run = RunLayout(Path(out))
    data = summarise_sets(layout)
    now = datetime.now(UTC).isoformat(timespec="seconds")
    info: dict[str, Any] = {"config": config.to_dict(), "data": data, "code_version": code_version(),
                            "created_at": now, "updated_at": now}
    if run.config_json.exists() and not restart:
        old = read_run_info(run)
        old_data = old.get("data", {})
        if _fingerprints(old_data) != _fingerprints(data):
            if not (labels_only_change(old_data, data) and not variants_trained(run)):
                raise RunError(run.root, "holds a run trained on other sets (fingerprints differ)",
                               "use another --out, or --restart to train again from scratch")
            info["labels_changed"] = ("the labels changed after the GAN and Gen^-1 were trained (they learn from "
                                      "the GAN pool alone, which leaves out the positives the labeled set takes)")
        if old.get("config", {}).get("model") != config.to_dict()["model"]:
            raise RunError(run.root, "holds a run with another architecture (model config differs)",
                           "use another --out, or --restart to train again from scratch")
        info["created_at"] = old.get("created_at", now)
        if old.get("hub_dataset_id"):
            info["hub_dataset_id"] = old["hub_dataset_id"]
    if hub_dataset_id:
        info["hub_dataset_id"] = hub_dataset_id
    run.root.mkdir(parents=True, exist_ok=True)
    sweep_dead_temps(run.root)  # what a killed earlier run left between a temporary write and its rename
    atomic_write_json(run.config_json, info)
    return RunContext(dataset=layout, run=run, config=config, info=info)


def reopen_run(out: Path, dataset: Path | None = None) -> RunContext:
    """Reopen an existing run with its stored config (for `evaluate`).

    Raises:
        RunError: not a run.
    """
    run = RunLayout(Path(out))
    info = read_run_info(run)
    config = TrainConfig.from_dict(info["config"])
    ds = Path(dataset) if dataset is not None else Path(info["data"]["path"])
    return open_run(ds, run.root, config)
