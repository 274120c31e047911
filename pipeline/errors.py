"""Typed errors of the pipeline package (all are :class:`schemas.errors.GoNoGoError`)."""

from __future__ import annotations

from schemas.errors import GoNoGoError


class DatasetError(GoNoGoError):
    """The dataset directory is missing, of another format version, or inconsistent."""


class SourceError(GoNoGoError):
    """A source log cannot be read: truncated, corrupt, missing topics, bad clock."""


class IngestError(GoNoGoError):
    """Ingest failed for a reason other than the source itself (e.g. options)."""


class SplitError(GoNoGoError):
    """A split cannot be made or is inconsistent (unknown buildings, overlap)."""


class LabelError(GoNoGoError):
    """The label store refused an operation (bad label, unknown frame, bad import file)."""


class ExportError(GoNoGoError):
    """An export cannot be written (bad options, an output in the way, a frame whose image is missing)."""
