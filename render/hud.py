"""Heads-up text drawn on rendered frames with OpenCV (``cv2.putText``), in place."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["draw_text", "hud_lines"]


def draw_text(image: np.ndarray, lines: Sequence[str], *, origin: tuple[int, int] = (10, 10),
              scale: float | None = None, color: tuple[int, int, int] = (25, 25, 30),
              outline: tuple[int, int, int] | None = (245, 245, 245), align: str = "left") -> np.ndarray:
    """Write ``lines`` on ``image (H, W, 3) uint8`` (RGB) from ``origin`` (x, y of the top-left, pixels).

    ``scale`` defaults to the image height / 1200; dark text with a light ``outline`` (None for none)
    reads on the light background and on the figures. ``align='right'`` puts the lines' right ends
    at ``origin[0]``. Returns ``image``.
    """
    import cv2

    h = image.shape[0]
    scale = scale if scale is not None else max(0.35, h / 1200.0)
    thick = max(1, int(round(scale * 1.6)))
    font = cv2.FONT_HERSHEY_SIMPLEX
    x0, y = origin
    for text in lines:
        (tw, th), base = cv2.getTextSize(text, font, scale, thick)
        y += th + base
        x = x0 - tw if align == "right" else x0
        if outline is not None:
            cv2.putText(image, text, (x, y), font, scale, outline, thick + 2, cv2.LINE_AA)
        cv2.putText(image, text, (x, y), font, scale, color, thick, cv2.LINE_AA)
        y += base
    return image


def hud_lines(*, clip: str, frame: int, n_frames: int, time: float, rms: float | None = None) -> list[str]:
    """The HUD text: clip name, frame ``frame+1 / n``, time in seconds, marker RMS in millimetres."""
    lines = [clip, f"frame {frame + 1}/{n_frames}   t = {time:.2f} s"]
    if rms is not None:
        lines.append("marker RMS  --" if not np.isfinite(rms) else f"marker RMS {1000.0 * rms:5.1f} mm")
    return lines
