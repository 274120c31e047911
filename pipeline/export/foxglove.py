"""``--format mcap --recording ID``: one recording as an MCAP file that Foxglove opens.

Every message uses a Foxglove schema from ``foxglove-schemas-protobuf`` (protobuf encoding; each schema record is
the ``FileDescriptorSet`` of the message and its dependencies, as the MCAP protobuf profile asks). Each sampled
frame, at its ``stamp_ns`` (log and publish time), gives:

| topic | schema | what |
|---|---|---|
| ``/gonogo/image`` | ``foxglove.CompressedImage`` | the 128x128 front-lens PNG (``frame_id``: the lens) |
| ``/gonogo/annotations`` | ``foxglove.ImageAnnotations`` | the Algorithm 1 and hand labels written on the image |
| ``/gonogo/odometry`` | ``foxglove.Odometry`` | pose (x, y, yaw) and speed (``linear_velocity.x``, m/s) |
| ``/gonogo/label/algorithm1`` | ``foxglove.Log`` | ``message``: ``go`` (auto-positive) or ``unlabeled`` |
| ``/gonogo/label/hand`` | ``foxglove.Log`` | ``message``: the hand label (go, no_go, unsure) or ``none`` |

The hand label's ``name`` is its annotator. In Foxglove: an Image panel on ``/gonogo/image`` (annotations
``/gonogo/annotations``), a Plot of ``/gonogo/odometry.linear_velocity.x`` and a State Transitions panel of
``/gonogo/label/algorithm1.message`` and ``/gonogo/label/hand.message`` show the labels over time.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Odometry_pb2 import Odometry
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf import descriptor_pb2
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from pipeline import __version__
from pipeline.dataset.manifest import read_recordings
from pipeline.errors import ExportError
from pipeline.export.output import ExportReport, staged_file
from pipeline.export.select import ExportFrame, ExportOptions, Selection, select_frames
from schemas.layout import DatasetLayout
from schemas.progress import report_progress

LIBRARY = f"gonogo-data {__version__}"
TOPICS: dict[str, Any] = {
    "/gonogo/image": CompressedImage, "/gonogo/annotations": ImageAnnotations, "/gonogo/odometry": Odometry,
    "/gonogo/label/algorithm1": Log, "/gonogo/label/hand": Log,
}
_GREEN, _RED, _GREY = Color(r=0.2, g=0.8, b=0.2, a=1.0), Color(r=0.9, g=0.15, b=0.15, a=1.0), \
    Color(r=0.6, g=0.6, b=0.6, a=1.0)
_SHOWN = {"go": ("GO", _GREEN), "no_go": ("NO GO", _RED), "unsure": ("unsure", _GREY)}


def file_descriptor_set(message: Any) -> bytes:
    """The ``FileDescriptorSet`` of a protobuf message class and every file it depends on (MCAP schema data)."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: Any) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        fds.file.append(proto)

    add(message.DESCRIPTOR.file)
    return bytes(fds.SerializeToString(deterministic=True))


def resolve_recording(layout: DatasetLayout, key: str) -> str:
    """The recording_id of ``--recording`` (a recording_id, or a source name, its stem or ``<building>/<name>``).

    Raises:
        ExportError: no recording or several recordings go by that name.
    """
    recs = read_recordings(layout).to_pylist()
    hits = sorted({str(r["recording_id"]) for r in recs
                   if key in (r["recording_id"], r["name"], Path(str(r["name"])).stem, f"{r['building']}/{r['name']}",
                              f"{r['building']}/{Path(str(r['name'])).stem}")})
    if not hits:
        raise ExportError(key, "no recording of the dataset has this id or name",
                          "pass a recording_id or source name from `recordings.parquet` (see `gonogo-data status`)")
    if len(hits) > 1:
        raise ExportError(key, f"several recordings go by this name ({', '.join(hits)})", "pass the recording_id")
    return hits[0]


