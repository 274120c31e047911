"""ROS map_server maps (PGM + YAML), defined once: written as map_saver writes them, read as map_server reads them.

Every map the project writes in this format goes through here: the simulator's true occupancy (``map.yaml``) and
the costmap's static map (``costmap.yaml``). The image is named by the YAML's stem (:func:`pgm_path_for`), which is
what :class:`schemas.layout.SimLayout` and :class:`schemas.layout.MapLayout` name it too.

Writer (``map_saver.cpp``): binary PGM ``P5``, occupied -> 0, free -> 254, unknown -> 205, image rows from the top
of the map (so the YAML ``origin`` is the lower-left corner of the last image row), and a YAML with ``image``
(relative to the YAML), ``resolution``, ``origin: [x, y, yaw]``, ``negate: 0``, ``occupied_thresh: 0.65``,
``free_thresh: 0.196`` and ``mode: trinary``.

Reader (``map_server/src/image_loader.cpp``): average the colour channels (the alpha channel too in trinary mode),
``occ = (255 - avg) / 255`` (``avg / 255`` with ``negate``); ``occ > occupied_thresh`` -> 100,
``occ < free_thresh`` -> 0, otherwise -1 (trinary; transparent pixels also -1), or ``int(99 * ratio)`` between the
thresholds in ``scale`` mode; ``raw`` passes the (negated) average through. Image rows are flipped so that row 0 of
the returned grid is the bottom of the map, like ``nav_msgs/OccupancyGrid``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import yaml

from schemas.errors import GoNoGoError
from schemas.io import atomic_write_bytes, atomic_write_text

MAP_MODES = ("trinary", "scale", "raw")
PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
OCC_OCCUPIED, OCC_FREE, OCC_UNKNOWN = 100, 0, -1
# map_saver's thresholds on OccupancyGrid values: 0..25 is written free, 65..100 occupied, the rest unknown
SAVER_FREE_MAX, SAVER_OCCUPIED_MIN = 25, 65

OccupancyArray = npt.NDArray[np.int8]


class MapFormatError(GoNoGoError):
    """A map file (map_server PGM + YAML, or a file stored with one) is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class MapServerMeta:
    """The keys of a map_server YAML file."""

    image: str
    resolution: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"

    def to_yaml(self) -> str:
        """The YAML text map_server reads (keys in map_saver's order, ``origin`` as a flow list)."""
        data = {"image": self.image, "resolution": self.resolution, "origin": list(self.origin),
                "negate": int(self.negate), "occupied_thresh": self.occupied_thresh,
                "free_thresh": self.free_thresh, "mode": self.mode}
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


@dataclass(frozen=True)
class MapServerMap:
    """A map as map_server loads it: OccupancyGrid values (-1 / 0..100) with row 0 at the bottom, and its YAML."""

    data: OccupancyArray
    meta: MapServerMeta


def pgm_path_for(yaml_path: Path) -> Path:
    """The image :func:`write_map_server` writes next to ``yaml_path``: the YAML's stem with ``.pgm``."""
    return yaml_path.with_suffix(".pgm")


def occupancy_to_pgm(data: OccupancyArray) -> npt.NDArray[np.uint8]:
    """map_saver's pixel values for OccupancyGrid data (rows flipped: image row 0 is the top of the map)."""
    img = np.full(data.shape, PGM_UNKNOWN, np.uint8)
    img[(data >= 0) & (data <= SAVER_FREE_MAX)] = PGM_FREE
    img[data >= SAVER_OCCUPIED_MIN] = PGM_OCCUPIED
    return np.ascontiguousarray(img[::-1])


def write_map_server(yaml_path: Path, data: OccupancyArray, resolution: float,
                     origin: tuple[float, float, float]) -> MapServerMeta:
    """Write OccupancyGrid-style data (row 0 at the bottom) as :func:`pgm_path_for` + the YAML, both atomically.

    Args:
        yaml_path: the YAML to write; the image goes next to it, named by its stem.
        data: ``[height, width]`` OccupancyGrid values (-1 unknown, 0..100), row 0 at ``y = origin[1]``.
        resolution: metres per cell.
        origin: ``(x, y, yaw)`` of the lower-left corner of cell ``[0, 0]``.

    Returns:
        The metadata written to the YAML.

    Raises:
        MapFormatError: the array is not a non-empty 2-D grid, the resolution is not positive or encoding failed.
    """
    grid = np.asarray(data)
    if grid.ndim != 2 or grid.size == 0 or not np.issubdtype(grid.dtype, np.integer):
        raise MapFormatError(yaml_path, f"cannot write a {grid.dtype} array of shape {grid.shape} as a map",
                             "pass a non-empty 2-D integer OccupancyGrid array")
    if not (resolution > 0 and math.isfinite(resolution)):
        raise MapFormatError(yaml_path, f"resolution {resolution} is not positive", "pass metres per cell")
    ok, buf = cv2.imencode(".pgm", occupancy_to_pgm(grid))
    if not ok:
        raise MapFormatError(yaml_path, "PGM encoding failed", "check the map array")
    pgm_path = pgm_path_for(yaml_path)
    atomic_write_bytes(pgm_path, bytes(buf.tobytes()))
    meta = MapServerMeta(image=pgm_path.name, resolution=float(resolution),
                         origin=(float(origin[0]), float(origin[1]), float(origin[2])))
    atomic_write_text(yaml_path, meta.to_yaml())
    return meta


