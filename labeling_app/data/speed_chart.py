"""The speed chart beside a frame: speed around it with Algorithm 1's window and threshold, drawn as an
image here so the browser has no chart to lay out on every key.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class SpeedTrace:
    """Speed around a frame, with Algorithm 1's window ``[i - past, i + future]`` and threshold ``v_th``."""

    sample_index: npt.NDArray[np.int64]
    speed_mps: npt.NDArray[np.float64]
    center: int
    window: tuple[int, int]
    v_th: float


TRACE_SIZE = (960, 190)  # width, height in pixels

_INK, _GRID, _WINDOW = (40, 40, 40), (225, 225, 225), (214, 230, 250)

_VTH, _CENTER = (214, 39, 40), (255, 127, 14)


def render_trace(trace: SpeedTrace, size: tuple[int, int] = TRACE_SIZE) -> npt.NDArray[np.uint8]:
    """The speed trace as an RGB image (drawn here, so the browser has no chart to lay out on every key).

    Shaded: Algorithm 1's window ``[i - past, i + future]``; dashed red: ``v_th``; orange: the frame; black: speed.
    """
    import cv2

    w, h = size
    left, right, top, bottom = 52, 12, 22, 30
    img = np.full((h, w, 3), 255, np.uint8)
    xs, vs = trace.sample_index.astype(np.float64), trace.speed_mps.astype(np.float64)
    finite = vs[np.isfinite(vs)]
    vth = trace.v_th if np.isfinite(trace.v_th) else 0.0
    y_lo = min(0.0, float(finite.min()) if finite.size else 0.0)
    y_hi = max(vth * 1.5, float(finite.max()) if finite.size else 0.0, 0.1) * 1.1
    x_lo = float(min(xs.min(), trace.window[0])) - 0.5 if xs.size else trace.center - 1.0
    x_hi = float(max(xs.max(), trace.window[1])) + 0.5 if xs.size else trace.center + 1.0

    def px(x: float) -> int:
        return round(left + (x - x_lo) / (x_hi - x_lo) * (w - left - right))

    def py(v: float) -> int:
        return round(h - bottom - (v - y_lo) / (y_hi - y_lo) * (h - top - bottom))

    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
    cv2.rectangle(img, (px(trace.window[0] - 0.5), top), (px(trace.window[1] + 0.5), h - bottom), _WINDOW, -1)
    tick = next(t for t in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0) if (y_hi - y_lo) / t <= 5)
    for v in np.arange(np.ceil(y_lo / tick) * tick, y_hi, tick):
        cv2.line(img, (left, py(v)), (w - right, py(v)), _GRID, 1)
        cv2.putText(img, f"{v:.1f}", (6, py(v) + 4), font, scale, _INK, 1, cv2.LINE_AA)
    step = max(1, int(np.ceil((x_hi - x_lo) / 16)))
    for x in range(int(np.ceil(x_lo)), int(x_hi) + 1):
        if x % step == 0:
            cv2.line(img, (px(x), h - bottom), (px(x), h - bottom + 4), _INK, 1)
            cv2.putText(img, str(x), (px(x) - 8, h - bottom + 17), font, scale, _INK, 1, cv2.LINE_AA)
    if np.isfinite(trace.v_th):
        for x0 in range(left, w - right, 14):
            cv2.line(img, (x0, py(vth)), (min(x0 + 8, w - right), py(vth)), _VTH, 2)
    cv2.line(img, (px(trace.center), top), (px(trace.center), h - bottom), _CENTER, 2)
    pts = [(px(x), py(v)) if np.isfinite(v) else None for x, v in zip(xs, vs, strict=True)]
    for a, b in itertools.pairwise(pts):
        if a is not None and b is not None:
            cv2.line(img, a, b, _INK, 2, cv2.LINE_AA)
    for p in pts:
        if p is not None:
            cv2.circle(img, p, 3, _INK, -1, cv2.LINE_AA)
    label = (f"speed (m/s) by sample (3 fps) | shaded: Algorithm 1 window [i-{trace.center - trace.window[0]}, "
             f"i+{trace.window[1] - trace.center}] | dashed: v_th = {trace.v_th:g} m/s | orange: this frame")
    cv2.putText(img, label, (left, 15), font, scale, _INK, 1, cv2.LINE_AA)
    cv2.line(img, (left, h - bottom), (w - right, h - bottom), _INK, 1)
    return img
