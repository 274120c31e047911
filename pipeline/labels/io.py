"""`gonogo-data labels import|export`: labels from and to CSV / Parquet files.

Import accepts a CSV or Parquet file with a ``label`` column and, per row, either

- ``frame_id`` (a ``:flip`` id counts for its unflipped twin), or
- ``recording`` (a source file or folder name as in ``recordings.parquet`` ``name``, its stem, the ingest
  ``path``, ``<building>/<name>``, or a ``recording_id``; a ``recording_id`` column works too) plus ``stamp_ns``:
  matched to the nearest sampled frame of that recording within half its sampling period
  (``1 / (2 sample_hz)``, the recording's own sample rate).

Label Studio's JSON export and CVAT's XML (or zip) export of what `gonogo-data export` wrote are read by
:mod:`pipeline.labels.formats` into the same rows. A row with both keys whose ``frame_id`` is gone (a re-ingest with
other sampling) goes to the nearest frame by ``recording`` + ``stamp_ns``. A row marked ``label_source``
``algorithm1`` (an export's pre-label: a CVAT ``auto`` tag, an ``imagefolder`` metadata row) that still says GO on
an auto-positive frame is Algorithm 1's label given back, not a person's: it is counted and not written.

Accepted labels (case and surrounding spaces ignored): ``go``; ``no_go``, ``nogo``, ``no-go``, ``no go``;
``unsure``, ``?``; ``retract`` (clears the annotator's current label). Numbers such as ``0``/``1`` are refused:
whether 1 means traversable or blocked differs between tools. The annotator is ``--annotator`` or, without it,
the file's ``annotator`` column (so a multi-annotator export imports back as it was).

Nothing is silently dropped: unknown frame ids and recordings, rows with no sampled frame close enough,
ambiguous recordings and bad labels are counted and reported with their first values; ``strict`` refuses the
whole file then. Rows repeating an annotator's current label are not written again (import is idempotent); where
several rows give one frame a label, the row nearest in time wins (for ``frame_id`` rows, the last one).

With ``--queue`` (``train``, ``val`` or ``test``; ``val`` needs a split with validation buildings;
:func:`pipeline.curation.ranking.import_queue_labels`) only that split's candidate queue is labelled, in order, from
the rows of the file, until the split's NO GO target is met; the queue is extended as needed (never into a
calibration part: queues hold only a split's evaluation part). This is how a file of true labels (the simulator's
``truth_labels.csv``) stands in for a person walking the queue in the labelling app.

This module reads the files and writes the labels; matching rows to frames is :mod:`pipeline.labels.resolve`.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.parquet as pq

from pipeline.errors import LabelError
from pipeline.labels.keys import PROBLEM_KEY
from pipeline.labels.resolve import Problem, ResolvedLabels, resolve_rows
from pipeline.labels.store import LabelEvent, LabelStore, check_annotator
from schemas.io import write_csv, write_parquet
from schemas.layout import DatasetLayout
from schemas.tables import LABEL_EXPORT


@dataclass(frozen=True)
class ImportReport:
    """What :func:`import_labels` did."""

    file: Path
    rows: int  # data rows in the file
    matched: int  # rows resolved to a frame with a good label
    frames: int  # distinct (annotator, frame) labels resolved from the file
    written: int  # events written
    unchanged: int  # labels equal to the annotator's current label (not written again)
    superseded: int  # rows that lost to a nearer (or later) row for the same frame
    problems: tuple[Problem, ...]
    queue: str | None = None
    queue_walked: int = 0  # queue frames looked at
    queue_not_in_file: int = 0  # walked queue frames the file had no label for
    queue_extended: int = 0  # frames added to the candidate queue
    negatives: int = 0  # NO GO labels of the annotator in the walked queue
    target_negatives: int = 0
    unused: int = 0  # resolved labels not applied because they are outside the walked queue
    warnings: tuple[str, ...] = field(default=())  # other than refused rows (see ``problem_lines``)
    prelabels_unchanged: int = 0  # Algorithm 1 pre-labels given back unchanged (CVAT auto tags, imagefolder rows)
    conflicts: int = 0  # frames one annotator's rows gave different labels: the nearest, else the newest, row won

    def render(self) -> str:
        """Human-readable summary."""
        lines = [f"{self.file.name}: {self.rows} rows; {self.matched} match {self.frames} sampled frames"
                 + (f" ({self.superseded} rows were not the nearest to their frame in time and were not used)"
                    if self.superseded else "")
                 + f"; {self.written} labels written, {self.unchanged} unchanged"]
        if self.queue is not None:
            lines.append(f"  queue {self.queue}/candidates: walked {self.queue_walked} frames "
                         f"({self.queue_not_in_file} not in the file, {self.queue_extended} added to the queue), "
                         f"{self.negatives}/{self.target_negatives} NO GO; {self.unused} file labels not used")
        if self.prelabels_unchanged:
            lines.append(f"  {self.prelabels_unchanged} Algorithm 1 pre-label(s) given back unchanged: not a "
                         "person's label, not written")
        if self.conflicts:
            lines.append(f"  {self.conflicts} frame(s) given conflicting labels by one annotator: resolved to the "
                         "nearest row in time, else the newest (Label Studio updated_at), else the file's last")
        if self.problems:
            lines.append(f"  {sum(p.count for p in self.problems)} row(s) refused: "
                         + "; ".join(f"{p.count} {p.what}" for p in self.problems))
        return "\n".join(lines)

    def problem_lines(self) -> list[str]:
        """One line per kind of refused row, naming the first offending values."""
        return [f"{self.file.name}: {p.line()}" for p in self.problems]






def _read_rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        raise LabelError(path, "label file not found", "check the path")
    suffix = path.suffix.lower()
    if suffix in (".json", ".xml", ".zip"):
        from pipeline.labels.formats import read_cvat, read_labelstudio

        return read_labelstudio(path) if suffix == ".json" else read_cvat(path)
    try:
        if suffix == ".csv":
            with path.open(newline="", encoding="utf-8-sig") as f:
                reader = csv.DictReader(f)
                rows = [{(k or "").strip().lower(): (v or "").strip() for k, v in r.items()} for r in reader]
                names = [(n or "").strip().lower() for n in reader.fieldnames or []]
        elif suffix in (".parquet", ".pq"):
            table = pq.read_table(path)
            names = [n.strip().lower() for n in table.column_names]
            rows = [{k.strip().lower(): "" if v is None else str(v).strip() for k, v in r.items()}
                    for r in table.to_pylist()]
        else:
            raise LabelError(path, f"unknown label file type {suffix!r}",
                             "use a .csv or .parquet file, a Label Studio .json or a CVAT .xml / .zip export")
    except (OSError, UnicodeDecodeError, csv.Error, ValueError) as err:
        raise LabelError(path, f"unreadable label file ({err})", "fix the file") from err
    if "label" not in names:
        raise LabelError(path, f"no `label` column (columns: {', '.join(names) or 'none'})",
                         "add a label column (go / no_go / unsure)")
    has_recording = "recording" in names or "recording_id" in names
    if "frame_id" not in names and not (has_recording and "stamp_ns" in names):
        raise LabelError(path, f"no key columns (columns: {', '.join(names)})",
                         "key rows by `frame_id`, or by `recording` + `stamp_ns`")
    return rows














def resolve_file(layout: DatasetLayout, file: Path, annotator: str | None, *, strict: bool = False,
                 one_annotator: bool = False) -> ResolvedLabels:
    """Read and resolve a label file (the first half of an import; nothing is written).

    Raises:
        LabelError: unreadable file, missing columns, no usable row, (``strict``) any refused row, or
            (``one_annotator``, a queue walk) no ``annotator``.
    """
    rows = _read_rows(file)
    who = check_annotator(annotator) if annotator is not None else None
    if one_annotator and who is None:
        raise LabelError("--queue", "a queue is labelled by one annotator", "pass --annotator NAME")
    labelled = [r for r in rows if not r.get(PROBLEM_KEY)]  # a file of refused rows reports them, not this
    if who is None and labelled and not any("annotator" in r for r in labelled):
        raise LabelError(file, "no annotator given and the file has no `annotator` column", "pass --annotator NAME")
    res = resolve_rows(layout, rows, who)
    if strict and res.problems:
        raise LabelError(file, "; ".join(p.line() for p in res.problems), "fix the file (nothing was imported)")
    if not res.labels:
        detail = "; ".join(p.line() for p in res.problems) or "the file has no data rows"
        raise LabelError(file, f"no row matched a frame of the dataset ({detail})",
                         "check that the file belongs to this dataset")
    return res


def current_labels(store: LabelStore) -> dict[tuple[str, str], str]:
    """(annotator, frame_id) -> current label."""
    return {(e.annotator, e.frame_id): e.label for e in store.current()}


def import_labels(layout: DatasetLayout, file: Path, *, annotator: str | None = None,
                  strict: bool = False) -> ImportReport:
    """Import a label file into ``labels.sqlite`` (see the module docstring). Walking one split's candidate queue
    with a file is :func:`pipeline.curation.ranking.import_queue_labels`.

    Args:
        layout: the dataset.
        file: CSV or Parquet label file.
        annotator: who gave the labels (default: the file's ``annotator`` column).
        strict: refuse the whole file (write nothing) when any row is refused.

    Raises:
        LabelError: unreadable file, missing columns, no usable row, or (``strict``) any refused row.
    """
    res = resolve_file(layout, file, annotator, strict=strict)
    store = LabelStore(layout.labels_db)
    current = current_labels(store)
    todo = {k: v for k, v in res.labels.items()
            if current.get(k) != v and not (v == "retract" and k not in current)}
    written = write_labels(store, todo, "import", None)
    return ImportReport(file, res.rows, res.matched, len(res.labels), written, len(res.labels) - written,
                        res.superseded, res.problems, prelabels_unchanged=res.prelabels_unchanged,
                        conflicts=res.conflicts)


def write_labels(store: LabelStore, todo: Mapping[tuple[str, str], str], source: str, queue: str | None) -> int:
    """Write ``(annotator, frame_id) -> label`` events, one transaction per annotator; returns how many."""
    by_annotator: dict[str, list[tuple[str, str]]] = {}
    for (who, fid), label in todo.items():
        by_annotator.setdefault(who, []).append((fid, label))
    return sum(store.add_many(items, who, source=source, queue=queue) for who, items in by_annotator.items())


def export_labels(layout: DatasetLayout, out: Path, *, events: bool = False) -> int:
    """Write current labels (or, with ``events``, the whole log) to ``out`` (.csv or .parquet).

    Returns:
        the number of rows written.

    Raises:
        LabelError: unknown output file type.
    """
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise LabelError(out, f"unknown output type {suffix!r}", "use a .csv or .parquet file name")
    rows: list[LabelEvent] = []
    if layout.labels_db.exists():
        store = LabelStore(layout.labels_db)
        rows = store.events() if events else store.current()
    table = LABEL_EXPORT.from_rows([e.__dict__ for e in rows], where=out) if rows else LABEL_EXPORT.empty()
    if suffix == ".csv":
        write_csv(LABEL_EXPORT, table, out)
    else:
        write_parquet(LABEL_EXPORT, table, out)
    return len(rows)
