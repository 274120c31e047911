# ruff: noqa: F811  (pytest fixtures imported from fixtures are parameters here)
"""The mcap export, read back with the `mcap` reader; every message decoded with the foxglove protobuf classes and,
independently, with classes built from the schema the file itself carries."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Odometry_pb2 import Odometry
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from pipeline.dataset.manifest import read_recordings
from pipeline.errors import ExportError
from pipeline.export.run import FormatOptions, export_dataset
from pipeline.export.select import ExportOptions, select_frames
from tests.pipeline.export.fixtures import Labelled, labelled, labelled_template  # noqa: F401

CLASSES: dict[str, Any] = {c.DESCRIPTOR.full_name: c for c in (CompressedImage, ImageAnnotations, Log, Odometry)}


def _from_schema(data: bytes, name: str) -> Any:
    """A message class built only from an MCAP schema record (a FileDescriptorSet)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def test_mcap_export_decodes_message_by_message(labelled_template: Labelled, tmp_path: Path) -> None:
    t = labelled_template
    rec = read_recordings(t.ds.layout).to_pylist()[0]
    out = tmp_path / "rec.mcap"
    report = export_dataset(t.ds.layout, "mcap", out, ExportOptions(),
                            FormatOptions(recording=f"{rec['building']}/{rec['name']}"))
    frames = {f.stamp_ns: f for f in select_frames(t.ds.layout, ExportOptions(include="all"),
                                                   recording_ids={rec["recording_id"]}).frames()}
    assert report.frames == len(frames) == rec["frames"]
    with out.open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().library.startswith("gonogo-data")
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 5 * len(frames)
        seen: Counter[str] = Counter()
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            msg = CLASSES[schema.name].FromString(message.data)
            again = _from_schema(schema.data, schema.name).FromString(message.data)
            assert again.SerializeToString(deterministic=True) == msg.SerializeToString(deterministic=True)
            f = frames[message.log_time]
            assert msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == f.stamp_ns
            seen[channel.topic] += 1
            if channel.topic == "/gonogo/image":
                assert msg.format == "png" and msg.data == t.ds.layout.resolve(f.image_path).read_bytes()
            elif channel.topic == "/gonogo/odometry":
                assert msg.linear_velocity.x == pytest.approx(f.speed_mps) and msg.pose.position.x == f.x_m
                assert math.isclose(2 * math.atan2(msg.pose.orientation.z, msg.pose.orientation.w), f.yaw_rad,
                                    abs_tol=1e-9)
            elif channel.topic == "/gonogo/label/algorithm1":
                assert msg.message == ("go" if f.auto_label == "positive" else "unlabeled")
            elif channel.topic == "/gonogo/label/hand":
                assert msg.message == (t.hand.get(f.frame_id) or "none")
                assert msg.name == ("ann" if f.frame_id in t.hand else "")
            else:
                texts = [x.text for x in msg.texts]
                assert texts[0].startswith("Algorithm 1: ") and len(texts) == 1 + (f.frame_id in t.hand)
    assert set(seen.values()) == {len(frames)} and len(seen) == 5
    again_out = tmp_path / "again.mcap"
    export_dataset(t.ds.layout, "mcap", again_out, ExportOptions(), FormatOptions(recording=rec["recording_id"]))
    assert again_out.read_bytes() == out.read_bytes()  # reproducible


def test_mcap_export_options_are_checked(labelled_template: Labelled, tmp_path: Path) -> None:
    layout = labelled_template.ds.layout
    with pytest.raises(ExportError, match="an MCAP export holds one recording; pass --recording ID"):
        export_dataset(layout, "mcap", tmp_path / "a.mcap", ExportOptions())
    with pytest.raises(ExportError, match="several recordings go by this name"):
        export_dataset(layout, "mcap", tmp_path / "a.mcap", ExportOptions(), FormatOptions(recording="rec0.bag"))
    with pytest.raises(ExportError, match="no recording of the dataset has this id or name"):
        export_dataset(layout, "mcap", tmp_path / "a.mcap", ExportOptions(), FormatOptions(recording="nope"))
    with pytest.raises(ExportError, match="leave out --split, --include and --flipped"):
        export_dataset(layout, "mcap", tmp_path / "a.mcap", ExportOptions(flipped=True),
                       FormatOptions(recording="alpha/rec0.bag"))
    assert not list(tmp_path.iterdir())
