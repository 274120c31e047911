"""Label files of other tools as `labels import` rows: Label Studio's JSON export and CVAT's XML (or its zip).

Both give rows of ``frame_id`` (and ``recording_id`` + ``stamp_ns``, so a label still finds its frame after a
re-ingest), ``label`` and ``annotator``, which :mod:`pipeline.labels.io` resolves and writes to the label store like
any other file: nothing is lost, re-importing writes nothing new.

- **Label Studio** (``.json``): the "JSON" export (a list of tasks with ``data`` and ``annotations``) or "JSON-MIN"
  (one flat object per annotation). The frame comes from the task's ``data.frame_id`` (kept from
  ``gonogo-data export --format labelstudio``), else from the image's file name. The label is the annotation's one
  ``choices`` value (``GO``, ``NO GO``, ``unsure``); the annotator is ``completed_by`` (its ``email`` or
  ``username`` when it is an object, ``label-studio-user-<id>`` when it is a user id). Cancelled (skipped)
  annotations, annotations without a choice and with several are refused by reason. Predictions are ignored: they
  are Algorithm 1's, not a person's.
- **CVAT** (``.xml``, or a ``.zip`` holding ``annotations.xml``): "CVAT for images 1.1". The frame comes from each
  ``<image name=...>`` (the names ``gonogo-data export --format cvat`` gave); the label from its ``<tag>``; the
  annotator from the task's ``assignee`` (else ``owner``) user name. A tag whose ``source`` is not ``manual`` is
  marked as a possible pre-label: if it still says GO on an auto-positive frame it is Algorithm 1's, given back
  unchanged, and is counted, not written. An image with several tags is refused.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import IO, Any
from urllib.parse import parse_qs, unquote, urlparse
from xml.etree import ElementTree

from pipeline.errors import LabelError
from pipeline.labels.bounded_xml import XmlLimitError, iter_elements
from pipeline.labels.keys import (
    ORDER_KEY,
    PRELABEL_SOURCE,
    PROBLEM_KEY,
    UNTAGGED_KEY,
    VALUE_KEY,
    parse_export_name,
)

CVAT_ANNOTATIONS = "annotations.xml"
CVAT_MAX_BYTES = 256 << 20  # of annotations.xml, decompressed: about 1.5 million tagged images
CVAT_MAX_ELEMENTS = 10_000_000


def _key_from_name(name: str) -> dict[str, str]:
    key = parse_export_name(name)
    if key is None:
        return {PROBLEM_KEY: "whose image name is not an exported frame's (<recording_id>_<stamp_ns>_<lens>.png)",
                VALUE_KEY: name}
    return {"frame_id": key.frame_id, "recording_id": key.recording_id, "stamp_ns": str(key.stamp_ns)}


def _image_name(ref: str) -> str:
    """The file name in a Label Studio image reference (a URL, a local-files ``?d=`` path, a plain path)."""
    url = urlparse(ref)
    d = parse_qs(url.query).get("d")
    path = d[0] if d else unquote(url.path)
    return PurePosixPath(path).name


def _ls_annotator(value: Any) -> str | None:
    if isinstance(value, dict):
        for k in ("email", "username"):
            if value.get(k):
                return str(value[k])
        value = value.get("id")
    if isinstance(value, bool) or value is None or value == "":
        return None
    return f"label-studio-user-{value}" if isinstance(value, int) else str(value)


def _ls_task_key(data: dict[str, Any]) -> dict[str, str]:
    if data.get("frame_id"):
        key = {"frame_id": str(data["frame_id"])}
        if data.get("recording_id") and data.get("stamp_ns") is not None:
            key.update(recording_id=str(data["recording_id"]), stamp_ns=str(data["stamp_ns"]))
        return key
    image = data.get("image")
    if isinstance(image, str) and not image.startswith("data:"):
        return _key_from_name(_image_name(image))
    return {PROBLEM_KEY: "of tasks without a frame_id nor an exported image name", VALUE_KEY: str(data)[:60]}


def _ls_choice(result: Any) -> tuple[str | None, str | None]:
    """(label, None) or (None, why not) for an annotation's ``result`` list."""
    if result is not None and not isinstance(result, list):
        return None, "whose `result` is not a list"
    values = [r.get("value") for r in result or [] if isinstance(r, dict) and r.get("type") == "choices"]
    if any(not isinstance(v, dict) for v in values):
        return None, "whose choices `value` is not an object"
    lists = [v.get("choices") for v in values if isinstance(v, dict)]
    if any(c is not None and not isinstance(c, list) for c in lists):
        return None, "whose `choices` is not a list (Label Studio writes [\"GO\"])"
    choices = [str(c) for cs in lists for c in cs or []]
    if not choices:
        return None, "without a choice (nothing selected)"
    if len(set(choices)) > 1:
        return None, "with several choices (pick one of GO, NO GO, unsure)"
    return str(choices[0]), None


