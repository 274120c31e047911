"""A quick look at an ingested recording: a contact sheet of its frames and its speed trace, one PNG.

Frames with a green border are Algorithm 1 positives; the trace shows the signed speed at each sampled frame,
the threshold ``v_th`` (red) and the positive frames shaded green. Drawn with OpenCV (cheap enough to write for
every recording).
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow as pa

from pipeline.dataset.images import load_frame_image, write_png
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout

THUMB, COLS, ROWS, PAD = 96, 8, 4, 4
PLOT_H = 220
GREEN, GREY, RED, BLUE, WHITE = (40, 170, 60), (90, 90, 90), (210, 40, 40), (30, 90, 200), (255, 255, 255)


def render_preview(layout: DatasetLayout, table: pa.Table, v_th: float, title: str = "") -> npt.NDArray[np.uint8]:
    """Render the preview of one recording's frames table (unflipped rows are used) as an RGB image."""
    unflipped = table.filter(pa.compute.invert(table.column("flipped")))
    n = unflipped.num_rows
    width = COLS * (THUMB + PAD) + PAD
    sheet_h = ROWS * (THUMB + PAD) + PAD
    canvas = np.full((30 + sheet_h + PLOT_H + 20, width, 3), 255, np.uint8)
    cv2.putText(canvas, title[:90], (PAD, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    paths = unflipped.column("image_path").to_pylist()
    labels = unflipped.column("auto_label").to_pylist()
    speeds = unflipped.column("speed_mps").to_numpy(zero_copy_only=False).astype(np.float64)
    stamps = unflipped.column("stamp_ns").to_numpy().astype(np.int64)
    picks = [int(i) for i in np.unique(np.linspace(0, n - 1, min(n, COLS * ROWS)).round())] if n else []
    for k, i in enumerate(picks):
        r, c = divmod(k, COLS)
        y0, x0 = 30 + PAD + r * (THUMB + PAD), PAD + c * (THUMB + PAD)
        try:
            img = load_frame_image(layout, paths[i])
        except GoNoGoError:
            continue
        thumb = cv2.resize(img, (THUMB - 6, THUMB - 6), interpolation=cv2.INTER_AREA)
        color = GREEN if labels[i] == "positive" else GREY
        canvas[y0:y0 + THUMB, x0:x0 + THUMB] = color
        canvas[y0 + 3:y0 + THUMB - 3, x0 + 3:x0 + THUMB - 3] = thumb
        cv2.putText(canvas, f"{speeds[i]:+.2f}", (x0 + 4, y0 + THUMB - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.35, WHITE, 1,
                    cv2.LINE_AA)
    _plot(canvas[30 + sheet_h:30 + sheet_h + PLOT_H], stamps, speeds, np.array(labels) == "positive", v_th)
    return canvas


def _plot(area: npt.NDArray[np.uint8], stamps: npt.NDArray[np.int64], speeds: npt.NDArray[np.float64],
          positive: npt.NDArray[np.bool_], v_th: float) -> None:
    h, w = area.shape[:2]
    left, right, top, bottom = 48, 10, 10, 24
    cv2.rectangle(area, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    if stamps.size == 0:
        return
    t = (stamps - stamps[0]) / 1e9
    fin = np.isfinite(speeds)
    lo = min(-0.1, float(np.min(speeds[fin])) if fin.any() else 0.0, 0.0)
    hi = max(v_th * 1.5, float(np.max(speeds[fin])) if fin.any() else 1.0)
    span_t = max(float(t[-1]), 1e-6)

    def px(ti: float, vi: float) -> tuple[int, int]:
        x = left + (w - left - right) * ti / span_t
        y = (h - bottom) - (h - bottom - top) * (vi - lo) / (hi - lo)
        return round(x), round(y)

    for i in np.nonzero(positive)[0]:
        x0, _ = px(float(t[i]) - 0.5 * span_t / max(len(t), 1), 0)
        x1, _ = px(float(t[i]) + 0.5 * span_t / max(len(t), 1), 0)
        area[top + 1:h - bottom, max(x0, left + 1):min(x1, w - right)] = (200, 235, 200)
    for v, color in ((0.0, GREY), (v_th, RED)):
        cv2.line(area, px(0, v), px(span_t, v), color, 1, cv2.LINE_AA)
    cv2.putText(area, f"v_th {v_th:g}", (left + 4, px(0, v_th)[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, RED, 1)
    pts = [px(float(ti), float(vi)) for ti, vi, ok in zip(t, speeds, fin, strict=True) if ok]
    for a, b in itertools.pairwise(pts):
        cv2.line(area, a, b, BLUE, 1, cv2.LINE_AA)
    for label, v in ((f"{hi:.1f}", hi), (f"{lo:.1f}", lo)):
        cv2.putText(area, label, (4, px(0, v)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    cv2.putText(area, f"speed (m/s) over {span_t:.0f} s; green: Algorithm 1 positives", (left, h - 6),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)


def write_preview(layout: DatasetLayout, recording_id: str, table: pa.Table, v_th: float) -> None:
    """Write ``layout.ingest_preview(recording_id)``."""
    write_png(layout.ingest_preview(recording_id), render_preview(layout, table, v_th, recording_id))
