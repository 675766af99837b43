"""Still images: PNG files (written atomically) and contact sheets of equally sized frames."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from render.errors import VideoError, write_error
from render.hud import draw_text

__all__ = ["contact_sheet", "load_png", "save_png"]


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB ``(H, W, 3) uint8`` image as PNG, atomically."""
    import cv2

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise VideoError(f"{Path(path).name}: expected an (H, W, 3) uint8 RGB image, got {image.dtype} {image.shape}")
    path = Path(path)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:
        raise VideoError(f"{path.name}: OpenCV could not encode the PNG")
    try:  # encoded in memory first: a write error is an OSError here, not a False from imwrite
        atomic_write_bytes(path, data.tobytes())
    except OSError as exc:
        raise write_error(path, exc, "image") from None
    return path


def load_png(path: str | Path) -> np.ndarray:
    """Read an image file as RGB ``(H, W, 3) uint8``."""
    import cv2

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise VideoError(f"{Path(path).name}: OpenCV cannot read it as an image")
    return np.ascontiguousarray(bgr[..., ::-1])


def contact_sheet(images: Sequence[np.ndarray], *, cols: int | None = None, labels: Sequence[str] | None = None,
                  pad: int = 4, background: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """A grid of equally sized RGB images ``(H, W, 3)``, ``cols`` per row (default ~square), padded
    by ``pad`` pixels, each labelled in its top-right corner if ``labels`` are given."""
    if not len(images):
        raise VideoError("contact_sheet: no images")
    h, w = images[0].shape[:2]
    for i, im in enumerate(images):
        if im.shape != (h, w, 3):
            raise VideoError(f"contact_sheet: image {i} is {im.shape}, the first is {(h, w, 3)}")
    n = len(images)
    cols = cols or int(np.ceil(np.sqrt(n)))
    rows = int(np.ceil(n / cols))
    sheet = np.empty((rows * h + (rows + 1) * pad, cols * w + (cols + 1) * pad, 3), np.uint8)
    sheet[:] = background
    for i, im in enumerate(images):
        r, c = divmod(i, cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y:y + h, x:x + w] = im
        if labels is not None:
            draw_text(sheet[y:y + h, x:x + w], [labels[i]], origin=(w - 6, 4), align="right")
    return sheet
