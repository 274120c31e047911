"""File sinks of the live runner: the map folder (map_server files as it goes, everything at the end) and an MCAP
for Foxglove.

:class:`MapFolderSink` writes ``costmap.yaml`` + ``.pgm`` (map_server) each time the runner renders the costmap
(``--map-every`` seconds of the stream, atomically, so a navigation stack can reload it), and at the end the whole
costmap folder of `gonogo-map costmap` (:func:`costmap.store.save_map`: ``gonogo-map plan`` and ``evaluate`` read it),
``live.parquet`` (table ``live_frames``: every classified frame with its latency) and ``live.json`` (written last).

:class:`FoxgloveSink` writes ``live.mcap`` (atomically, at the end), on the stream's clock:

- ``/gonogo/prediction`` (JSON, schema below): ``p_go``, ``go``, ``speed_mps``, ``latency_ms``, ``calibrated``: plot
  ``/gonogo/prediction.p_go`` over time;
- ``/gonogo/image`` (``foxglove.CompressedImage``, PNG): the model's view of each frame;
- ``/gonogo/pose`` (``foxglove.PoseInFrame``, frame ``odom``): where the robot was;
- ``/gonogo/costmap`` (``foxglove.Grid``, frame ``odom``): the costmap_2d costs (field ``cost``) and their colours
  (``red``, ``green``, ``blue``, ``alpha``, as ``costmap.png``), each time it is rendered.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from costmap.build import Costmap, Trajectory
from costmap.live.messages import LivePrediction, LiveSummary
from costmap.mapio import write_map_server
from costmap.render import colorize
from costmap.store import MapSource, occupancy_of, save_map
from pipeline import __version__
from pipeline.ingest.algorithm1 import auto_labels
from schemas.io import atomic_write_json, temp_path, write_parquet
from schemas.layout import LiveLayout
from schemas.tables import LIVE_FRAMES

PREDICTION_SCHEMA = {
    "type": "object", "title": "gonogo.Prediction",
    "properties": {
        "frame_id": {"type": "string"}, "p_go": {"type": "number"}, "go": {"type": "boolean"},
        "speed_mps": {"type": "number"}, "latency_ms": {"type": "number"}, "calibrated": {"type": "boolean"},
    },
}


@dataclass(frozen=True)
class Algorithm1:
    """Algorithm 1's parameters for the ``auto_positive`` column (the model's contract)."""

    v_th: float
    past: int
    future: int


class MapFolderSink:
    """The map folder of a live run (see the module docstring)."""

    def __init__(self, out: Path, source: MapSource, alg: Algorithm1, title: str = "") -> None:
        self.layout = LiveLayout(Path(out))
        self.layout.root.mkdir(parents=True, exist_ok=True)
        self.source, self.alg, self.title = source, alg, title
        self.rows: list[LivePrediction] = []
        self.map_writes = 0
        self.last: Costmap | None = None

    def prediction(self, p: LivePrediction) -> None:
        self.rows.append(p)

    def costmap(self, costmap: Costmap, stamp_ns: int, final: bool) -> None:
        self.last = costmap
        write_map_server(self.layout.costmap_yaml, occupancy_of(costmap), costmap.geometry)
        self.map_writes += 1

    def auto_positive(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        if not self.rows:
            return np.zeros(0, bool)
        order = np.argsort([p.sample_index for p in self.rows], kind="stable")
        slots = np.array([self.rows[i].sample_index for i in order], np.int64)
        speeds = np.array([self.rows[i].speed_mps for i in order], np.float64)
        flags = auto_labels(slots, speeds, v_th=self.alg.v_th, past=self.alg.past, future=self.alg.future)
        out = np.zeros(len(self.rows), bool)
        out[order] = flags
        return out

    def close(self, summary: LiveSummary) -> None:
        rows = self.rows
        ms = 1e3
        cols: dict[str, Sequence[Any]] = {
            "frame_id": [p.frame_id for p in rows], "sample_index": [p.sample_index for p in rows],
            "stamp_ns": [p.stamp_ns for p in rows], "log_time_ns": [p.log_time_ns for p in rows],
            "x_m": [p.x for p in rows], "y_m": [p.y for p in rows], "yaw_rad": [p.yaw for p in rows],
            "speed_mps": [p.speed_mps for p in rows], "p_go": [p.p_go for p in rows], "go": [p.go for p in rows],
            "auto_positive": list(self.auto_positive()), "calibrated": [p.calibrated for p in rows],
            "read_ms": [p.read_s * ms for p in rows], "crop_ms": [p.crop_s * ms for p in rows],
            "classify_ms": [p.classify_s * ms for p in rows], "map_ms": [p.map_s * ms for p in rows],
            "latency_ms": [p.latency_s * ms for p in rows],
        }
        write_parquet(LIVE_FRAMES, LIVE_FRAMES.from_columns(cols), self.layout.live_parquet)
        posed = [p for p in rows if math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(p.yaw)]
        if self.last is not None and posed:
            traj = Trajectory(tuple(p.frame_id for p in posed), np.array([p.stamp_ns for p in posed], np.int64),
                              np.array([p.x for p in posed]), np.array([p.y for p in posed]),
                              np.array([p.yaw for p in posed]), dropped_unknown_pose=len(rows) - len(posed))
            p_go = np.array([p.p_go for p in posed], np.float64)
            live = {"frames": len(rows), "map_writes": self.map_writes, "summary": self.layout.live_json.name}
            source = replace(self.source, pose_frame=summary.pose_frame, pose_source=summary.pose_source)
            save_map(self.layout.root, self.last, traj, p_go, source, {"live": live})
            from costmap.make import render_map_png

            render_map_png(self.layout.costmap_png, self.last, traj, p_go, title=self.title)
        atomic_write_json(self.layout.live_json, {**summary.to_dict(), "map_writes": self.map_writes,
                                                  "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
                                                  "tool_version": __version__})


def _timestamp(msg: Any, stamp_ns: int) -> None:
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(int(stamp_ns), 1_000_000_000)


class FoxgloveSink:
    """``live.mcap`` for Foxglove (see the module docstring)."""

    def __init__(self, path: Path, odom_frame: str = "odom") -> None:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.Grid_pb2 import Grid
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
        from mcap.writer import CompressionType, Writer

        from pipeline.export.foxglove import file_descriptor_set

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.frame = odom_frame
        self._tmp = temp_path(self.path)
        self._fh: IO[bytes] = self._tmp.open("wb")
        self.writer: Any = Writer(self._fh, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library=f"gonogo-data {__version__}")
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        js = self.writer.register_schema(name="gonogo.Prediction", encoding="jsonschema",
                                         data=json.dumps(PREDICTION_SCHEMA).encode())
        self._channels["/gonogo/prediction"] = self.writer.register_channel("/gonogo/prediction", "json", js)
        for topic, cls in (("/gonogo/image", CompressedImage), ("/gonogo/pose", PoseInFrame),
                           ("/gonogo/costmap", Grid)):
            sid = self.writer.register_schema(name=cls.DESCRIPTOR.full_name, encoding="protobuf",
                                              data=file_descriptor_set(cls))
            self._channels[topic] = self.writer.register_channel(topic, "protobuf", sid)
        self.counts = dict.fromkeys(self._channels, 0)

    def _write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self.writer.add_message(channel_id=self._channels[topic], log_time=int(stamp_ns), data=data,
                                publish_time=int(stamp_ns), sequence=seq)
        self.counts[topic] += 1

    def prediction(self, p: LivePrediction) -> None:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

        body = {"frame_id": p.frame_id, "p_go": p.p_go, "go": p.go, "calibrated": p.calibrated,
                "speed_mps": p.speed_mps if math.isfinite(p.speed_mps) else None,
                "latency_ms": round(p.latency_s * 1e3, 3)}
        self._write("/gonogo/prediction", p.stamp_ns, json.dumps(body).encode())
        if p.crop is not None:
            ok, png = cv2.imencode(".png", cv2.cvtColor(p.crop, cv2.COLOR_RGB2BGR))
            if ok:
                img = CompressedImage(frame_id="camera", data=png.tobytes(), format="png")
                _timestamp(img, p.stamp_ns)
                self._write("/gonogo/image", p.stamp_ns, img.SerializeToString())
        if math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(p.yaw):
            pose = PoseInFrame(frame_id=self.frame)
            _timestamp(pose, p.stamp_ns)
            pose.pose.position.x, pose.pose.position.y = p.x, p.y
            pose.pose.orientation.z, pose.pose.orientation.w = math.sin(p.yaw / 2), math.cos(p.yaw / 2)
            self._write("/gonogo/pose", p.stamp_ns, pose.SerializeToString())

    def costmap(self, costmap: Costmap, stamp_ns: int, final: bool) -> None:
        self._write("/gonogo/costmap", stamp_ns, grid_message(costmap, stamp_ns, self.frame))

    def close(self, summary: LiveSummary) -> None:
        try:
            self.writer.finish()
        finally:
            self._fh.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop the unfinished file."""
        self._fh.close()
        self._tmp.unlink(missing_ok=True)


FIELDS = ("cost", "red", "green", "blue", "alpha")


def grid_message(costmap: Costmap, stamp_ns: int, frame: str = "odom") -> bytes:
    """A ``foxglove.Grid`` of a costmap: per cell its cost and its colour (row 0 at ``origin_y``, as the costmap)."""
    from foxglove_schemas_protobuf.Grid_pb2 import Grid
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField

    g = costmap.geometry
    rgb = colorize(costmap.costs)
    cells = np.empty((g.height, g.width, len(FIELDS)), np.uint8)
    cells[..., 0] = costmap.costs
    cells[..., 1:4] = rgb
    cells[..., 4] = 255
    msg = Grid(frame_id=frame, column_count=g.width, row_stride=g.width * len(FIELDS), cell_stride=len(FIELDS),
               data=cells.tobytes())
    _timestamp(msg, stamp_ns)
    msg.pose.position.x, msg.pose.position.y = g.origin_x, g.origin_y
    msg.pose.orientation.w = 1.0
    msg.cell_size.x = msg.cell_size.y = g.resolution
    for i, name in enumerate(FIELDS):
        msg.fields.append(PackedElementField(name=name, offset=i, type=PackedElementField.UINT8))
    return bytes(msg.SerializeToString())
