"""The one canonical hash: key order does not matter, the split's fingerprints keep their values."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from schemas.digest import canonical_json, canonical_sha256


def test_key_order_and_spacing_do_not_change_the_hash() -> None:
    a = {"b": [1, 2, {"y": 1, "x": "é"}], "a": 0.5}
    b = {"a": 0.5, "b": [1, 2, {"x": "é", "y": 1}]}
    assert canonical_json(a) == b'{"a":0.5,"b":[1,2,{"x":"\\u00e9","y":1}]}'
    assert canonical_sha256(a) == canonical_sha256(b)
    assert canonical_sha256(a, length=16) == canonical_sha256(a)[:16] and len(canonical_sha256(a)) == 64


def test_json_values_hash_as_the_split_fingerprint_always_did() -> None:
    # split.json fingerprints written before the hash moved here still match
    doc = {"test": ["hall"], "seed": 0, "targets": [400, 400], "frames": ["r:1:front", "r:2:front"]}
    old = hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode())
    assert canonical_sha256(doc) == old.hexdigest()


def test_a_path_is_hashed_as_its_text() -> None:
    assert canonical_sha256({"map": Path("a/b.pgm")}) == canonical_sha256({"map": "a/b.pgm"})
