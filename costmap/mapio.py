"""ROS map_server maps (PGM + YAML) for the costmap: :mod:`schemas.mapserver` plus the grid's :class:`GridGeometry`.

The format itself (map_saver's pixels, map_server's thresholds, ``negate``, ``trinary``/``scale``/``raw``, alpha) is
defined once in :mod:`schemas.mapserver`; this module places the grid in the world. A map with a non-zero origin
yaw is refused here, since a :class:`GridGeometry` is axis-aligned.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from costmap.errors import MapFormatError
from costmap.grid import GridGeometry
from schemas import mapserver
from schemas.mapserver import (
    MAP_MODES,
    OCC_FREE,
    OCC_OCCUPIED,
    OCC_UNKNOWN,
    PGM_FREE,
    PGM_OCCUPIED,
    PGM_UNKNOWN,
    MapServerMeta,
    OccupancyArray,
    occupancy_to_pgm,
)

__all__ = [
    "MAP_MODES",
    "OCC_FREE",
    "OCC_OCCUPIED",
    "OCC_UNKNOWN",
    "PGM_FREE",
    "PGM_OCCUPIED",
    "PGM_UNKNOWN",
    "MapServerMeta",
    "OccupancyArray",
    "OccupancyMap",
    "occupancy_to_pgm",
    "read_map_server",
    "write_map_server",
]


@dataclass(frozen=True)
class OccupancyMap:
    """A map as map_server publishes it: OccupancyGrid values (-1 / 0..100), row 0 at the bottom."""

    data: OccupancyArray
    geometry: GridGeometry
    meta: MapServerMeta

    @property
    def occupied(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.data == OCC_OCCUPIED)

    @property
    def free(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.data == OCC_FREE)

    @property
    def unknown(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.data == OCC_UNKNOWN)


def write_map_server(yaml_path: Path, data: OccupancyArray, geometry: GridGeometry) -> MapServerMeta:
    """Write OccupancyGrid-style data (row 0 at the bottom) as ``<stem>.pgm`` + the YAML at ``yaml_path``.

    Returns:
        The metadata written to the YAML.

    Raises:
        MapFormatError: the array does not match ``geometry`` (or cannot be encoded).
    """
    if tuple(np.shape(data)) != geometry.shape:
        raise MapFormatError(yaml_path, f"array {np.shape(data)} does not match the grid {geometry.shape}",
                             "pass the grid's [height, width] array")
    return mapserver.write_map_server(yaml_path, data, geometry.resolution, (geometry.origin_x, geometry.origin_y, 0.0))


def read_map_server(yaml_path: Path) -> OccupancyMap:
    """Load a map the way map_server does, with its grid geometry.

    Raises:
        MapFormatError: missing/invalid YAML keys, missing or unreadable image, or a non-zero origin yaw.
    """
    loaded = mapserver.read_map_server(yaml_path)
    meta = loaded.meta
    if abs(meta.origin[2]) > 1e-9:
        raise MapFormatError(yaml_path, f"origin yaw {meta.origin[2]} is not supported (nor by most of ROS)",
                             "re-save the map with yaw 0")
    geometry = GridGeometry(resolution=meta.resolution, origin_x=meta.origin[0], origin_y=meta.origin[1],
                            width=int(loaded.data.shape[1]), height=int(loaded.data.shape[0]))
    return OccupancyMap(data=loaded.data, geometry=geometry, meta=meta)
