"""The keys a label row and an exported file share, defined once: what :mod:`pipeline.labels.formats` and
:mod:`pipeline.labels.io` pass each other, and the file names the exports give frames (which the formats read back).

A reader yields one :class:`LabelRow` per row of the file; besides the columns of ``labels import`` it may set
:data:`PROBLEM_KEY` (refuse the row for that reason, :data:`VALUE_KEY` naming it), :data:`UNTAGGED_KEY` (an image
the file gives no label) and ``label_source`` :data:`PRELABEL_SOURCE` (an export's pre-label given back).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import PurePosixPath
from typing import Final, TypedDict

from pipeline.labels.store import FLIP_SUFFIX

#: A row whose ``label_source`` is this carries a label an export wrote from Algorithm 1 (a CVAT ``auto`` tag, an
#: ``imagefolder`` metadata row): while it still says GO on an auto-positive frame, it is not a person's label, and
#: and the annotator name ``algorithm1`` (an imagefolder row's) is never taken as a person: pass ``--annotator``.
PRELABEL_SOURCE: Final = "algorithm1"
#: Row keys a reader sets: ``_problem`` refuses the row for that reason (``_value`` names it); ``_untagged`` is an
#: image the file gives no label, worth a word only where Algorithm 1 had one.
PROBLEM_KEY: Final = "_problem"
VALUE_KEY: Final = "_value"
UNTAGGED_KEY: Final = "_untagged"
#: When a reader's row was made (Label Studio's ``updated_at``): readers return rows oldest first, so where one
#: annotator's rows disagree on a frame the newest wins, and the conflict is counted.
ORDER_KEY: Final = "_updated_at"


class LabelRow(TypedDict, total=False):
    """One row of a label file as a reader gives it (every value a string, as in a CSV)."""

    frame_id: str
    recording: str
    recording_id: str
    stamp_ns: str
    label: str
    annotator: str
    labeled_at: str
    label_source: str
    _problem: str
    _value: str
    _untagged: str
    _updated_at: str


def export_name(frame_id: str) -> str:
    """A frame id as a file-system-safe name: ``<recording_id>_<stamp_ns>_<lens>[_flip]`` (no ``:``)."""
    return frame_id.replace(":", "_")


@dataclass(frozen=True)
class FrameKey:
    """What an exported file name says about its frame."""

    recording_id: str
    stamp_ns: int
    lens: str
    flipped: bool

    @property
    def frame_id(self) -> str:
        return f"{self.recording_id}:{self.stamp_ns}:{self.lens}" + (FLIP_SUFFIX if self.flipped else "")


def parse_export_name(name: str) -> FrameKey | None:
    """The frame an exported image name (``export_name``, with or without folders and extension) stands for."""
    stem = PurePosixPath(name.replace("\\", "/")).name
    if "." in stem:
        stem = stem[: stem.rindex(".")]
    flipped = stem.endswith("_flip")
    if flipped:
        stem = stem[: -len("_flip")]
    parts = stem.rsplit("_", 2)
    if len(parts) != 3 or not parts[0] or not parts[2]:
        return None
    try:
        stamp = int(parts[1])
    except ValueError:
        return None
    return FrameKey(parts[0], stamp, parts[2], flipped)
