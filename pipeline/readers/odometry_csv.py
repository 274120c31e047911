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
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pipeline.errors import SourceError
from pipeline.readers.base import CSV_ODOMETRY_TYPE, MotionSeries

DEFAULT_COLUMNS: dict[str, str] = {"time": "time", "vx": "vx", "x": "x", "y": "y", "yaw": "yaw"}
ROLES = ("time", "sec", "nsec", "vx", "x", "y", "yaw", "time_unit")
_TIME_ALIASES = ("time", "stamp", "timestamp", "t", "time_s", "time_ns")
_UNITS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}
_UNIT_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}

#: A plausible motion rate for inferring a CSV time unit (Hz), and the slack at either end.
RATE_HZ = (1.0, 1000.0)
RATE_SLACK = 0.1
#: Epoch clocks: times between 2000-01-01 and 2100-01-01 (seconds since 1970).
EPOCH_S = (946_684_800.0, 4_102_444_800.0)

#: Header units per role kind, to the SI unit (time: the unit's name; the rest: a factor).
TIME_UNITS: dict[str, str] = {
    **dict.fromkeys(("s", "sec", "secs", "second", "seconds"), "s"),
    **dict.fromkeys(("ms", "msec", "msecs", "millisecond", "milliseconds"), "ms"),
    **dict.fromkeys(("us", "usec", "usecs", "microsecond", "microseconds"), "us"),
    **dict.fromkeys(("ns", "nsec", "nsecs", "nanosecond", "nanoseconds"), "ns"),
}
SPEED_UNITS: dict[str, float] = {
    **dict.fromkeys(("m/s", "mps", "m/sec", "ms-1", "m.s-1", "ms^-1", "m*s^-1"), 1.0),
    **dict.fromkeys(("km/h", "kmh", "kph", "km/hr", "kmph"), 1 / 3.6),
    **dict.fromkeys(("mph", "mi/h"), 0.44704),
    "mm/s": 1e-3,
    "cm/s": 1e-2,
    "ft/s": 0.3048,
    **dict.fromkeys(("kn", "kt", "knot", "knots"), 1852 / 3600),
}
LENGTH_UNITS: dict[str, float] = {
    **dict.fromkeys(("m", "meter", "meters", "metre", "metres"), 1.0),
    "mm": 1e-3,
    "cm": 1e-2,
    "km": 1e3,
    **dict.fromkeys(("ft", "feet"), 0.3048),
    **dict.fromkeys(("in", "inch", "inches"), 0.0254),
}
ANGLE_UNITS: dict[str, float] = {
    **dict.fromkeys(("rad", "radian", "radians"), 1.0),
    **dict.fromkeys(("deg", "degree", "degrees", "°"), math.pi / 180),
}
_KIND = {"vx": ("speed", SPEED_UNITS), "x": ("length", LENGTH_UNITS), "y": ("length", LENGTH_UNITS),
         "yaw": ("angle", ANGLE_UNITS)}
_UNIT_HINT = {"speed": "m/s, km/h, mph, mm/s, cm/s, ft/s or kn", "length": "m, mm, cm, km, ft or in",
              "angle": "rad or deg", "time": "s, ms, us or ns"}

#: Units that are read in brackets only, never as a name suffix (``x_in`` is more likely a name than inches).
_NO_SUFFIX = frozenset({"in", "inch", "inches", "kt", "kn"})
_NAME = re.compile(r"[A-Za-z_%][\w.%/:-]*(\s*[\[(][^\])]*[\])])?")
_BRACKET_UNIT = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


def parse_columns(spec: str | Mapping[str, str] | None) -> dict[str, str]:
    """Parse ``time=...,vx=...`` (or a mapping) into role -> column; unknown roles are an error.

    Raises:
        SourceError: An unknown role or a malformed item.
    """
    if spec is None:
        return {}
    items: dict[str, str] = {}
    if isinstance(spec, str):
        for part in (p.strip() for p in spec.split(",")):
            if not part:
                continue
            if "=" not in part:
                raise SourceError("--odometry-columns", f"{part!r} is not ROLE=COLUMN", "write e.g. time=stamp,vx=v")
            k, v = part.split("=", 1)
            items[k.strip()] = v.strip()
    else:
        items = {str(k).strip(): str(v).strip() for k, v in spec.items()}
    bad = [k for k in items if k not in ROLES]
    if bad:
        raise SourceError("--odometry-columns", f"unknown role(s) {', '.join(bad)}", f"roles are {', '.join(ROLES)}")
    if "time_unit" in items and items["time_unit"] not in _UNITS:
        raise SourceError("--odometry-columns", f"time_unit {items['time_unit']!r}", "use s, ms, us or ns")
    return items


def _norm(name: str) -> str:
    return re.sub(r"\s+", "", re.sub(r"\[.*?\]|\(.*?\)", "", name)).lower()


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


def _unit_key(text: str) -> str:
    return re.sub(r"\s+", "", text).lower().replace("µ", "u").replace("μ", "u")


