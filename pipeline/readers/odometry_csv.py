"""Odometry CSV files as a :class:`~pipeline.readers.base.MotionSeries` (a video's motion; ``--odometry-columns``).

Line by line:

- Blank lines are skipped. The first line that does not start with ``#`` is the header when any of its fields is
  not a number, else it is the first data row.
- A ``#`` line is a comment, with one exception (the ``#`` header rule): when the first line without ``#`` is a
  data row, the **last** ``#`` line before it is the header if, with the ``#`` removed, it splits at commas into
  exactly as many fields as that data row and every field is a name (a letter, ``_`` or ``%`` first, then letters,
  digits or ``_ . % / : -``, optionally followed by a unit in brackets), e.g. ``#sec,nsec,vx [m/s]``. Free text
  (``# recorded on the lab robot, 2023``), a name list of another width, or a commented header followed by more
  ``#`` lines are comments; a file whose rows start at once has no header and maps columns by 0-based position
  (``vx=2``). ``#`` lines among the rows are comments too.
- Names are matched exactly, then ignoring case, spaces and a unit in brackets (``vx [m/s]`` matches ``vx``), and
  a default name also with a unit suffix of its role (``t_ms`` matches ``t``, ``yaw_deg`` matches ``yaw``).
- Roles: ``time`` (or ``sec`` + ``nsec``), ``vx``, ``x``, ``y``, ``yaw``; at least ``vx`` or ``x`` + ``y``.
  The default mapping is ``time=time,vx=vx,x=x,y=y,yaw=yaw``; when the file has no ``time`` column but has
  ``sec`` and ``nsec``, those are used; ``stamp``/``timestamp``/``t``/``time_s``/``time_ns`` are accepted for time.
- Units: a unit in brackets or parentheses after a column's name (``vx [km/h]``, ``t (ms)``, ``yaw [deg]``), else
  a unit suffix after the last ``_`` (``t_ms``, ``yaw_deg``, ``x_mm``; only a unit known for that role counts), is
  converted to SI: time ``s ms us ns``; ``vx`` ``m/s km/h kph mph mm/s cm/s ft/s kn``; ``x``/``y`` ``m mm cm km ft
  in``; ``yaw`` ``rad deg``; ``sec`` must be in ``s`` and ``nsec`` in ``ns``. A unit not known for its role is
  refused (naming the column and the unit), never ignored. No unit means m/s, m and rad.
- Time unit of a ``time`` column, in order: ``time_unit=s|ms|us|ns`` in the mapping (it must agree with a unit in
  the header); the header's unit; else **inferred** and stated in :attr:`MotionSeries.warnings`:

  * an **epoch clock** by magnitude: the median time is a date in 2000-2100 in exactly one unit (about 1.7e9 s,
    1.7e12 ms, 1.7e15 us or 1.7e18 ns), and the median step must give a plausible rate in that unit;
  * otherwise (a clock starting near 0, or since boot) by the **median step**: the unit in which it gives a
    plausible motion rate, 1-1000 Hz with 10 % slack (0.9-1100 Hz).

  It is refused as ambiguous when the step fits two units (a step within 10 % of 1, 1000 or 1e6: 1 Hz in one unit,
  1 kHz in the next, e.g. integer times 1 apart), when it fits none, and when the magnitude says epoch but the step
  does not fit that unit. ``sec`` + ``nsec`` (nsec may be zero-padded text) are always exact integers.

This module reads the lines and finds the header; which column holds each role is in
:mod:`pipeline.readers.odometry_columns`, the units in :mod:`pipeline.readers.odometry_units`, the rows to a series in
:mod:`pipeline.readers.odometry_rows`.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

from pipeline.errors import SourceError
from pipeline.readers.base import MotionSeries
from pipeline.readers.odometry_columns import HEADER_NAME, parse_columns, resolve_columns
from pipeline.readers.odometry_rows import rows_to_series


def read_odometry_csv(path: Path, columns: str | Mapping[str, str] | None = None) -> MotionSeries:
    """Read an odometry CSV into a :class:`MotionSeries` (``msgtype`` :data:`CSV_ODOMETRY_TYPE`).

    ``log_time_ns`` and ``header_stamp_ns`` both hold the CSV time in ns; missing roles are NaN; values are in SI
    units (m/s, m, rad). ``time_unit`` is the time column's unit; an inferred one is also stated in ``warnings``.

    Raises:
        SourceError: Unreadable file, missing columns, an unknown or ambiguous unit, or a bad value (its line number
            is named).
    """
    mapping = parse_columns(columns)
    try:
        fh = path.open(newline="", encoding="utf-8-sig")
    except OSError as err:
        raise SourceError(path, f"cannot open the odometry CSV ({err.strerror})", "check the path") from err
    hashes: list[str] = []  # the '#' lines before the first other line
    first: list[str] | None = None
    first_line = 0
    data_rows: list[list[str]] = []
    line_nos: list[int] = []
    try:
        with fh:
            for lineno, line in enumerate(fh, start=1):
                text = line.strip()
                if not text:
                    continue
                if text.startswith("#"):
                    if first is None:
                        hashes.append(text[1:].strip())
                    continue
                row = _split(line)
                if _is_blank(row):
                    continue
                if first is None:
                    first, first_line = [c.strip() for c in row], lineno
                    continue
                data_rows.append(row)
                line_nos.append(lineno)
    except (OSError, UnicodeDecodeError) as err:
        raise SourceError(path, f"cannot read the odometry CSV ({err})", "check that it is a UTF-8 text file") from err
    if first is None:
        what = f"holds only {len(hashes)} '#' comment line(s)" if hashes else "is empty"
        raise SourceError(path, f"the odometry CSV {what}", "write a header line and one row per odometry sample")
    first_is_data = all(_is_number(c) or not c for c in first)
    names: list[str]
    headerless = False
    if not first_is_data:
        names = first
    else:
        data_rows.insert(0, first)
        line_nos.insert(0, first_line)
        candidate = _split(hashes[-1]) if hashes else []
        candidate = [c.strip() for c in candidate]
        if len(candidate) == len(first) and all(HEADER_NAME.fullmatch(c) for c in candidate):
            names = candidate
        else:
            names, headerless = [f"{i}" for i in range(len(first))], True
    idx = resolve_columns(path, names, mapping, headerless, bool(hashes))
    return rows_to_series(path, idx, names, headerless, data_rows, line_nos, mapping.get("time_unit"))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True



def _is_blank(row: list[str]) -> bool:
    return not any(c.strip() for c in row)



def _split(line: str) -> list[str]:
    return next(csv.reader([line]), [])
