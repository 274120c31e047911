"""The dataset manifest ``dataset.json``: format version, tool version, creation time."""

from __future__ import annotations

import contextlib
import fcntl
import json
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

from pipeline import __version__
from pipeline.errors import DatasetError
from schemas.io import atomic_write_json, sweep_dead_temps
from schemas.layout import DatasetLayout

FORMAT_VERSION = 1


@dataclass(frozen=True)
class DatasetInfo:
    """Typed ``dataset.json``."""

    format_version: int
    tool_version: str
    created_at: str

    def __post_init__(self) -> None:
        if self.format_version < 1:
            raise ValueError("format_version must be >= 1")

    @classmethod
    def new(cls) -> DatasetInfo:
        return cls(FORMAT_VERSION, __version__, datetime.now(UTC).isoformat(timespec="seconds"))

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> DatasetInfo:
        return cls(int(str(data["format_version"])), str(data["tool_version"]), str(data["created_at"]))


@contextlib.contextmanager
def dataset_lock(layout: DatasetLayout) -> Iterator[None]:
    """Hold the dataset's write lock (``fcntl.flock`` on ``layout.lock``) for a read-modify-write."""
    layout.root.mkdir(parents=True, exist_ok=True)
    with open(layout.lock, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def open_dataset(root: Path, *, create: bool = False, write: bool = False,
                 warn: Callable[[str], None] | None = None) -> DatasetLayout:
    """Return the layout of an existing dataset (or create one), checking its format version.

    Opened for writing (``create`` or ``write``), the dataset's lock is taken once to create ``dataset.json``
    when missing and to remove the temporary files that dead writers left (a process killed between writing a
    temporary file and renaming it); those of live writers and of other hosts are kept, and ``warn`` hears
    of the latter.

    Raises:
        DatasetError: not a dataset, or a newer format.
    """
    layout = DatasetLayout(Path(root))
    path = layout.dataset_json
    if not path.exists() and not create:
        raise DatasetError(root, "not a GoNoGo dataset (no dataset.json)", "run `gonogo-data ingest` first")
    if create or write:
        with dataset_lock(layout):
            if not path.exists():
                atomic_write_json(path, asdict(DatasetInfo.new()))
            swept = sweep_dead_temps(layout.root)
        if swept.kept_foreign and warn is not None:
            warn(f"{layout.root}: {swept.kept_foreign} temporary files belong to writers on other hosts and were "
                 "kept; remove them by hand once no other host writes to this dataset")
    try:
        info = DatasetInfo.from_dict(json.loads(path.read_text()))
    except (ValueError, KeyError, json.JSONDecodeError) as err:
        raise DatasetError(path, f"unreadable dataset.json ({err})", "restore it or re-create the dataset") from err
    if info.format_version > FORMAT_VERSION:
        raise DatasetError(
            path, f"format version {info.format_version} is newer than this tool's {FORMAT_VERSION}",
            "upgrade gonogo-data",
        )
    return layout
