"""Log readers: ROS1 bags, ROS2 bags (sqlite3, MCAP), standalone MCAP, video + odometry.

The ingest engine uses four calls: :func:`discover_sources` (paths -> :class:`SourceSpec`), :func:`open_source`
(-> a :class:`~pipeline.readers.base.LogReader` context manager), :func:`decode_frame` (a
:class:`~pipeline.readers.base.RawFrame` -> RGB array) and :func:`recording_identity` (content-derived id).
Every failure is a :class:`pipeline.errors.SourceError` naming the file.
"""

from pipeline.readers.base import (
    CAMERA_TYPES,
    CMD_VEL_TYPES,
    CSV_ODOMETRY_TYPE,
    ODOMETRY_TYPES,
    VIDEO_TYPE,
    LogReader,
    MotionSeries,
    RawFrame,
    TopicInfo,
)
from pipeline.readers.decode import SUPPORTED_ENCODINGS, decode_frame
from pipeline.readers.errors import CorruptImageError
from pipeline.readers.identity import RecordingIdentity, recording_identity
from pipeline.readers.odometry_columns import DEFAULT_COLUMNS, parse_columns
from pipeline.readers.odometry_csv import read_odometry_csv
from pipeline.readers.sources import SourceSpec, discover_sources, open_source

__all__ = [
    "CAMERA_TYPES",
    "CMD_VEL_TYPES",
    "CSV_ODOMETRY_TYPE",
    "DEFAULT_COLUMNS",
    "ODOMETRY_TYPES",
    "SUPPORTED_ENCODINGS",
    "VIDEO_TYPE",
    "CorruptImageError",
    "LogReader",
    "MotionSeries",
    "RawFrame",
    "RecordingIdentity",
    "SourceSpec",
    "TopicInfo",
    "decode_frame",
    "discover_sources",
    "open_source",
    "parse_columns",
    "read_odometry_csv",
    "recording_identity",
]
