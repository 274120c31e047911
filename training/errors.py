"""Typed errors of the training package (all are :class:`schemas.errors.GoNoGoError`)."""

from __future__ import annotations

from schemas.errors import GoNoGoError


class ConfigError(GoNoGoError):
    """A training config or override is invalid (unknown key, wrong type, bad value)."""


class TrainingDataError(GoNoGoError):
    """The sets a trainer reads are missing, empty or inconsistent."""


class CheckpointError(GoNoGoError):
    """A checkpoint is missing, unreadable, of another kind, or does not match its run."""


class RunError(GoNoGoError):
    """The run directory holds another run or lacks a stage this command needs."""


class CalibrationError(GoNoGoError):
    """A building cannot be calibrated (no calibration part, too few auto-positives) or has no calibration."""
