"""The one canonical hash of a JSON-like value, used by every fingerprint (splits, sets, sweeps, costmaps).

Canonical JSON: keys sorted, no spaces, ASCII only; a value JSON has no form for (a path, a date) is written as
its ``str``. Two values that are equal as JSON have the same hash whatever their key order.
"""

from __future__ import annotations

import hashlib
import json


def canonical_json(obj: object) -> bytes:
    """The canonical JSON bytes of ``obj`` (see the module docstring)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, default=str).encode()


def canonical_sha256(obj: object, *, length: int | None = None) -> str:
    """sha256 (hex) of the canonical JSON of ``obj``; the first ``length`` hex digits when given."""
    digest = hashlib.sha256(canonical_json(obj)).hexdigest()
    return digest if length is None else digest[:length]