def header_unit(name: str, role: str) -> str | None:
    """The unit written in a column name for ``role``: in brackets (``vx [km/h]``) or as a known ``_`` suffix.

    Returns the unit text as written (normalised: lower case, no spaces), or None when the name states none.
    """
    m = _BRACKET_UNIT.match(name.strip())
    if m is not None and m.group(1):
        return _unit_key(m.group(2))
    if "_" not in name:
        return None
    suffix = _unit_key(name.rsplit("_", 1)[1])
    if role in ("time", "sec", "nsec"):
        return suffix if suffix in TIME_UNITS else None
    if role in _KIND and suffix not in _NO_SUFFIX:
        return suffix if suffix in _KIND[role][1] else None
    return None


_DECIMAL = re.compile(r"([+-]?)(\d+)(?:\.(\d*))?")


def _decimal_ns(text: str, scale: float) -> int | None:
    """A plain decimal time in ``scale`` ns units, exactly (no float rounding); None for other notations."""
    m = _DECIMAL.fullmatch(text)
    if m is None:
        return None
    digits = {1e9: 9, 1e6: 6, 1e3: 3, 1.0: 0}[scale]
    frac = (m.group(3) or "").ljust(digits, "0")
    whole, rest = frac[:digits], frac[digits:]
    value = int(m.group(2)) * int(scale) + (int(whole) if whole else 0)
    if rest and rest[0] >= "5":
        value += 1  # round half up on the first dropped digit
    return -value if m.group(1) == "-" else value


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
        if len(candidate) == len(first) and all(_NAME.fullmatch(c) for c in candidate):
            names = candidate
        else:
            names, headerless = [f"{i}" for i in range(len(first))], True
    idx = _resolve(path, names, mapping, headerless, bool(hashes))
    return _to_series(path, idx, names, headerless, data_rows, line_nos, mapping.get("time_unit"))


def _resolve(path: Path, names: list[str], mapping: dict[str, str], headerless: bool,
             had_hash: bool = False) -> dict[str, int]:
    exact = {n: i for i, n in enumerate(names)}
    loose: dict[str, int] = {}
    for i, n in enumerate(names):
        loose.setdefault(_norm(n), i)

    def find(col: str, role: str | None = None) -> int | None:
        if col in exact:
            return exact[col]
        at = loose.get(_norm(col))
        if at is None and role is not None:  # a default name with a unit suffix: t_ms, yaw_deg, x_mm
            stems = [i for i, n in enumerate(names) if header_unit(n, role) is not None and "_" in n
                     and _norm(n).rsplit("_", 1)[0] == _norm(col)]
            at = stems[0] if stems else None
        return at

    no_header = ""
    if headerless:
        no_header = " (the file has no header line"
        if had_hash:
            no_header += ": a '#' line is the header only when it is the last '#' line before the first row and " \
                         "holds one name per column"
        no_header += ")"
    out: dict[str, int] = {}
    for role, col in mapping.items():
        if role == "time_unit":
            continue
        found = find(col)
        if found is None:
            hint = "map columns by position (vx=2)" if headerless else f"the header has: {', '.join(names)}"
            raise SourceError(path, f"column {col!r} (for {role}) is not in the CSV{no_header}", hint)
        out[role] = found
    explicit_time = "time" in out or "sec" in out
    for role, col in DEFAULT_COLUMNS.items():
        if role in out or role in mapping:
            continue
        if role == "time":
            if explicit_time:
                continue
            sec, nsec = find("sec"), find("nsec")
            if sec is not None and nsec is not None and find("time") is None:
                out["sec"], out["nsec"] = sec, nsec
                continue
            for alias in _TIME_ALIASES:
                at = find(alias, "time")
                if at is not None:
                    out["time"] = at
                    break
            continue
        at = find(col, role)
        if at is not None:
            out[role] = at
    if ("sec" in out) != ("nsec" in out):
        raise SourceError(path, "sec without nsec (or nsec without sec)", "map both, or one time column")
    if "time" not in out and "sec" not in out:
        raise SourceError(
            path,
            f"no time column among: {', '.join(names)}{no_header}",
            "name it with --odometry-columns time=COLUMN (or sec=...,nsec=...)",
        )
    if "vx" not in out and not ("x" in out and "y" in out):
        raise SourceError(
            path,
            f"no motion columns (vx, or x and y) among: {', '.join(names)}{no_header}",
            "name them with --odometry-columns vx=COLUMN or x=...,y=...",
        )
    return out


def _factor(path: Path, role: str, name: str, unit: str | None) -> float:
    """The factor to SI of ``role``'s column ``name`` with its header unit (1 without one)."""
    if unit is None:
        return 1.0
    kind, table = _KIND[role]
    if unit not in table:
        raise SourceError(
            path,
            f"column {name!r} ({role}) has the unit {unit!r}, which is not a {kind} unit this reader knows",
            f"write it in {_UNIT_HINT[kind]} (e.g. '{role} [{next(iter(table))}]'), or convert the column",
        )
    return table[unit]


