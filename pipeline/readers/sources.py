"""Finding the logs in the paths a user gives, and opening the right reader for each.

Detection, from the path alone:

- ``NAME.bag``: ROS1 bag (``rosbag1``); ``NAME.bag.active`` is refused (an unfinished recording: reindex it);
- a folder with ``metadata.yaml``: ROS2 bag (``rosbag2``, sqlite3 or MCAP storage); a bare ``NAME.db3`` too;
- ``NAME.mcap``: standalone MCAP (``mcap``, ROS1 or ROS2 profile);
- ``NAME.mp4|.avi|.mkv|.mov|.m4v|.webm|.mpg|.mpeg``: video (``video``). Its motion is ``--odometry PATH`` when the
  call holds exactly one video, else the first sidecar found next to it: ``NAME.odometry.csv``,
  ``NAME.odometry.bag``, ``NAME.odometry.mcap``, or a ROS2 bag folder ``NAME.odometry/``;
- any other folder is searched recursively, in sorted order (hidden entries skipped): it yields the logs above
  and silently skips everything else (truth files, maps, images, CSVs, sidecars). A folder with no log in it,
  a missing path, or an explicitly named file of an unknown kind is reported as an error.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import SourceError
from pipeline.readers.base import LogReader
from pipeline.readers.mcapfile import McapReader
from pipeline.readers.rosbag import RosbagReader
from pipeline.readers.video import VideoReader

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg")
KINDS = ("rosbag1", "rosbag2", "mcap", "video")
SIDECAR_SUFFIXES = (".odometry.csv", ".odometry.bag", ".odometry.mcap", ".odometry")
MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class SourceSpec:
    """One source to ingest: its path, kind (``rosbag1``, ``rosbag2``, ``mcap``, ``video``) and video options."""

    path: Path
    kind: str
    odometry: Path | None = None
    odometry_columns: Mapping[str, str] | None = None
    time_offset_s: float | None = None


def _kind_of_file(path: Path) -> str | None:
    name = path.name.lower()
    if name.endswith(".bag"):
        return "rosbag1"
    if name.endswith(".db3"):
        return "rosbag2"
    if name.endswith(".mcap"):
        return "mcap"
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return "video"
    return None


def _is_bag_dir(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _unfinished(path: Path) -> SourceError:
    return SourceError(
        path, "an unfinished ROS1 recording (.bag.active)", "run `rosbag reindex` on it and rename it to .bag"
    )


def find_sidecar(video: Path) -> Path | None:
    """The odometry sidecar next to a video, if any (see the module notes for the order)."""
    for suffix in SIDECAR_SUFFIXES:
        cand = video.with_name(video.stem + suffix)
        if (suffix == ".odometry" and _is_bag_dir(cand)) or (suffix != ".odometry" and cand.is_file()):
            return cand
    return None


def _is_sidecar(path: Path) -> bool:
    """Whether ``path`` is ``NAME.odometry.*`` next to a video ``NAME.<video suffix>``."""
    name = path.name
    for suffix in SIDECAR_SUFFIXES:
        if name.endswith(suffix):
            stem = name[: -len(suffix)]
            return any(
                (path.parent / f"{stem}{v}").exists() or (path.parent / f"{stem}{v.upper()}").exists()
                for v in VIDEO_SUFFIXES
            )
    return False


def _search(folder: Path, found: list[tuple[Path, str]], errors: list[SourceError]) -> None:
    try:
        entries = sorted(folder.iterdir(), key=lambda p: p.name)
    except OSError as err:
        errors.append(SourceError(folder, f"cannot be listed ({err.strerror})", "check its permissions"))
        return
    for entry in entries:
        if entry.name.startswith("."):
            continue
        if entry.is_dir():
            if _is_bag_dir(entry):
                if not _is_sidecar(entry):
                    found.append((entry, "rosbag2"))
            else:
                _search(entry, found, errors)
            continue
        if entry.name.lower().endswith(".bag.active"):
            errors.append(_unfinished(entry))
            continue
        kind = _kind_of_file(entry)
        if kind is not None and not _is_sidecar(entry):
            found.append((entry, kind))


def discover_sources(
    paths: Sequence[Path],
    *,
    odometry: Path | None = None,
    odometry_columns: Mapping[str, str] | None = None,
    time_offset_s: float | None = None,
) -> tuple[list[SourceSpec], list[SourceError]]:
    """Find the logs in ``paths`` (files or folders), in a deterministic order.

    Args:
        paths: What the user named.
        odometry: Motion for a single video (a CSV or a log holding odometry).
        odometry_columns: CSV column mapping for videos' odometry CSVs.
        time_offset_s: Seconds from the odometry's first message to each video's first frame.

    Returns:
        The sources, in the order given (folders expanded in sorted order, duplicates dropped), and one error
        per path that is missing, unknown, unfinished, or a folder with no log.
    """
    errors: list[SourceError] = []
    unique = _unique(_find(paths, errors), odometry)
    return _specs(unique, errors, odometry, odometry_columns, time_offset_s), errors


def _find(paths: Sequence[Path], errors: list[SourceError]) -> list[tuple[Path, str]]:
    """Step 1 of :func:`discover_sources`: each path's logs and kind (folders searched), an error per bad path."""
    found: list[tuple[Path, str]] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            errors.append(SourceError(path, "does not exist", "check the path"))
        elif path.is_dir():
            if _is_bag_dir(path):
                found.append((path, "rosbag2"))
                continue
            before = len(found)
            _search(path, found, errors)
            if len(found) == before:
                errors.append(
                    SourceError(
                        path,
                        "no logs found in this folder (.bag, .mcap, .db3, ROS2 bag folders, videos)",
                        "pass the folder that holds the logs",
                    )
                )
        elif path.name.lower().endswith(".bag.active"):
            errors.append(_unfinished(path))
        else:
            kind = _kind_of_file(path)
            if kind is None:
                hint = "pass a .bag, .mcap, .db3, a ROS2 bag folder or a video"
                if path.suffix.lower() == ".csv":
                    hint = "an odometry CSV goes with a video: pass the video and --odometry " + path.name
                errors.append(SourceError(path, f"not a log this tool reads (suffix {path.suffix or 'none'!r})", hint))
            else:
                found.append((path, kind))
    return found