def is_export_mcap(path: Path) -> bool:
    try:
        with path.open("rb") as fh:
            return make_reader(fh).get_header().library.startswith("gonogo-data")
    except (McapError, OSError, ValueError, struct.error, EOFError):  # a short or foreign file is not ours
        return False


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _messages(sel: Selection, f: ExportFrame) -> dict[str, Any]:
    t = _stamp(f.stamp_ns)
    yaw = f.yaw_rad if math.isfinite(f.yaw_rad) else 0.0
    algo = "go" if f.auto_label == "positive" else "unlabeled"
    shown, colour = _SHOWN["go"] if algo == "go" else ("no label", _GREY)
    texts = [TextAnnotation(timestamp=t, position=Point2(x=4.0, y=14.0), text=f"Algorithm 1: {shown}",
                            font_size=11.0, text_color=colour, background_color=Color(r=0.0, g=0.0, b=0.0, a=0.6))]
    if f.hand_label is not None:
        shown, colour = _SHOWN[f.hand_label]
        texts.append(TextAnnotation(timestamp=t, position=Point2(x=4.0, y=28.0), text=f"{f.annotator}: {shown}",
                                    font_size=11.0, text_color=colour,
                                    background_color=Color(r=0.0, g=0.0, b=0.0, a=0.6)))
    return {
        "/gonogo/image": CompressedImage(timestamp=t, frame_id=f.lens, data=sel.image_bytes(f), format="png"),
        "/gonogo/annotations": ImageAnnotations(timestamp=t, texts=texts),
        "/gonogo/odometry": Odometry(
            timestamp=t, frame_id="odom", body_frame_id="base_link",
            pose=Pose(position=Vector3(x=f.x_m, y=f.y_m, z=0.0),
                      orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
            linear_velocity=Vector3(x=f.speed_mps, y=0.0, z=0.0)),
        "/gonogo/label/algorithm1": Log(timestamp=t, level=Log.INFO, message=algo, name="algorithm1"),
        "/gonogo/label/hand": Log(timestamp=t, level=Log.WARNING if f.hand_label == "no_go" else Log.INFO,
                                  message=f.hand_label or "none", name=f.annotator or ""),
    }


def write_mcap(layout: DatasetLayout, recording: str, out: Path, *, annotator: str | None = None) -> ExportReport:
    """Write one recording's frames, speed, pose and labels as an MCAP file (see the module docstring).

    Args:
        layout: the dataset.
        recording: a recording_id or source name (:func:`resolve_recording`).
        out: the ``.mcap`` file.
        annotator: whose hand labels (default: the primary annotator of the recording's split).

    Raises:
        ExportError: unknown or ambiguous recording, ``out`` in the way, or an image is missing.
    """
    rid = resolve_recording(layout, recording)
    sel = select_frames(layout, ExportOptions(include="all", annotator=annotator), recording_ids={rid})
    with staged_file(out, is_export_mcap, "gonogo-data mcap export") as fh, report_progress() as prog:
        bar = prog.add_task("export mcap", total=len(sel), info="")
        writer = Writer(fh)
        writer.start(profile="", library=LIBRARY)
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, cls in TOPICS.items():
            name = cls.DESCRIPTOR.full_name
            if name not in schemas:
                schemas[name] = writer.register_schema(name=name, encoding=SchemaEncoding.Protobuf,
                                                       data=file_descriptor_set(cls))
            channels[topic] = writer.register_channel(topic=topic, message_encoding=MessageEncoding.Protobuf,
                                                      schema_id=schemas[name],
                                                      metadata={"recording_id": rid})
        for seq, f in enumerate(sel.frames()):
            for topic, msg in _messages(sel, f).items():
                writer.add_message(channel_id=channels[topic], log_time=f.stamp_ns, publish_time=f.stamp_ns,
                                   sequence=seq, data=msg.SerializeToString(deterministic=True))
            prog.advance(bar)
        writer.finish()  # type: ignore[no-untyped-call]
        size = fh.tell()
    return ExportReport("mcap", out, len(sel), sel.counts, sel.left_out, sel.algorithm1, 1, size)
