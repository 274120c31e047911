"""Units of an odometry CSV's columns: the unit tables, a unit in a column's name, and the inferred time unit.

The rules are in :mod:`pipeline.readers.odometry_csv`'s docstring (the *Units* and *Time unit* items).
"""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pipeline.errors import SourceError

TIME_SCALE_NS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}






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



_BRACKET_UNIT = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")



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



def decimal_ns(text: str, scale: float) -> int | None:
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



def si_factor(path: Path, role: str, name: str, unit: str | None) -> float:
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



def stated_time_unit(path: Path, name: str, unit: str | None, explicit: str | None) -> str | None:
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



def how_to_state_unit(name: str) -> str:
    """How a user states a time unit for column ``name`` (a position when the CSV has no header)."""
    option = "pass --odometry-columns time_unit=s|ms|us|ns"
    if name.isdigit():
        return option
    m = _BRACKET_UNIT.match(name)
    base = m.group(1) if m is not None and m.group(1) else name
    return f"name it in the header ('{base} [ms]', or s, us, ns) or {option}"



def _fits(step: float, unit: str) -> bool:
    rate = 1e9 / (step * TIME_SCALE_NS[unit])
    return RATE_HZ[0] * (1 - RATE_SLACK) <= rate <= RATE_HZ[1] * (1 + RATE_SLACK)



def infer_time_unit(path: Path, name: str, values: npt.NDArray[np.float64]) -> tuple[str, str]:
    """Infer the unit of a time column from its values: ``(unit, the sentence stating why)``.

    An epoch clock by magnitude (its median a date in 2000-2100 in one unit, with a step plausible in it), else the
    unit in which the median step gives a plausible motion rate (:data:`RATE_HZ`, with :data:`RATE_SLACK`).

    Raises:
        SourceError: The unit is ambiguous (two units fit) or no unit fits.
    """
    hint = f"state the unit: {how_to_state_unit(name)}"
    srt = np.sort(values)
    steps = np.diff(srt)
    steps = steps[steps > 0]
    med = float(np.median(srt)) if srt.size else 0.0
    epoch = [u for u in TIME_SCALE_NS if EPOCH_S[0] <= med * TIME_SCALE_NS[u] / 1e9 <= EPOCH_S[1]]
    if steps.size == 0:
        if epoch:
            return epoch[0], f"an epoch clock: {med:.6g} {epoch[0]} is a date in 2000-2100; one distinct time"
        return "s", "assumed: the column holds one distinct time"
    step = float(np.median(steps))
    fits = [u for u in TIME_SCALE_NS if _fits(step, u)]

    def rate(u: str) -> str:
        return f"{1e9 / (step * TIME_SCALE_NS[u]):.4g} Hz"

    if epoch:
        u = epoch[0]
        date = datetime.fromtimestamp(med * TIME_SCALE_NS[u] / 1e9, UTC).date().isoformat()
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
        f"of {lo:g}-{hi:g} Hz in s, ms, us or ns ({', '.join(rate(u) + ' in ' + u for u in TIME_SCALE_NS)})",
        hint,
    )