def _unique(found: list[tuple[Path, str]], odometry: Path | None) -> list[tuple[Path, str]]:
    """Step 2 of :func:`discover_sources`: each log once, in the order found, less the ``--odometry`` log."""
    skip = {odometry.resolve()} if odometry is not None else set()
    seen: set[Path] = set()
    unique: list[tuple[Path, str]] = []
    for path, kind in found:
        key = path.resolve()
        if key in seen or key in skip:
            continue
        seen.add(key)
        unique.append((path, kind))
    return unique


def _specs(unique: list[tuple[Path, str]], errors: list[SourceError], odometry: Path | None,
           odometry_columns: Mapping[str, str] | None, time_offset_s: float | None) -> list[SourceSpec]:
    """Step 3 of :func:`discover_sources`: the source specs, each video with its odometry (an error for one
    without, and for ``--odometry`` with other than one video)."""
    videos = [p for p, k in unique if k == "video"]
    if odometry is not None and len(videos) != 1:
        errors.append(
            SourceError(
                odometry,
                f"--odometry is for a single video, the call has {len(videos)}",
                "pass one video, or put NAME.odometry.csv next to each video",
            )
        )
    specs: list[SourceSpec] = []
    for path, kind in unique:
        if kind != "video":
            specs.append(SourceSpec(path=path, kind=kind))
            continue
        odo = odometry if (odometry is not None and len(videos) == 1) else find_sidecar(path)
        if odo is None:
            if odometry is None:
                errors.append(
                    SourceError(
                        path,
                        "a video without odometry",
                        f"put {path.stem}.odometry.csv (or .bag) next to it, or pass --odometry",
                    )
                )
            continue
        specs.append(
            SourceSpec(
                path=path, kind="video", odometry=odo, odometry_columns=odometry_columns, time_offset_s=time_offset_s
            )
        )
    return specs


def spec_for(path: Path) -> SourceSpec:
    """A :class:`SourceSpec` for one log path (no video options).

    Raises:
        SourceError: The path is not a log this tool reads.
    """
    path = Path(path)
    if _is_bag_dir(path):
        return SourceSpec(path, "rosbag2")
    kind = _kind_of_file(path)
    if kind is None or kind == "video":
        raise SourceError(path, "not a bag or MCAP file", "pass a .bag, .mcap, .db3 or ROS2 bag folder")
    return SourceSpec(path, kind)


def _mcap_tail_ok(path: Path) -> bool:
    try:
        size = path.stat().st_size
        with path.open("rb") as fh:
            if size < 2 * len(MCAP_MAGIC):
                return False
            fh.seek(size - len(MCAP_MAGIC))
            return fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def open_source(spec: SourceSpec) -> LogReader:
    """The reader for ``spec`` (not yet entered: use it as ``with open_source(spec) as reader:``).

    A ROS2 bag folder whose ``.mcap`` storage lacks its footer (truncated) is read by the salvaging MCAP reader.

    Raises:
        SourceError: Unknown kind, or a ROS2 folder without metadata.yaml.
    """
    if spec.kind in ("rosbag1", "rosbag2"):
        reader = RosbagReader(spec.path)
        if reader.format == "rosbag2-mcap" and spec.path.is_dir():
            storage = sorted(spec.path.glob("*.mcap"))
            if len(storage) == 1 and not _mcap_tail_ok(storage[0]):
                return McapReader(storage[0], display=spec.path, fmt="rosbag2-mcap")
        return reader
    if spec.kind == "mcap":
        return McapReader(spec.path)
    if spec.kind == "video":
        return VideoReader(
            spec.path,
            spec.odometry,
            odometry_columns=spec.odometry_columns,
            time_offset_s=spec.time_offset_s,
            open_log=lambda p: open_source(spec_for(p)),
        )
    raise SourceError(spec.path, f"unknown source kind {spec.kind!r}", f"use one of {', '.join(KINDS)}")
