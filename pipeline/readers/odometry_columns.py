"""Which column of an odometry CSV holds each role: ``--odometry-columns`` and the header's names.

The rules are in :mod:`pipeline.readers.odometry_csv`'s docstring (the *Names* and *Roles* items).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

from pipeline.errors import SourceError
from pipeline.readers.odometry_units import TIME_SCALE_NS, header_unit

DEFAULT_COLUMNS: dict[str, str] = {"time": "time", "vx": "vx", "x": "x", "y": "y", "yaw": "yaw"}



ROLES = ("time", "sec", "nsec", "vx", "x", "y", "yaw", "time_unit")



_TIME_ALIASES = ("time", "stamp", "timestamp", "t", "time_s", "time_ns")



HEADER_NAME = re.compile(r"[A-Za-z_%][\w.%/:-]*(\s*[\[(][^\])]*[\])])?")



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
    if "time_unit" in items and items["time_unit"] not in TIME_SCALE_NS:
        raise SourceError("--odometry-columns", f"time_unit {items['time_unit']!r}", "use s, ms, us or ns")
    return items



def _norm(name: str) -> str:
    return re.sub(r"\s+", "", re.sub(r"\[.*?\]|\(.*?\)", "", name)).lower()



def resolve_columns(path: Path, names: list[str], mapping: dict[str, str], headerless: bool,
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
