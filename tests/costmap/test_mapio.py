"""The costmap's layer over :mod:`schemas.mapserver`: grid geometry, yaw refusal, the simulator's maps."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import costmap
from costmap.errors import MapFormatError
from costmap.grid import GridGeometry
from costmap.mapio import OCC_OCCUPIED, MapServerMeta, occupancy_to_pgm, read_map_server, write_map_server
from schemas import mapserver
from schemas.layout import SimLayout
from simulator.simulate import generate_building
from simulator.truth import write_map

YAML = "image: m.pgm\nresolution: 0.05\norigin: [-1.0, -2.0, {yaw}]\nnegate: 0\noccupied_thresh: 0.65\n" \
       "free_thresh: 0.196\n"


def _write(tmp_path: Path, img: np.ndarray, yaw: float = 0.0) -> Path:
    assert cv2.imwrite(str(tmp_path / "m.pgm"), img)
    path = tmp_path / "m.yaml"
    path.write_text(YAML.format(yaw=yaw))
    return path


def test_mapio_reexports_the_schemas_format() -> None:
    assert costmap.MapFormatError is MapFormatError is mapserver.MapFormatError
    assert MapServerMeta is mapserver.MapServerMeta and occupancy_to_pgm is mapserver.occupancy_to_pgm
    assert OCC_OCCUPIED == mapserver.OCC_OCCUPIED == 100


def test_read_map_server_places_the_grid_in_the_world(tmp_path: Path) -> None:
    img = np.full((4, 5), 254, np.uint8)
    img[0, 0] = 0
    img[3, 4] = 205
    m = read_map_server(_write(tmp_path, img))
    assert m.data[3, 0] == 100 and m.data[0, 4] == -1 and m.data[1, 1] == 0
    assert m.occupied.sum() == 1 and m.unknown.sum() == 1 and m.free.sum() == 18
    x, y = m.geometry.cell_to_world(0, 0)
    assert (float(x), float(y)) == pytest.approx((-0.975, -1.975))
    assert m.geometry == GridGeometry(resolution=0.05, origin_x=-1.0, origin_y=-2.0, width=5, height=4)


def test_read_map_server_refuses_an_origin_yaw(tmp_path: Path) -> None:
    path = _write(tmp_path, np.full((2, 2), 254, np.uint8), yaw=0.3)
    with pytest.raises(MapFormatError, match=r"origin yaw 0\.3 is not supported") as err:
        read_map_server(path)
    assert err.value.thing == str(path)
    assert mapserver.read_map_server(path).meta.origin[2] == 0.3  # the format itself keeps it


def test_write_map_server_round_trips_with_the_geometry(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    data = rng.choice(np.array([-1, 0, 100], np.int8), size=(7, 9))
    geometry = GridGeometry(resolution=0.1, origin_x=-3.2, origin_y=4.5, width=9, height=7)
    meta = write_map_server(tmp_path / "costmap.yaml", data, geometry)
    assert meta.image == "costmap.pgm" and meta.origin == (-3.2, 4.5, 0.0) and meta.resolution == 0.1
    back = read_map_server(tmp_path / "costmap.yaml")
    assert (back.data == data).all() and back.geometry == geometry and back.meta == meta


def test_write_map_server_refuses_an_array_off_the_grid(tmp_path: Path) -> None:
    geometry = GridGeometry(resolution=0.1, origin_x=0.0, origin_y=0.0, width=9, height=7)
    with pytest.raises(MapFormatError, match=r"array \(9, 7\) does not match the grid \(7, 9\)"):
        write_map_server(tmp_path / "costmap.yaml", np.zeros((9, 7), np.int8), geometry)
    assert not (tmp_path / "costmap.pgm").exists()


def test_read_map_server_reads_the_simulators_true_occupancy(tmp_path: Path) -> None:
    building = generate_building("building_a", 3)
    lay = SimLayout(tmp_path)
    meta = write_map(building, lay.map_yaml("building_a"))
    assert lay.map_pgm("building_a").is_file() and meta.image == lay.map_pgm("building_a").name
    truth = read_map_server(lay.map_yaml("building_a"))
    assert np.array_equal(truth.occupied, building.occupied()) and np.array_equal(truth.free, ~building.occupied())
    assert not truth.unknown.any()
    assert truth.geometry == GridGeometry(resolution=building.resolution, origin_x=building.origin[0],
                                          origin_y=building.origin[1], width=building.kind.shape[1],
                                          height=building.kind.shape[0])
    # cell centres read back land on the same cells of the building, whatever the image's orientation
    rows, cols = np.nonzero(truth.occupied)
    x, y = truth.geometry.cell_to_world(rows[::97], cols[::97])
    assert all(building.cell(float(a), float(b)) == (int(r), int(c))
               for a, b, r, c in zip(x, y, rows[::97], cols[::97], strict=True))
