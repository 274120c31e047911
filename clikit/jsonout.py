"""``--json``: a command's report as one JSON document on stdout, for scripts (the human lines are left out)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from enum import Enum
from pathlib import PurePath
from typing import Any

import typer


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types: dataclasses as objects, paths as text, tuples and sets as lists, NaN as null."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Enum):
        return jsonable(value.value)
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, set | frozenset):
        return sorted(jsonable(v) for v in value)
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, float):
        return None if math.isnan(value) or math.isinf(value) else value
    if value is None or isinstance(value, str | int | bool):
        return value
    item = getattr(value, "item", None)  # numpy scalars
    if callable(item):
        return jsonable(item())
    return str(value)


def echo_json(value: Any) -> None:
    """Print ``value`` (see :func:`jsonable`) as one indented JSON document on stdout."""
    typer.echo(json.dumps(jsonable(value), indent=2, allow_nan=False))
