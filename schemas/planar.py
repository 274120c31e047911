"""Planar rigid transforms (x, y, yaw) on arrays, the one copy the simulator's localiser and ingest's map poses
share: ``compose(A, B)`` is ``A * B`` (B expressed in A's frame, as tf2 chains ``map -> odom -> base_link``) and
``inverse(T)`` is ``T^-1``."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


def compose(ax: F64, ay: F64, ayaw: F64, bx: F64, by: F64, byaw: F64) -> tuple[F64, F64, F64]:
    """``A * B`` of planar transforms (B expressed in A's frame)."""
    c, s = np.cos(ayaw), np.sin(ayaw)
    return ax + c * bx - s * by, ay + s * bx + c * by, ayaw + byaw


def inverse(x: F64, y: F64, yaw: F64) -> tuple[F64, F64, F64]:
    """``T^-1`` of planar transforms."""
    c, s = np.cos(yaw), np.sin(yaw)
    return -(c * x + s * y), s * x - c * y, -yaw