def _time_unit(path: Path, name: str, unit: str | None, explicit: str | None) -> str | None:
    """The time unit stated by the mapping and/or the header (they must agree); None when neither states one."""
    stated: str | None = None
    if unit is not None:
        if unit not in TIME_UNITS:
            raise SourceError(
                path,
                f"time column {name!r} has the unit {unit!r}, which is not a time unit this reader knows",
                "write it in s, ms, us or ns (e.g. 'time [ms]'), or pass --odometry-columns time_unit=...",
            )
        stated = TIME_UNITS[unit]
    if explicit is not None and stated is not None and explicit != stated:
        raise SourceError(
            path,
            f"time_unit={explicit} but the header says {name!r} is in {stated}",
            "drop time_unit from --odometry-columns, or fix the header",
        )
    return explicit or stated


def _state_unit(name: str) -> str:
    """How a user states a time unit for column ``name`` (a position when the CSV has no header)."""
    option = "pass --odometry-columns time_unit=s|ms|us|ns"
    if name.isdigit():
        return option
    m = _BRACKET_UNIT.match(name)
    base = m.group(1) if m is not None and m.group(1) else name
    return f"name it in the header ('{base} [ms]', or s, us, ns) or {option}"


def _fits(step: float, unit: str) -> bool:
    rate = 1e9 / (step * _UNITS[unit])
    return RATE_HZ[0] * (1 - RATE_SLACK) <= rate <= RATE_HZ[1] * (1 + RATE_SLACK)


def infer_time_unit(path: Path, name: str, values: npt.NDArray[np.float64]) -> tuple[str, str]:
    """Infer the unit of a time column from its values: ``(unit, the sentence stating why)``.

    An epoch clock by magnitude (its median a date in 2000-2100 in one unit, with a step plausible in it), else the
    unit in which the median step gives a plausible motion rate (:data:`RATE_HZ`, with :data:`RATE_SLACK`).

    Raises:
        SourceError: The unit is ambiguous (two units fit) or no unit fits.
    """
    hint = f"state the unit: {_state_unit(name)}"
    srt = np.sort(values)
    steps = np.diff(srt)
    steps = steps[steps > 0]
    med = float(np.median(srt)) if srt.size else 0.0
    epoch = [u for u in _UNITS if EPOCH_S[0] <= med * _UNITS[u] / 1e9 <= EPOCH_S[1]]
    if steps.size == 0:
        if epoch:
            return epoch[0], f"an epoch clock: {med:.6g} {epoch[0]} is a date in 2000-2100; one distinct time"
        return "s", "assumed: the column holds one distinct time"
    step = float(np.median(steps))
    fits = [u for u in _UNITS if _fits(step, u)]

    def rate(u: str) -> str:
        return f"{1e9 / (step * _UNITS[u]):.4g} Hz"

    if epoch:
        u = epoch[0]
        date = datetime.fromtimestamp(med * _UNITS[u] / 1e9, UTC).date().isoformat()
        if u in fits:
            return u, f"an epoch clock: {med:.6g} {u} is {date}; median step {step:.6g} {u}, {rate(u)}"
        others = ", ".join(f"{rate(o)} in {o}" for o in fits) or "no plausible rate in any unit"
        raise SourceError(
            path,
            f"the time unit of column {name!r} is ambiguous: its values look like an epoch clock in {u} "
            f"({med:.6g} {u} is {date}), but its median step {step:.6g} would be {rate(u)} in {u} ({others})",
            hint,
        )
    if len(fits) == 1:
        u = fits[0]
        return u, f"inferred from the median step {step:.6g} {u}, {rate(u)}"
    lo, hi = RATE_HZ
    if fits:
        readings = " or ".join(f"{rate(u)} in {u}" for u in fits)
        raise SourceError(
            path,
            f"the time unit of column {name!r} is ambiguous: its median step {step:.6g} reads as {readings}",
            hint,
        )
    raise SourceError(
        path,
        f"the time unit of column {name!r} cannot be inferred: its median step {step:.6g} gives no motion rate "
        f"of {lo:g}-{hi:g} Hz in s, ms, us or ns ({', '.join(rate(u) + ' in ' + u for u in _UNITS)})",
        hint,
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


def _to_series(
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
        factor = _factor(tab.path, role, tab.names[tab.idx[role]], tab.unit_of(role))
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
    stated = _time_unit(tab.path, name, tab.unit_of("time"), explicit_unit)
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
        warnings.append(f"odometry CSV time unit: {unit} ({why}); if that is wrong, {_state_unit(name)}")
    else:
        unit = stated
    scale = _UNITS[unit]
    t = np.empty(len(texts), np.int64)
    for k, s in enumerate(texts):
        exact = _decimal_ns(s, scale)
        if exact is not None:
            t[k] = exact
            continue
        try:
            t[k] = round(float(s) * scale)
        except (ValueError, OverflowError) as err:
            raise tab.bad(k, "time", s) from err
    return t, unit