def _ls_rows(doc: list[Any], path: Path) -> Iterator[dict[str, str]]:
    for n, task in enumerate(doc):
        if not isinstance(task, dict):
            raise LabelError(path, f"item {n} is not a JSON object", "pass Label Studio's JSON or JSON-MIN export")
        if "data" in task or "annotations" in task or "predictions" in task:
            data = task.get("data") or {}
            if not isinstance(data, dict):
                yield {PROBLEM_KEY: "of tasks whose `data` is not an object", VALUE_KEY: str(task.get("id", n))}
                continue
            key = _ls_task_key(data)
            anns = [a for a in task.get("annotations") or task.get("completions") or [] if isinstance(a, dict)]
            anns.sort(key=lambda a: (str(a.get("updated_at") or a.get("created_at") or ""), str(a.get("id", ""))))
            for ann in anns:
                if ann.get("was_cancelled"):
                    yield {PROBLEM_KEY: "of annotations skipped (cancelled) in Label Studio",
                           VALUE_KEY: key.get("frame_id", str(task.get("id", n)))}
                    continue
                label, why = _ls_choice(ann.get("result"))
                if label is None:
                    yield {PROBLEM_KEY: f"of annotations {why}", VALUE_KEY: key.get("frame_id", str(task.get("id")))}
                    continue
                who = _ls_annotator(ann.get("completed_by"))
                when = str(ann.get("updated_at") or ann.get("created_at") or "")
                yield {**key, "label": label, **({"annotator": who} if who else {}), **({ORDER_KEY: when} if when
                                                                                         else {})}
        else:  # JSON-MIN: data fields and the choice flattened into one object per annotation
            key = _ls_task_key(task)
            value = task.get("label")
            if isinstance(value, dict):
                value = (value.get("choices") or [None])[0] if len(value.get("choices") or []) == 1 else None
            if not isinstance(value, str):
                yield {PROBLEM_KEY: "of annotations without exactly one choice", VALUE_KEY: key.get("frame_id", "")}
                continue
            who = _ls_annotator(task.get("annotator"))
            when = str(task.get("updated_at") or task.get("created_at") or "")
            yield {**key, "label": value, **({"annotator": who} if who else {}), **({ORDER_KEY: when} if when else {})}


def read_labelstudio(path: Path) -> list[dict[str, str]]:
    """Rows of a Label Studio JSON / JSON-MIN export (see the module docstring).

    Raises:
        LabelError: not JSON, or not a list of tasks.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except RecursionError as err:
        raise LabelError(path, "JSON nested too deep to be a Label Studio export",
                         "pass Label Studio's JSON export of the project") from err
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise LabelError(path, f"unreadable JSON ({err})", "pass Label Studio's JSON export of the project") from err
    if isinstance(doc, dict):
        doc = [doc]
    if not isinstance(doc, list):
        raise LabelError(path, "not a list of Label Studio tasks", "pass Label Studio's JSON or JSON-MIN export")
    rows = list(_ls_rows(doc, path))
    # the newest annotation last, across tasks too (two tasks of one frame): the import keeps a frame's last row
    return sorted(rows, key=lambda r: r.get(ORDER_KEY, ""))


def _cvat_rows(fh: IO[bytes], path: Path, max_bytes: int, max_elements: int) -> list[dict[str, str]]:
    rows: list[dict[str, str]] = []
    assignee = owner = None
    tracks = 0
    try:
        for el in iter_elements(fh, {"assignee", "owner", "track", "image"}, max_bytes=max_bytes,
                                max_elements=max_elements):
            if el.tag in ("assignee", "owner"):
                name = (el.findtext("username") or "").strip()
                if name and el.tag == "assignee" and assignee is None:
                    assignee = name
                if name and el.tag == "owner" and owner is None:
                    owner = name
            elif el.tag == "track":
                tracks += 1
            elif el.tag == "image":
                key = _key_from_name(el.get("name", ""))
                tags = el.findall("tag")
                if not tags:
                    rows.append({**key, UNTAGGED_KEY: "1"} if PROBLEM_KEY not in key else key)
                elif len(tags) > 1:
                    rows.append({PROBLEM_KEY: "of images with several tags (keep one: go, no_go or unsure)",
                                 VALUE_KEY: el.get("name", "")})
                else:
                    tag = tags[0]
                    source = tag.get("source", "manual")
                    rows.append({**key, "label": tag.get("label", ""),
                                 **({"label_source": PRELABEL_SOURCE} if source != "manual" else {})})
    except ElementTree.ParseError as err:
        raise LabelError(path, f"unreadable CVAT XML ({err})", "export the annotations in CVAT for images 1.1") \
            from err
    except XmlLimitError as err:
        raise LabelError(path, f"{CVAT_ANNOTATIONS} holds {err} (the limit of a CVAT file read here)",
                         "split the CVAT task into smaller jobs and import each export") from err
    if tracks and not rows:
        raise LabelError(path, "a CVAT for video export (tracks, no images)",
                         "export the annotations in CVAT for images 1.1")
    who = assignee or owner
    if who:
        for r in rows:
            r["annotator"] = who
    return rows


def read_cvat(path: Path, *, max_bytes: int = CVAT_MAX_BYTES, max_elements: int = CVAT_MAX_ELEMENTS
              ) -> list[dict[str, str]]:
    """Rows of a CVAT for images 1.1 export: ``annotations.xml`` or a zip holding it (see the module docstring).

    Memory stays bounded (:func:`pipeline.labels.bounded_xml.iter_elements`): at most ``max_bytes`` of XML
    (decompressed, counted as read) and ``max_elements`` elements are read.

    Raises:
        LabelError: unreadable XML or zip, a zip without ``annotations.xml``, a video (track) export, an XML over
            the limits.
    """
    if path.suffix.lower() == ".zip":
        try:
            with zipfile.ZipFile(path) as zf:
                names = [n for n in zf.namelist() if PurePosixPath(n).name == CVAT_ANNOTATIONS]
                if not names:
                    raise LabelError(path, f"no {CVAT_ANNOTATIONS} in the zip",
                                     "export the annotations from CVAT in CVAT for images 1.1")
                with zf.open(sorted(names, key=len)[0]) as fh:
                    return _cvat_rows(fh, path, max_bytes, max_elements)
        except (zipfile.BadZipFile, OSError) as err:
            raise LabelError(path, f"unreadable zip ({err})", "re-download the CVAT export") from err
    try:
        with path.open("rb") as fh:
            return _cvat_rows(fh, path, max_bytes, max_elements)
    except OSError as err:
        raise LabelError(path, f"unreadable file ({err})", "check the path") from err