def read_map_meta(yaml_path: Path) -> MapServerMeta:
    """Read and check a map_server YAML (the keys map_server requires, a known ``mode``, a positive resolution).

    Raises:
        MapFormatError: the YAML is missing, unreadable, lacks a key or holds a bad value.
    """
    try:
        raw: Any = yaml.safe_load(yaml_path.read_text())
    except FileNotFoundError as err:
        raise MapFormatError(yaml_path, "map YAML not found", "check the path (map_server format: map.yaml)") from err
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise MapFormatError(yaml_path, f"unreadable YAML ({err})", "fix or re-create the map") from err
    if not isinstance(raw, dict):
        raise MapFormatError(yaml_path, "not a YAML mapping", "write the map_server keys image/resolution/origin")
    missing = [k for k in ("image", "resolution", "origin", "occupied_thresh", "free_thresh") if k not in raw]
    if missing:
        raise MapFormatError(yaml_path, f"missing keys {missing}", "add them (see wiki.ros.org/map_server)")
    try:
        origin = tuple(float(v) for v in raw["origin"])
        meta = MapServerMeta(image=str(raw["image"]), resolution=float(raw["resolution"]),
                             origin=(origin[0], origin[1], origin[2]), negate=bool(int(raw.get("negate", 0))),
                             occupied_thresh=float(raw["occupied_thresh"]), free_thresh=float(raw["free_thresh"]),
                             mode=str(raw.get("mode", "trinary")))
    except (TypeError, ValueError, IndexError) as err:
        raise MapFormatError(yaml_path, f"bad value ({err})", "origin is [x, y, yaw], numbers elsewhere") from err
    if meta.mode not in MAP_MODES:
        raise MapFormatError(yaml_path, f"unknown mode {meta.mode!r}", f"use one of {', '.join(MAP_MODES)}")
    if not (meta.resolution > 0 and math.isfinite(meta.resolution)):
        raise MapFormatError(yaml_path, f"resolution {meta.resolution} is not positive", "fix the YAML")
    return meta


def image_path(yaml_path: Path, meta: MapServerMeta) -> Path:
    """The image a YAML names: absolute, or relative to the YAML's folder (as map_server resolves it)."""
    path = Path(meta.image)
    return path if path.is_absolute() else yaml_path.parent / path


def read_map_server(yaml_path: Path) -> MapServerMap:
    """Load a map the way map_server does (see the module docstring for the pixel rules).

    Returns:
        The OccupancyGrid values, row 0 at the bottom of the map (``y = origin[1]``), and the YAML's keys.

    Raises:
        MapFormatError: missing/invalid YAML keys, or a missing or unreadable image.
    """
    meta = read_map_meta(yaml_path)
    img_path = image_path(yaml_path, meta)
    img = cv2.imread(str(img_path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MapFormatError(img_path, "map image missing or unreadable", f"check `image:` in {yaml_path.name}")
    pix = img.astype(np.float64)
    if pix.ndim == 2:
        avg, alpha = pix, np.full(pix.shape, 255.0)
    else:
        channels = pix.shape[2]
        has_alpha = channels in (2, 4)
        avg_channels = channels if (meta.mode == "trinary" or not has_alpha) else channels - 1
        avg = pix[..., :avg_channels].mean(axis=2)
        alpha = pix[..., -1] if has_alpha else np.full(avg.shape, 255.0)
    if meta.negate:
        avg = 255.0 - avg
    if meta.mode == "raw":
        data = avg.astype(np.int64).astype(np.int8)
    else:
        occ = (255.0 - avg) / 255.0
        data = np.full(avg.shape, OCC_UNKNOWN, np.int8)
        if meta.mode == "scale":
            middle = alpha >= 1.0
            ratio = (occ - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh)
            data[middle] = (99.0 * ratio[middle]).astype(np.int64).astype(np.int8)
        data[occ > meta.occupied_thresh] = OCC_OCCUPIED
        data[occ < meta.free_thresh] = OCC_FREE
    return MapServerMap(data=np.ascontiguousarray(data[::-1]), meta=meta)
