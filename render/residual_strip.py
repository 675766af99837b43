"""The residual overlay: a strip chart of per-frame values (marker RMS) with a cursor at the current frame.

Drawn in a corner of the frame by :class:`render.clip.ClipRenderer` when a panel has per-frame RMS
values: the whole curve over the clip (gaps where a value is NaN), a dashed line at the threshold
if one is given, a cursor at the frame shown, and the axis maximum in millimetres. The card and
the curve are the same in every frame (:func:`strip_chart`, drawn once); a frame adds the cursor
and the label.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from render.hud import draw_text

__all__ = ["StripBox", "draw_residual_strip", "strip_chart", "strip_points", "strip_scale"]


class StripBox(NamedTuple):
    """The chart's plotting area in pixels: left, top, width, height."""

    x: int
    y: int
    width: int
    height: int


def strip_scale(values: np.ndarray, threshold: float | None = None) -> float:
    """The value at the top of the chart: 1.15 x the largest finite value or the threshold (never 0).

    values : (F,) any unit, NaN where unknown; threshold in the same unit.
    """
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    top = max(float(finite.max()) if finite.size else 0.0, threshold or 0.0)
    return 1.15 * top if top > 0 else 1.0


def strip_points(values: np.ndarray, box: StripBox, top: float) -> np.ndarray:
    """Pixel positions ``(F, 2)`` float (x, y) of ``values (F,)`` in ``box``: frame 0 at the left edge,
    the last frame at the right edge, 0 at the bottom and ``top`` at the top (clamped to the box);
    NaN rows where the value is NaN."""
    v = np.asarray(values, dtype=float)
    n = len(v)
    x = box.x + (np.arange(n) / max(n - 1, 1)) * (box.width - 1)
    frac = np.clip(v / top, 0.0, 1.0)
    y = box.y + (box.height - 1) * (1.0 - frac)
    return np.stack([x, y], axis=1)


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges where ``ok`` is True."""
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def strip_chart(values: np.ndarray, size: tuple[int, int], *, threshold: float | None = None,
                unit: str = "mm") -> np.ndarray:
    """The still part of the chart, ``(height, width, 3) uint8`` RGB for ``size = (width, height)``:
    an opaque light card, its frame, the curve of ``values (F,)`` (gaps at NaN) and the dashed
    ``threshold`` line, all in the unit of ``values``. Drawn once per clip; each frame copies it."""
    import cv2

    w, h = size
    card = np.full((h, w, 3), 250, np.uint8)
    cv2.rectangle(card, (0, 0), (w - 1, h - 1), (150, 150, 155), 1)
    box = StripBox(0, 0, w, h)
    top = strip_scale(values, threshold)
    pts = strip_points(values, box, top)
    for a, b in _runs(np.isfinite(np.asarray(values, dtype=float))):
        poly = np.round(pts[a:b] * 4).astype(np.int32)  # 2 fractional bits: smooth antialiased lines
        cv2.polylines(card, [poly], False, (40, 90, 200), 1, cv2.LINE_AA, shift=2)
    if threshold is not None:
        ty = round(strip_points(np.array([threshold]), box, top)[0, 1])
        for sx in range(0, w, 8):
            cv2.line(card, (sx, ty), (min(sx + 4, w - 1), ty), (200, 60, 40), 1)
    draw_text(card, [f"{top:.0f} {unit}"], origin=(3, 1), scale=max(0.3, h / 300.0), outline=None,
              color=(110, 110, 115))  # the axis: 0 at the bottom edge, this at the top
    return card


def draw_residual_strip(image: np.ndarray, values: np.ndarray, frame: int, box: StripBox, *,
                        threshold: float | None = None, label: str = "marker RMS", unit: str = "mm",
                        scale: float = 1000.0, chart: np.ndarray | None = None) -> np.ndarray:
    """Draw the strip chart of ``values (F,)`` (metres, shown in ``unit`` = values x ``scale``) into
    ``image (H, W, 3) uint8`` RGB in place, with a cursor at ``frame``; returns ``image``.

    ``chart`` is :func:`strip_chart` of the scaled values at the box's size, if already drawn.
    """
    import cv2

    v = np.asarray(values, dtype=float) * scale
    thr = None if threshold is None else threshold * scale
    top = strip_scale(v, thr)
    x, y, w, h = box
    if chart is None:
        chart = strip_chart(v, (w, h), threshold=thr, unit=unit)
    # clipped to the image: a box partly outside draws its visible part
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + w, image.shape[1]), min(y + h, image.shape[0])
    if x1 <= x0 or y1 <= y0:
        return image
    image[y0:y1, x0:x1] = chart[y0 - y:y1 - y, x0 - x:x1 - x]
    pts = strip_points(v, box, top)
    ok = np.isfinite(v)
    f = int(np.clip(frame, 0, len(v) - 1))
    cx = round(pts[f, 0])
    cv2.line(image, (cx, y), (cx, y + h - 1), (30, 30, 35), 1)
    if ok[f]:
        cv2.circle(image, (cx, round(pts[f, 1])), 3, (30, 30, 35), -1, cv2.LINE_AA)
    text_scale = max(0.35, h / 220.0)
    now = "--" if not ok[f] else f"{v[f]:.1f}"
    text = f"{label} {now} {unit}" + (f"  (threshold {thr:.0f}, dashed)" if thr is not None else "")
    (_, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, text_scale, max(1, round(text_scale * 1.6)))
    draw_text(image, [text], origin=(x, max(0, y - th - 2 * base - 4)), scale=text_scale)
    return image
