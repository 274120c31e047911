"""The map_server format (PGM + YAML): map_saver's pixels, map_server's reading rules, errors naming the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from schemas.errors import GoNoGoError
from schemas.layout import MapLayout, SimLayout
from schemas.mapserver import (
    OCC_FREE,
    OCC_OCCUPIED,
    OCC_UNKNOWN,
    PGM_FREE,
    PGM_OCCUPIED,
    PGM_UNKNOWN,
    MapFormatError,
    MapServerMeta,
    occupancy_to_pgm,
    pgm_path_for,
    read_map_meta,
    read_map_server,
    write_map_server,
)

YAML = "image: {image}\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: {negate}\noccupied_thresh: 0.65\n" \
       "free_thresh: 0.196\n{extra}"


def _write(tmp_path: Path, img: np.ndarray, name: str = "m", negate: int = 0, extra: str = "") -> Path:
    ext = ".pgm" if img.ndim == 2 else ".png"
    assert cv2.imwrite(str(tmp_path / f"{name}{ext}"), img)
    path = tmp_path / f"{name}.yaml"
    path.write_text(YAML.format(image=f"{name}{ext}", negate=negate, extra=extra))
    return path


def test_read_map_server_flips_rows_and_reads_the_yaml(tmp_path: Path) -> None:
    # the verified example of ecosystem-notes §7: image row 0 is the top of the map
    img = np.full((4, 5), PGM_FREE, np.uint8)
    img[0, 0] = PGM_OCCUPIED
    img[3, 4] = PGM_UNKNOWN
    m = read_map_server(_write(tmp_path, img))
    assert m.data.dtype == np.int8 and m.data.shape == (4, 5)
    assert m.data[3, 0] == OCC_OCCUPIED and m.data[0, 4] == OCC_UNKNOWN and m.data[1, 1] == OCC_FREE
    assert int((m.data == OCC_FREE).sum()) == 18
    assert m.meta == MapServerMeta(image="m.pgm", resolution=0.05, origin=(-1.0, -2.0, 0.0))


def test_read_map_server_thresholds_are_strict_as_map_server(tmp_path: Path) -> None:
    # occ = (255 - x) / 255: 89 -> 0.651 (> 0.65), 90 -> 0.647; 205 -> 0.19608 (not < 0.196), 206 -> 0.192
    grey = np.array([[89, 90, 205, 206]], np.uint8)
    assert read_map_server(_write(tmp_path, grey)).data.tolist() == [[100, -1, -1, 0]]
    # negate: occ = x / 255, so the same pixels mirror around 127.5
    neg = read_map_server(_write(tmp_path, 255 - grey, "neg", negate=1))
    assert neg.data.tolist() == [[100, -1, -1, 0]]
    custom = "image: c.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.9\nfree_thresh: 0.5\n"
    assert cv2.imwrite(str(tmp_path / "c.pgm"), grey)
    (tmp_path / "c.yaml").write_text(custom)
    assert read_map_server(tmp_path / "c.yaml").data.tolist() == [[-1, -1, 0, 0]]


def test_read_map_server_negate_rgb_alpha_and_scale_modes(tmp_path: Path) -> None:
    grey = np.array([[0, 100, 254]], np.uint8)
    neg = read_map_server(_write(tmp_path, grey, "neg", negate=1))
    assert neg.data.tolist() == [[0, -1, 100]]  # negate: dark is free
    rgb = np.stack([grey, grey, grey], axis=2)
    assert read_map_server(_write(tmp_path, rgb, "rgb")).data.tolist() == [[100, -1, 0]]
    scale = read_map_server(_write(tmp_path, rgb, "scale", extra="mode: scale\n"))
    p = (255 - 100) / 255
    assert scale.data.tolist() == [[100, int(99 * (p - 0.196) / (0.65 - 0.196)), 0]]
    rgba = np.dstack([rgb, np.array([[255, 0, 255]], np.uint8)])
    assert read_map_server(_write(tmp_path, rgba, "rgba", extra="mode: scale\n")).data[0, 1] == -1  # transparent
    raw = read_map_server(_write(tmp_path, grey, "raw", extra="mode: raw\n"))
    assert raw.data.tolist() == [[0, 100, np.int8(-2)]]  # raw passes the value through (int8)


def test_read_map_server_trinary_averages_the_alpha_channel(tmp_path: Path) -> None:
    # map_server's trinary mode averages all channels, alpha included: a transparent free pixel becomes unknown
    bgra = np.zeros((1, 2, 4), np.uint8)
    bgra[..., :3] = PGM_FREE
    bgra[0, 0, 3], bgra[0, 1, 3] = 255, 0  # (3 * 254 + 255) / 4 -> free; (3 * 254 + 0) / 4 = 190.5 -> unknown
    assert read_map_server(_write(tmp_path, bgra)).data.tolist() == [[0, -1]]


def test_read_map_server_resolves_an_absolute_image_path(tmp_path: Path) -> None:
    img_dir = tmp_path / "images"
    img_dir.mkdir()
    assert cv2.imwrite(str(img_dir / "far.pgm"), np.array([[0, 254]], np.uint8))
    yaml_path = tmp_path / "maps" / "m.yaml"
    yaml_path.parent.mkdir()
    yaml_path.write_text(YAML.format(image=str(img_dir / "far.pgm"), negate=0, extra=""))
    assert read_map_server(yaml_path).data.tolist() == [[100, 0]]


def test_read_map_server_keeps_the_origin_yaw(tmp_path: Path) -> None:
    path = _write(tmp_path, np.array([[254]], np.uint8))
    path.write_text(path.read_text().replace("[-1.0, -2.0, 0.0]", "[1.5, 2.5, 0.3]"))
    assert read_map_server(path).meta.origin == (1.5, 2.5, 0.3)  # the format allows it; GridGeometry users refuse it


def test_occupancy_to_pgm_uses_map_savers_thresholds() -> None:
    data = np.array([[0, 25, 26, 64, 65, 100, -1]], np.int8)
    assert occupancy_to_pgm(data).tolist() == [[254, 254, 205, 205, 0, 0, 205]]
    two_rows = np.array([[100], [0]], np.int8)
    assert occupancy_to_pgm(two_rows).tolist() == [[254], [0]]  # image row 0 = the map's top (last grid row)


def test_write_map_server_round_trips_through_the_reader(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    data = rng.choice(np.array([-1, 0, 100], np.int8), size=(7, 9))
    yaml_path = tmp_path / "costmap.yaml"
    meta = write_map_server(yaml_path, data, 0.1, (-3.2, 4.5, 0.0))
    assert meta.image == "costmap.pgm" and pgm_path_for(yaml_path) == tmp_path / "costmap.pgm"
    assert (tmp_path / "costmap.pgm").read_bytes().startswith(b"P5\n9 7\n255\n")
    back = read_map_server(yaml_path)
    assert np.array_equal(back.data, data) and back.meta == meta
    assert read_map_meta(yaml_path) == meta
    pixels = cv2.imread(str(tmp_path / "costmap.pgm"), cv2.IMREAD_UNCHANGED)
    assert pixels.shape == (7, 9) and set(np.unique(pixels).tolist()) <= {0, 205, 254}
    assert pixels[0, 0] == {-1: 205, 0: 254, 100: 0}[int(data[-1, 0])]  # image top = last grid row
    assert yaml.safe_load(yaml_path.read_text()) == {
        "image": "costmap.pgm", "resolution": 0.1, "origin": [-3.2, 4.5, 0.0], "negate": 0,
        "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    # intermediate values are saved as map_saver saves them, so they read back as free / unknown / occupied
    write_map_server(yaml_path, np.array([[10, 50, 80]], np.int8), 0.1, (0.0, 0.0, 0.0))
    assert read_map_server(yaml_path).data.tolist() == [[0, -1, 100]]


def test_write_map_server_refuses_bad_grids(tmp_path: Path) -> None:
    yaml_path = tmp_path / "m.yaml"
    with pytest.raises(MapFormatError, match=r"shape \(3,\)") as err:
        write_map_server(yaml_path, np.zeros(3, np.int8), 0.05, (0.0, 0.0, 0.0))
    assert err.value.thing == str(yaml_path)
    with pytest.raises(MapFormatError, match="float64"):
        write_map_server(yaml_path, np.zeros((2, 2)), 0.05, (0.0, 0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(MapFormatError, match=r"resolution 0\.0 is not positive"):
        write_map_server(yaml_path, np.zeros((2, 2), np.int8), 0.0, (0.0, 0.0, 0.0))
    assert list(tmp_path.iterdir()) == []


def test_read_map_server_errors_name_the_file_and_problem(tmp_path: Path) -> None:
    def fails(path: Path, match: str, thing: Path | None = None) -> None:
        with pytest.raises(MapFormatError, match=match) as err:
            read_map_server(path)
        assert isinstance(err.value, GoNoGoError)
        assert err.value.thing == str(thing or path) and str(err.value).startswith(f"{thing or path}: ")

    fails(tmp_path / "nope.yaml", "map YAML not found")
    (tmp_path / "bad.yaml").write_text("image: x.pgm\nresolution: 0.05\n")
    fails(tmp_path / "bad.yaml", r"missing keys \['origin', 'occupied_thresh', 'free_thresh'\]")
    (tmp_path / "syntax.yaml").write_text("image: [x.pgm\n")
    fails(tmp_path / "syntax.yaml", "unreadable YAML")
    (tmp_path / "list.yaml").write_text("- image\n")
    fails(tmp_path / "list.yaml", "not a YAML mapping")
    (tmp_path / "value.yaml").write_text(YAML.format(image="x.pgm", negate=0, extra="").replace("0.05", "fine"))
    fails(tmp_path / "value.yaml", "bad value")
    (tmp_path / "origin.yaml").write_text(YAML.format(image="x.pgm", negate=0, extra="").replace(", 0.0]", "]"))
    fails(tmp_path / "origin.yaml", "bad value")
    (tmp_path / "res.yaml").write_text(YAML.format(image="x.pgm", negate=0, extra="").replace("0.05", "-0.05"))
    fails(tmp_path / "res.yaml", r"resolution -0\.05 is not positive")
    (tmp_path / "mode.yaml").write_text(YAML.format(image="x.pgm", negate=0, extra="mode: fancy\n"))
    fails(tmp_path / "mode.yaml", "unknown mode 'fancy'")
    (tmp_path / "noimg.yaml").write_text(YAML.format(image="x.pgm", negate=0, extra=""))
    fails(tmp_path / "noimg.yaml", "map image missing or unreadable; check `image:` in noimg.yaml", tmp_path / "x.pgm")
    (tmp_path / "junk.pgm").write_bytes(b"not an image")
    (tmp_path / "junk.yaml").write_text(YAML.format(image="junk.pgm", negate=0, extra=""))
    fails(tmp_path / "junk.yaml", "map image missing or unreadable", tmp_path / "junk.pgm")


def test_layouts_name_the_image_as_the_writer_does(tmp_path: Path) -> None:
    sim = SimLayout(tmp_path)
    assert sim.map_pgm("building_a") == pgm_path_for(sim.map_yaml("building_a"))
    maps = MapLayout(tmp_path)
    assert maps.costmap_pgm == pgm_path_for(maps.costmap_yaml)
