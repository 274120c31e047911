"""An odometry CSV's data rows to a :class:`~pipeline.readers.base.MotionSeries`: widths, SI values, ns stamps.

The values are converted to SI by their header units and the stamps read in the stated or inferred time unit
(:mod:`pipeline.readers.odometry_units`); every bad value is refused with its line number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pipeline.errors import SourceError
from pipeline.readers.base import CSV_ODOMETRY_TYPE, MotionSeries
from pipeline.readers.odometry_units import (
    TIME_SCALE_NS,
    TIME_UNITS,
    decimal_ns,
    header_unit,
    how_to_state_unit,
    infer_time_unit,
    si_factor,
    stated_time_unit,
)


@dataclass(frozen=True)
class _Rows:
    """The data rows of an odometry CSV with what names them: the column of each role and the header."""

    path: Path
    idx: dict[str, int]
    names: list[str]
    headerless: bool
    rows: list[list[str]]
    line_nos: list[int]

    def bad(self, k: int, role: str, text: str) -> SourceError:
        return SourceError(
            self.path, f"line {self.line_nos[k]}: {role} value {text!r} is not a number", "fix or remove that line"
        )

    def unit_of(self, role: str) -> str | None:
        return None if self.headerless else header_unit(self.names[self.idx[role]], role)



def rows_to_series(
    path: Path,
    idx: dict[str, int],
    names: list[str],
    headerless: bool,
    rows: list[list[str]],
    line_nos: list[int],
    explicit_unit: str | None,
) -> MotionSeries:
    """The rows as a motion series: widths checked, the motion columns in SI units, the stamps in ns, sorted."""
    if not rows:
        raise SourceError(path, "the odometry CSV has a header but no rows", "record some odometry")
    tab = _Rows(path, idx, names, headerless, rows, line_nos)
    _check_widths(tab)
    floats = _motion_columns(tab)
    warnings: list[str] = []
    if "sec" in idx:
        t, unit = _sec_nsec_stamps(tab), "s+ns"
    else:
        t, unit = _time_stamps(tab, explicit_unit, warnings)
    n = len(rows)
    nan = np.full(n, np.nan)
    order = np.argsort(t, kind="stable")
    if not np.any(np.diff(t) < 0):
        order = np.arange(n)

    def field(role: str) -> npt.NDArray[np.float64]:
        return floats[role][order] if role in floats else nan.copy()

    return MotionSeries(
        topic=path.name,
        msgtype=CSV_ODOMETRY_TYPE,
        log_time_ns=t[order],
        header_stamp_ns=t[order].copy(),
        vx=field("vx"),
        x=field("x"),
        y=field("y"),
        yaw=field("yaw"),
        time_unit=unit,
        warnings=tuple(warnings),
    )



def _check_widths(tab: _Rows) -> None:
    width = max(tab.idx.values()) + 1
    for k, row in enumerate(tab.rows):
        if len(row) < width:
            raise SourceError(
                tab.path, f"line {tab.line_nos[k]} has {len(row)} fields, expected {width}", "fix or remove that line"
            )



def _motion_columns(tab: _Rows) -> dict[str, npt.NDArray[np.float64]]:
    """``vx``, ``x``, ``y``, ``yaw`` (those mapped) as floats in SI units; an empty field is NaN."""
    floats: dict[str, npt.NDArray[np.float64]] = {}
    for role in ("vx", "x", "y", "yaw"):
        if role not in tab.idx:
            continue
        factor = si_factor(tab.path, role, tab.names[tab.idx[role]], tab.unit_of(role))
        out = np.empty(len(tab.rows), np.float64)
        c = tab.idx[role]
        for k, row in enumerate(tab.rows):
            text = row[c].strip()
            try:
                out[k] = float(text) if text else math.nan
            except ValueError as err:
                raise tab.bad(k, role, text) from err
        floats[role] = out * factor if factor != 1.0 else out
    return floats



def _sec_nsec_stamps(tab: _Rows) -> npt.NDArray[np.int64]:
    """Stamps (ns) from a ``sec`` and an ``nsec`` column, whose units must be s and ns where stated."""
    for role, want in (("sec", "s"), ("nsec", "ns")):
        u = tab.unit_of(role)
        if u is not None and TIME_UNITS.get(u) != want:
            raise SourceError(
                tab.path,
                f"column {tab.names[tab.idx[role]]!r} ({role}) has the unit {u!r}; {role} must be in {want}",
                "map a single time column with --odometry-columns time=COLUMN instead",
            )
    t = np.empty(len(tab.rows), np.int64)
    for k, row in enumerate(tab.rows):
        try:
            t[k] = int(row[tab.idx["sec"]].strip()) * 1_000_000_000 + int(row[tab.idx["nsec"]].strip())
        except (ValueError, IndexError) as err:
            raise tab.bad(k, "sec/nsec", ",".join(row)) from err
    return t



def _time_stamps(tab: _Rows, explicit_unit: str | None, warnings: list[str]) -> tuple[npt.NDArray[np.int64], str]:
    """Stamps (ns) from one time column in the stated unit, else the inferred one (with a warning saying so);
    decimal text is converted exactly."""
    name = tab.names[tab.idx["time"]]
    texts = [row[tab.idx["time"]].strip() for row in tab.rows]
    stated = stated_time_unit(tab.path, name, tab.unit_of("time"), explicit_unit)
    if stated is None:
        vals = np.empty(len(texts), np.float64)
        for k, s in enumerate(texts):
            try:
                vals[k] = float(s)
            except ValueError as err:
                raise tab.bad(k, "time", s) from err
            if not math.isfinite(vals[k]):
                raise tab.bad(k, "time", s)
        unit, why = infer_time_unit(tab.path, name, vals)
        warnings.append(f"odometry CSV time unit: {unit} ({why}); if that is wrong, {how_to_state_unit(name)}")
    else:
        unit = stated
    scale = TIME_SCALE_NS[unit]
    t = np.empty(len(texts), np.int64)
    for k, s in enumerate(texts):
        exact = decimal_ns(s, scale)
        if exact is not None:
            t[k] = exact
            continue
        try:
            t[k] = round(float(s) * scale)
        except (ValueError, OverflowError) as err:
            raise tab.bad(k, "time", s) from err
    return t, unit
