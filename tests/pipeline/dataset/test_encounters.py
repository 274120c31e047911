"""The NO GO encounter rule (pipeline.dataset.encounters)."""

from __future__ import annotations

import pyarrow as pa
import pytest

from pipeline.dataset.encounters import no_go_encounters
from pipeline.errors import DatasetError


def _frames(recording: str, labels: str) -> list[dict[str, object]]:
    """One recording's frames from a string: ``p`` an auto-positive, anything else unlabelled; each frame also
    has its flipped twin."""
    rows: list[dict[str, object]] = []
    for i, c in enumerate(labels):
        for suffix in ("", ":flip"):
            rows.append({"frame_id": f"{recording}:{i}:front{suffix}", "recording_id": recording, "sample_index": i,
                         "auto_label": "positive" if c == "p" else "unlabeled"})
    return rows


def _table(*rows: list[dict[str, object]]) -> pa.Table:
    return pa.Table.from_pylist([r for rs in rows for r in rs])


def _ids(recording: str, *slots: int, flip: bool = False) -> list[str]:
    return [f"{recording}:{s}:front{':flip' if flip else ''}" for s in slots]


def test_an_auto_positive_between_two_no_go_frames_starts_a_new_encounter() -> None:
    frames = _table(_frames("r", "pp..pp..pp"))
    assert no_go_encounters(frames, _ids("r", 2, 3, 6, 7)) == 2


def test_frames_between_that_are_not_auto_positives_do_not_split_an_encounter() -> None:
    # the robot stands, turns and stands again without driving on: one meeting
    frames = _table(_frames("r", "pp......pp"))
    assert no_go_encounters(frames, _ids("r", 2, 5, 7)) == 1


def test_flipped_twins_count_with_their_frame() -> None:
    frames = _table(_frames("r", "pp..pp..pp"))
    both = _ids("r", 2, 3, 6, 7) + _ids("r", 2, 3, 6, 7, flip=True)
    assert no_go_encounters(frames, both) == 2
    assert no_go_encounters(frames, _ids("r", 2, 7, flip=True)) == 2


def test_encounters_are_counted_per_recording() -> None:
    frames = _table(_frames("a", "..pp"), _frames("b", "pp.."))
    # the same sample indices in two recordings are two meetings, whatever lies between them in the other
    assert no_go_encounters(frames, _ids("a", 0, 1) + _ids("b", 2, 3)) == 2


def test_no_no_go_frame_is_no_encounter() -> None:
    assert no_go_encounters(_table(_frames("r", "pp")), []) == 0


def test_an_id_outside_the_frames_table_is_refused() -> None:
    with pytest.raises(DatasetError, match="not in the frames table"):
        no_go_encounters(_table(_frames("r", "pp..")), ["other:3:front"])
