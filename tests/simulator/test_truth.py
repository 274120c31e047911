"""The simulator's true occupancy map: written through :mod:`schemas.mapserver`, read back as map_server would."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import yaml

from schemas.layout import SimLayout
from schemas.mapserver import OCC_FREE, OCC_OCCUPIED, PGM_FREE, PGM_OCCUPIED, read_map_server
from simulator.truth import occupancy_grid, write_map
from simulator.world import BOX
from tests.simulator.worlds import flat_room, with_block


def test_occupancy_grid_is_occupancy_grid_data() -> None:
    b = with_block(flat_room(4.0, 3.0), 0.5, 0.5, 1.0, 1.0, BOX, 0.4)
    grid = occupancy_grid(b)
    assert grid.dtype == np.int8 and grid.shape == b.kind.shape
    assert set(np.unique(grid).tolist()) == {OCC_FREE, OCC_OCCUPIED}
    assert np.array_equal(grid == OCC_OCCUPIED, b.occupied())


def test_write_map_writes_the_layouts_files_in_map_server_format(tmp_path: Path) -> None:
    room = with_block(flat_room(4.0, 3.0), 0.5, 0.5, 1.0, 1.0, BOX, 0.4)  # a box near the lower-left corner
    b = dataclasses.replace(room, origin=(2.0, -1.5))
    lay = SimLayout(tmp_path)
    meta = write_map(b, lay.map_yaml("flat_room"))
    assert meta.image == lay.map_pgm("flat_room").name
    assert yaml.safe_load(lay.map_yaml("flat_room").read_text()) == {
        "image": "map.pgm", "resolution": 0.05, "origin": [2.0, -1.5, 0.0], "negate": 0,
        "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    img = cv2.imread(str(lay.map_pgm("flat_room")), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint8 and img.shape == b.kind.shape
    assert set(np.unique(img).tolist()) == {PGM_FREE, PGM_OCCUPIED}
    iy, ix = b.cell(2.0 + 0.75, -1.5 + 0.75)  # inside the box
    assert img[img.shape[0] - 1 - iy, ix] == PGM_OCCUPIED  # the image's top row is the largest y
    assert img[iy, ix] == PGM_FREE
    back = read_map_server(lay.map_yaml("flat_room"))
    assert np.array_equal(back.data, occupancy_grid(b)) and back.meta == meta
