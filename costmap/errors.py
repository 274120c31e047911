"""Typed errors of the costmap package (all are :class:`schemas.errors.GoNoGoError`)."""

from __future__ import annotations

from schemas.errors import GoNoGoError
from schemas.mapserver import MapFormatError

__all__ = ["CostmapError", "EvaluateError", "MapFormatError", "PlanError"]


class CostmapError(GoNoGoError):
    """A costmap cannot be built: bad parameters, no usable poses, unknown recording, missing model."""


# MapFormatError (re-exported above) is defined with the map_server format in schemas.mapserver, so a broken
# map_server file and a broken costmap.json / .npy raise one class: `except costmap.errors.MapFormatError` catches both.


class PlanError(GoNoGoError):
    """No path: start or goal outside the map or in a lethal/inscribed cell, or no free route between them."""

    def __init__(self, thing: object, problem: str, hint: str, reason: str) -> None:
        super().__init__(thing, problem, hint)
        self.reason = reason  # machine-readable: outside, start_blocked, goal_blocked, no_route


class EvaluateError(GoNoGoError):
    """A costmap cannot be compared with the simulator's truth (missing transform, disjoint maps)."""
