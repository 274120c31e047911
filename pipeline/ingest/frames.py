"""The frames table of one recording: its sampled frames with speed, pose and Algorithm 1's label.

:func:`frames_table` puts the motion on the recording's clock, builds the speed/pose track, takes speed and pose
at each frame's time, runs Algorithm 1 over the slots, groups near-duplicate views
(:mod:`pipeline.dataset.near_duplicates`), and writes two rows per frame (as is and flipped). A frame's
id is ``<recording_id>:<stamp>:<lens>[:flip]``; it depends only on those, so hand labels survive a re-ingest.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa

from pipeline.dataset.images import load_frame_image
from pipeline.dataset.near_duplicates import near_duplicate_groups
from pipeline.ingest.algorithm1 import POSITIVE, UNLABELED, auto_labels, gap_broken
from pipeline.ingest.params import IngestParams, Report
from pipeline.ingest.poses import LocalisationInput, MapPoses, map_poses
from pipeline.ingest.speed import build_track, motion_at
from pipeline.ingest.stream import Sample
from pipeline.ingest.timebase import TimeBase, motion_times
from pipeline.readers.base import CSV_ODOMETRY_TYPE, MotionSeries
from schemas.layout import DatasetLayout
from schemas.tables import FRAMES


class FramesTable(NamedTuple):
    """A recording's frames table, its count of auto positives and the speed source its track used."""

    table: pa.Table
    positives: int
    speed_source: str
    poses: MapPoses


def frames_table(layout: DatasetLayout, params: IngestParams, rid: str, building: str, good: Sequence[Sample],
                 n_slots: int, motion: MotionSeries, base: TimeBase, lens: str, warn: Report,
                 localisation: LocalisationInput | None = None) -> FramesTable:
    """The frames table of the decoded samples ``good`` of recording ``rid`` (``n_slots``: the sampled sequence's
    length, gaps included), labelled from ``motion`` on the time base ``base``, with map-frame poses from
    ``localisation`` (None: odometry only, see :mod:`pipeline.ingest.poses`)."""
    p = params
    stamps = np.array([s.stamp_ns for s in good], np.int64)
    mclock = motion_times(motion.log_time_ns, motion.header_stamp_ns, base)
    if mclock.out_of_order:
        warn(f"{mclock.out_of_order} motion messages were out of order on the {base.kind} clock; sorted")
    is_csv = motion.msgtype == CSV_ODOMETRY_TYPE
    track = build_track(motion, mclock.t_ns, mclock.order, csv=is_csv, max_gap_s=p.max_odom_gap_s,
                        reverse=lens == "back")
    for w in track.warnings:
        warn(w)
    fm = motion_at(track, stamps)
    mp = map_poses(localisation, track, base, stamps, fm, p.max_pose_gap_s)
    for w in mp.warnings:
        warn(w)
    slots = np.array([s.slot for s in good], np.int64)
    pos = auto_labels(slots, fm.speed, v_th=p.v_th, past=p.past, future=p.future, n_slots=n_slots)
    broken = gap_broken(slots, fm.speed, v_th=p.v_th, past=p.past, future=p.future, n_slots=n_slots)
    if broken:
        warn(f"{broken} frames whose Algorithm 1 window is all fast stay unlabeled because the window "
             "holds a sampling gap (a sample without a camera frame: dropped or undecodable frames)")
    n = len(good)
    groups = near_duplicate_groups(slots, fm.speed, lambda k: load_frame_image(layout, good[k].relpath))
    cols: dict[str, list[Any]] = {name: [] for name in FRAMES.names}
    for k, s in enumerate(good):
        speed = float(fm.speed[k])
        base_id = f"{rid}:{s.id_ns}:{lens}"
        for flipped in (False, True):
            cols["frame_id"].append(base_id + (":flip" if flipped else ""))
            cols["recording_id"].append(rid)
            cols["building"].append(building)
            cols["sample_index"].append(s.slot)
            cols["stamp_ns"].append(s.stamp_ns)
            cols["log_time_ns"].append(s.log_time_ns)
            cols["source_index"].append(s.index)
            cols["lens"].append(lens)
            cols["flipped"].append(flipped)
            cols["image_path"].append(s.relpath)
            cols["speed_mps"].append(speed)
            cols["speed_source"].append(track.source if np.isfinite(speed) else None)
            cols["x_m"].append(float(fm.x[k]))
            cols["y_m"].append(float(fm.y[k]))
            cols["yaw_rad"].append(float(fm.yaw[k]))
            cols["auto_label"].append(POSITIVE if pos[k] else UNLABELED)
            cols["map_x_m"].append(float(mp.x[k]))
            cols["map_y_m"].append(float(mp.y[k]))
            cols["map_yaw_rad"].append(float(mp.yaw[k]))
            cols["map_std_m"].append(float(mp.std_m[k]) if mp.std_m is not None else float("nan"))
            cols["view_group"].append(int(groups[k]))
    table = FRAMES.from_columns(cols, layout.frames_part(rid)) if n else FRAMES.empty()
    return FramesTable(table, int(pos.sum()), track.source, mp)


def id_stamp(frame_id: str) -> int:
    """The stamp inside a frame id ``<recording_id>:<stamp>:<lens>[:flip]``."""
    return int(frame_id.split(":")[1])
