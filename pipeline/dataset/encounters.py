"""NO GO encounters: how many separate meetings with an obstacle a set's NO GO frames come from.

A robot that meets an obstacle records it in a run of frames: it slows, stands, turns away. Those frames are one
piece of evidence about the model, not many. A held-out building's figure from a one-minute recording often rests
on two such meetings, so whether one of them is called right moves the building's accuracy by 0.2 or more
(docs/crossval.md). :func:`no_go_encounters` is the one rule that counts them, per recording, over the sampled
sequence in ``sample_index`` order:

* an **encounter** is a maximal stretch of one recording that holds NO GO frames of the set and no Algorithm 1
  positive (``auto_label == "positive"``): it ends where the robot drives on freely (v > v_th over the
  algorithm's window);
* so two NO GO frames are one encounter when no auto-positive lies between them, whatever the frames between
  them are (unlabelled, near-duplicates, or NO GO frames outside the set), and a flipped twin counts with its
  frame.

No label beyond the set's own is read, and nothing in the rule depends on the model.
"""

from __future__ import annotations

import bisect
import itertools
from collections import defaultdict
from collections.abc import Collection, Mapping

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.errors import DatasetError

FRAME_COLUMNS = ("frame_id", "recording_id", "sample_index", "auto_label")  # what the rule reads of ``frames``


def no_go_encounters(frames: pa.Table, no_go_ids: Collection[str]) -> int:
    """How many encounters the frames ``no_go_ids`` come from (see the module docstring).

    Args:
        frames: the ``frames`` rows of every recording the ids come from (at least :data:`FRAME_COLUMNS`); the
            auto-positives between the NO GO frames must be among them.
        no_go_ids: the set's NO GO frame ids (flipped twins included or not: they count with their frame).

    Raises:
        DatasetError: an id that is not a row of ``frames``.
    """
    return encounters_by_group(frames, {"": no_go_ids})[""]


def encounters_by_group(frames: pa.Table, groups: Mapping[str, Collection[str]]) -> dict[str, int]:
    """:func:`no_go_encounters` of each group of NO GO ids (a building's, say), reading ``frames`` once.

    Raises:
        DatasetError: an id that is not a row of ``frames``.
    """
    if not any(groups.values()):
        return dict.fromkeys(groups, 0)
    ids = frames.column("frame_id").to_pylist()
    recs = frames.column("recording_id").to_pylist()
    slots = frames.column("sample_index").to_pylist()
    where = {f: (str(r), int(s)) for f, r, s in zip(ids, recs, slots, strict=True)}
    missing = [f for g in groups.values() for f in g if f not in where]
    if missing:
        raise DatasetError(missing[0], f"{len(missing)} NO GO frame id(s) are not in the frames table",
                           "pass the frames of every recording the set's frames come from")
    positive = frames.filter(pc.equal(frames.column("auto_label"), "positive"))
    drives: dict[str, list[int]] = defaultdict(list)
    for r, s in zip(positive.column("recording_id").to_pylist(), positive.column("sample_index").to_pylist(),
                    strict=True):
        drives[str(r)].append(int(s))
    free = {r: sorted(v) for r, v in drives.items()}
    return {name: _count(group, where, free) for name, group in groups.items()}


def _count(no_go_ids: Collection[str], where: Mapping[str, tuple[str, int]],
           free: Mapping[str, list[int]]) -> int:
    no_go: dict[str, set[int]] = defaultdict(set)
    for f in no_go_ids:
        r, s = where[f]
        no_go[r].add(s)
    count = 0
    for r, marks in no_go.items():
        drive = free.get(r, [])
        count += 1
        for a, b in itertools.pairwise(sorted(marks)):
            # a new encounter where an auto-positive lies strictly between a and b
            if bisect.bisect_right(drive, a) < bisect.bisect_left(drive, b):
                count += 1
    return count
