"""`simulate` end to end on small worlds: layout, truth, determinism, every format through the ingest readers."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from pipeline.readers import (
    CAMERA_TYPES,
    CSV_ODOMETRY_TYPE,
    ODOMETRY_TYPES,
    VIDEO_TYPE,
    decode_frame,
    discover_sources,
    open_source,
)
from schemas.io import read_parquet
from schemas.layout import SimLayout
from schemas.mapserver import OCC_FREE, OCC_OCCUPIED, read_map_server
from schemas.tables import TRUTH
from simulator.camera import CAMERAS, front_crop
from simulator.errors import SimulatorError
from simulator.simulate import SimConfig, SimReport, building_names, generate_building, simulate
from simulator.world import Building, traversability

SMALL = {"buildings": 2, "minutes": 0.07, "lens_px": 64, "seed": 3}


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> SimReport:
    return simulate(tmp_path_factory.mktemp("sim") / "out", SimConfig(fmt="rosbag1", **SMALL), progress=False)


def _building(sim: SimReport, index: int) -> Building:
    """Rebuild a simulated building from the seed recorded in world.json."""
    meta = json.loads(SimLayout(sim.out).world_json.read_text())["buildings"][index]
    return generate_building(meta["name"], meta["seed"])


def test_simulate_writes_the_contract_layout(sim: SimReport) -> None:
    lay = SimLayout(sim.out)
    assert sim.buildings == ("building_a", "building_b")
    for b in sim.buildings:
        for p in (lay.recording(b, "rec_000", ".bag"), lay.truth(b, "rec_000"), lay.map_pgm(b), lay.map_yaml(b),
                  lay.odom_to_map(b)):
            assert p.is_file(), p
    for p in (lay.truth_labels_csv, lay.contact_sheet, lay.world_json):
        assert p.is_file(), p
    sheet = cv2.imread(str(lay.contact_sheet))
    assert sheet is not None and sheet.shape[0] > 100
    assert "building_a" in sim.summary() and "auto+" in sim.summary()


def test_truth_matches_the_world_geometry(sim: SimReport) -> None:
    lay = SimLayout(sim.out)
    for bi, b in enumerate(sim.buildings):
        rec = sim.recordings[bi]
        building = _building(sim, bi)
        truth = read_parquet(TRUTH, lay.truth(b, "rec_000")).to_pandas()
        assert len(truth) == rec.frames > 50
        assert truth["frame_index"].tolist() == list(range(len(truth)))
        assert (truth["log_time_ns"] > truth["stamp_ns"]).all()
        for row in truth.iloc[::7].itertuples():
            assert traversability(building, row.x_m, row.y_m, row.yaw_rad) == (row.traversable, row.reason)
        assert set(truth["reason"]) <= {"clear", "wall", "door", "box", "furniture", "person", "bin", "fence", "drop",
                                        "cart"}
        assert (truth["reason"] == "clear").tolist() == truth["traversable"].tolist()


def test_truth_labels_csv_has_one_row_per_frame(sim: SimReport) -> None:
    with SimLayout(sim.out).truth_labels_csv.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["recording", "stamp_ns", "label"]
    assert len(rows) == sum(r.frames for r in sim.recordings)
    assert {r["label"] for r in rows} <= {"go", "no_go"}
    assert {r["recording"] for r in rows} == {"rec_000.bag"}
    truth = read_parquet(TRUTH, SimLayout(sim.out).truth("building_a", "rec_000")).to_pandas()
    first = rows[: len(truth)]
    assert [int(r["stamp_ns"]) for r in first] == truth["stamp_ns"].tolist()


def test_map_loads_like_map_server(sim: SimReport) -> None:
    lay = SimLayout(sim.out)
    loaded = read_map_server(lay.map_yaml("building_a"))
    meta, grid = loaded.meta, loaded.data
    assert lay.map_yaml("building_a").parent / meta.image == lay.map_pgm("building_a")
    assert meta.resolution == 0.05 and not meta.negate and meta.origin == (0.0, 0.0, 0.0)
    assert meta.occupied_thresh == 0.65 and meta.free_thresh == 0.196 and meta.mode == "trinary"
    building = _building(sim, 0)
    assert grid.shape == building.kind.shape
    assert np.array_equal(grid == OCC_OCCUPIED, building.occupied())
    assert np.array_equal(grid == OCC_FREE, ~building.occupied())
    # an independent PGM reader agrees (row 0 of the image is the largest y)
    img = cv2.imread(str(lay.map_pgm("building_a")), cv2.IMREAD_UNCHANGED)
    assert set(np.unique(img).tolist()) <= {0, 254}
    assert np.array_equal(img[::-1] == 0, building.occupied())
    raw = yaml.safe_load(lay.map_yaml("building_a").read_text())
    assert raw == {"image": "map.pgm", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], "negate": 0,
                   "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}


def test_odom_to_map_places_the_odometry_on_the_truth(sim: SimReport) -> None:
    lay = SimLayout(sim.out)
    doc = yaml.safe_load(lay.odom_to_map("building_a").read_text())
    assert set(doc) == {"recordings"} and set(doc["recordings"]) == {"rec_000.bag"}
    tf = doc["recordings"]["rec_000.bag"]
    spec = discover_sources([lay.recording("building_a", "rec_000", ".bag")])[0][0]
    with open_source(spec) as reader:
        motion = reader.read_motion("/odom")
    truth = read_parquet(TRUTH, lay.truth("building_a", "rec_000")).to_pandas()
    c, s = math.cos(tf["yaw"]), math.sin(tf["yaw"])
    mx = tf["x"] + c * motion.x - s * motion.y
    my = tf["y"] + s * motion.x + c * motion.y
    tx = np.interp(motion.header_stamp_ns, truth["stamp_ns"], truth["x_m"])
    ty = np.interp(motion.header_stamp_ns, truth["stamp_ns"], truth["y_m"])
    stamps = motion.header_stamp_ns
    inside = (stamps >= truth["stamp_ns"].iloc[0]) & (stamps <= truth["stamp_ns"].iloc[-1])
    err = np.hypot(mx - tx, my - ty)[inside]
    assert err.max() < 0.3  # a short drive: odometry has barely drifted


def test_simulate_is_deterministic(tmp_path: Path) -> None:
    cfg = SimConfig(fmt="mcap", buildings=1, minutes=0.05, lens_px=48, seed=9)
    a = simulate(tmp_path / "a", cfg, progress=False)
    b = simulate(tmp_path / "b", cfg, progress=False)
    la, lb = SimLayout(a.out), SimLayout(b.out)
    for rel in ("building_a/rec_000.truth.parquet", "truth_labels.csv", "building_a/map.pgm",
                "building_a/odom_to_map.yaml", "world.json", "building_a/rec_000.mcap"):
        assert (la.root / rel).read_bytes() == (lb.root / rel).read_bytes(), rel
    c = simulate(tmp_path / "c", SimConfig(fmt="mcap", buildings=1, minutes=0.05, lens_px=48, seed=10), progress=False)
    assert (la.root / "truth_labels.csv").read_bytes() != (SimLayout(c.out).truth_labels_csv).read_bytes()


@pytest.mark.parametrize(("fmt", "image"), [("rosbag1", "jpeg"), ("rosbag2-sqlite3", "jpeg"),
                                            ("rosbag2-mcap", "jpeg"), ("mcap", "raw"), ("video", "jpeg")])
def test_every_format_opens_with_the_ingest_readers(tmp_path: Path, fmt: str, image: str) -> None:
    rep = simulate(tmp_path / "out", SimConfig(fmt=fmt, image=image, buildings=1, minutes=0.05, lens_px=48, seed=1),
                   progress=False)
    rec = rep.recordings[0]
    path = rep.out / rec.path
    assert path.exists()
    specs, errors = discover_sources([rep.out])
    assert not errors and len(specs) == 1
    truth = read_parquet(TRUTH, SimLayout(rep.out).truth("building_a", "rec_000")).to_pandas()
    with open_source(specs[0]) as reader:
        topics = {t.topic: t for t in reader.topics()}
        cam = next(t for t in topics.values() if t.msgtype in (*CAMERA_TYPES, VIDEO_TYPE))
        frames = list(reader.iter_camera(cam.topic))
        odom = next(t for t in topics.values() if t.msgtype in (*ODOMETRY_TYPES, CSV_ODOMETRY_TYPE))
        motion = reader.read_motion(odom.topic)
    assert len(frames) == len(truth) == rec.frames
    assert len(motion) > 10
    if fmt == "video":  # the reader places frame i at the sidecar's first time + i / fps
        t0 = motion.header_stamp_ns[0] if motion.header_stamp_ns[0] else motion.log_time_ns[0]
        assert abs(int(t0) - int(truth["stamp_ns"].iloc[0])) < 1000
        assert np.allclose(np.diff(truth["stamp_ns"]) / 1e9, 1 / 15, atol=1e-6)
    else:
        assert [f.header_stamp_ns for f in frames] == truth["stamp_ns"].tolist()
        assert [f.log_time_ns for f in frames] == truth["log_time_ns"].tolist()
        assert "/cmd_vel" in topics and topics["/cmd_vel"].count == rec.cmd_vel_messages
    img = decode_frame(frames[0])
    assert img.shape == (720, 1280, 3)


def test_front_crop_from_the_log_is_the_rendered_view(tmp_path: Path) -> None:
    rep = simulate(tmp_path / "out", SimConfig(fmt="rosbag1", image="raw", buildings=1, minutes=0.05, lens_px=64,
                                               seed=2), progress=False)
    specs, _ = discover_sources([rep.out])
    with open_source(specs[0]) as reader:
        frame = next(iter(reader.iter_camera("/camera/image_raw")))
    rgb = decode_frame(frame)
    crop = front_crop(np.ascontiguousarray(rgb[..., ::-1]), CAMERAS["theta-s-1280"])
    assert crop.shape == (128, 128, 3) and crop.std() > 5
    assert crop[0, 0].max() == 0  # masked outside the circle


def test_simulate_refuses_a_non_empty_output(tmp_path: Path) -> None:
    (tmp_path / "x.txt").write_text("keep me")
    with pytest.raises(SimulatorError, match="not an empty folder"):
        simulate(tmp_path, SimConfig(buildings=1, minutes=0.05))
    assert (tmp_path / "x.txt").read_text() == "keep me"


def test_sim_config_rejects_bad_values() -> None:
    with pytest.raises(SimulatorError, match="unknown log format"):
        SimConfig(fmt="rosbag3")
    with pytest.raises(SimulatorError, match="unknown image kind"):
        SimConfig(image="png")
    with pytest.raises(SimulatorError, match="unknown camera"):
        SimConfig(camera="theta-z1")
    with pytest.raises(SimulatorError, match="too short"):
        SimConfig(minutes=0.01)


def test_building_names_sort_in_creation_order() -> None:
    names = building_names(4)
    assert names == sorted(names) == ["building_a", "building_b", "building_c", "building_d"]
    assert building_names(30) == sorted(building_names(30))


def test_truth_parquet_carries_the_schema(sim: SimReport) -> None:
    meta = pq.read_schema(SimLayout(sim.out).truth("building_a", "rec_000")).metadata
    assert meta[b"table"] == b"truth"


def test_logs_carry_a_localisers_tf_and_amcl_pose_near_the_truth(sim: SimReport) -> None:
    from pipeline.readers.localisation import read_pose_topic, read_transforms

    lay = SimLayout(sim.out)
    spec = discover_sources([lay.recording("building_a", "rec_000", ".bag")])[0][0]
    with open_source(spec) as reader:
        topics = {t.topic: t for t in reader.topics()}
        assert topics["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
        assert topics["/amcl_pose"].msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped"
        got = read_transforms(reader, "/tf", [("map", "odom"), ("odom", "base_link")])
        amcl = read_pose_topic(reader, "/amcl_pose")
        motion = reader.read_motion("/odom")
    corr, chain = got[("map", "odom")], got[("odom", "base_link")]
    assert len(chain) == len(motion) and np.allclose(chain.x, motion.x)  # odom -> base_link with each odometry
    assert len(corr) == len(amcl) and 4.0 <= len(corr) / (sim.config.minutes * 60) <= 6.0  # about 5 Hz
    truth = read_parquet(TRUTH, lay.truth("building_a", "rec_000")).to_pandas()
    tx = np.interp(amcl.header_stamp_ns, truth["stamp_ns"], truth["x_m"])
    ty = np.interp(amcl.header_stamp_ns, truth["stamp_ns"], truth["y_m"])
    inside = (amcl.header_stamp_ns >= truth["stamp_ns"].iloc[0]) & (amcl.header_stamp_ns <= truth["stamp_ns"].iloc[-1])
    err = np.hypot(amcl.x - tx, amcl.y - ty)[inside]
    assert np.median(err) < 0.1 and err.max() < 0.5  # the localiser's error, not the odometry's drift
    # /amcl_pose is the correction applied to the odometry at the same stamp
    ox = np.interp(corr.header_stamp_ns, motion.header_stamp_ns, motion.x)
    oy = np.interp(corr.header_stamp_ns, motion.header_stamp_ns, motion.y)
    c, s = np.cos(corr.yaw), np.sin(corr.yaw)
    assert np.allclose(corr.x + c * ox - s * oy, amcl.x, atol=0.02)
    meta = json.loads(lay.world_json.read_text())["recordings"][0]
    assert meta["localiser_updates"] == len(corr) and meta["localiser_error_mean_m"] < 0.15
