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

    The outline is the text's own antialiased coverage grown by a few pixels (a dilation), not the
    string drawn again with a thicker pen: OpenCV 5's fonts make thicker text bolder *and wider*, so
    a thick copy under the text ran past its end and left faint light glyphs after every title.
    """
    import cv2

    h = image.shape[0]
    scale = scale if scale is not None else max(0.35, h / 1200.0)
    thick = max(1, round(scale * 1.6))
    grow = max(1, (thick + 1) // 2) if outline is not None else 0
    font = cv2.FONT_HERSHEY_SIMPLEX
    x0, y = origin
    for text in lines:
        (tw, th), base = cv2.getTextSize(text, font, scale, thick)
        y += th + base
        x = x0 - tw if align == "right" else x0
        _blend_line(image, text, (x, y), (tw, th, base), font, scale, thick, grow, color, outline)
        y += base
    return image


def _blend_line(image: np.ndarray, text: str, at: tuple[int, int], extent: tuple[int, int, int], font: int,
                scale: float, thick: int, grow: int, color: tuple[int, int, int],
                outline: tuple[int, int, int] | None) -> None:
    """Composite one line: its coverage mask, dilated by ``grow`` px in ``outline``, then the text."""
    import cv2

    (x, y), (tw, th, base) = at, extent
    m = grow + thick + 2  # margin around the glyph box for the pen and the outline
    mask = np.zeros((th + base + 2 * m, tw + 2 * m), np.uint8)
    cv2.putText(mask, text, (m, m + th), font, scale, 255, thick, cv2.LINE_AA)
    top, left = y - th - m, x - m
    # the part of the mask's box inside the image
    r0, c0 = max(0, -top), max(0, -left)
    r1 = min(mask.shape[0], image.shape[0] - top)
    c1 = min(mask.shape[1], image.shape[1] - left)
    if r1 <= r0 or c1 <= c0:
        return
    region = image[top + r0:top + r1, left + c0:left + c1]
    layers = []
    if outline is not None:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
        layers.append((cv2.dilate(mask, kernel)[r0:r1, c0:c1], outline))
    layers.append((mask[r0:r1, c0:c1], color))
    # only the covered pixels (a fifth of the box or less): the HUD stays well under a millisecond
    rows, cols = np.nonzero(layers[0][0])
    px = region[rows, cols].astype(np.float32)  # (N, 3)
    for alpha, rgb in layers:
        a = alpha[rows, cols, None].astype(np.float32) * np.float32(1.0 / 255.0)
        px += (np.asarray(rgb, np.float32) - px) * a
    region[rows, cols] = (px + 0.5).astype(np.uint8)


def hud_lines(*, clip: str, frame: int, n_frames: int, time: float, rms: float | None = None) -> list[str]:
    """The HUD text: clip name, frame ``frame+1 / n``, time in seconds, marker RMS in millimetres."""
    lines = [clip, f"frame {frame + 1}/{n_frames}   t = {time:.2f} s"]
    if rms is not None:
        lines.append("marker RMS  --" if not np.isfinite(rms) else f"marker RMS {1000.0 * rms:5.1f} mm")
    return lines
