"""Writing frames: MP4 video through OpenCV, PNG stills, contact sheets.

OpenCV's pip wheels encode MPEG-4 part 2 (fourcc ``mp4v``), not H.264; frames are encoded in a
separate process (:mod:`render.encoder`). ``cv2.VideoWriter`` silently
drops frames whose size differs from the one it was opened with, and fails quietly if the codec is
missing, so :class:`VideoWriter` checks both and raises :class:`~render.errors.VideoError`.
Outputs are written to a temporary file beside the target and renamed when complete
(:func:`mocap.atomic.atomic_path`).
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocap.atomic import atomic_path
from render.encoder import ProcessEncoder
from render.errors import VideoError
from render.hud import draw_text

__all__ = [
    "VideoInfo",
    "VideoWriter",
    "contact_sheet",
    "load_png",
    "read_video_frames",
    "read_video_info",
    "save_png",
    "write_video",
]


class VideoInfo(NamedTuple):
    n_frames: int
    width: int
    height: int
    fps: float


class VideoWriter:
    """Write RGB frames ``(height, width, 3) uint8`` to an MP4 file; use as a context manager.

    Frames are converted to BGR and encoded while the next one renders: in a separate process fed
    through shared memory (``encoder="process"``; moderngl keeps the GIL while it waits for llvmpipe,
    which would stall an encoder thread), or on a thread (``encoder="thread"``). ``"auto"`` (the
    default) takes the process from 640x360 up, where it pays for its start (~0.3 s).
    Either :meth:`write` a frame (copied), or take a :meth:`buffer`, fill it, and :meth:`submit` it
    (no copy: the renderer reads pixels straight into it). The file appears at ``path`` only when the
    writer closes without error.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], *, fourcc: str = "mp4v",
                 buffers: int = 4, encoder: str = "auto") -> None:
        width, height = int(size[0]), int(size[1])
        if width <= 0 or height <= 0 or width % 2 or height % 2:
            raise VideoError(f"{Path(path).name}: video size must be positive and even (yuv420 halves it), "
                             f"got {width}x{height}")
        if not fps > 0:
            raise VideoError(f"{Path(path).name}: fps must be positive, got {fps}")
        if encoder not in ("auto", "process", "thread"):
            raise VideoError(f"VideoWriter: encoder must be 'auto', 'process' or 'thread', got {encoder!r}")
        if encoder == "auto":
            encoder = "process" if width * height >= 640 * 360 else "thread"
        self.path, self.fps, self.size, self.fourcc = Path(path), float(fps), (width, height), fourcc
        self.encoder, self.n_buffers = encoder, max(2, int(buffers))
        self.n_frames = 0
        self._stack = contextlib.ExitStack()
        self._open = False
        self._proc: ProcessEncoder | None = None
        self._slot: dict[int, int] = {}  # id(buffer) -> shared-memory index
        self._error: BaseException | str | None = None
        self._thread: threading.Thread | None = None

    def _codec_error(self) -> VideoError:
        return VideoError(f"{self.path.name}: OpenCV could not open a {self.fourcc!r} video writer "
                          f"({self.size[0]}x{self.size[1]} at {self.fps:g} fps); the pip wheels of opencv "
                          f"encode 'mp4v' into .mp4 files")

    def __enter__(self) -> VideoWriter:
        tmp = self._stack.enter_context(atomic_path(self.path))
        try:
            if self.encoder == "process":
                self._proc = ProcessEncoder(str(tmp), self.fourcc, self.fps, self.size, self.n_buffers)
                if not self._proc.opened:
                    error = self._proc.error
                    self._proc.close()
                    raise self._codec_error() if error is None else VideoError(f"{self.path.name}: {error}")
                self._slot = {id(f): k for k, f in enumerate(self._proc.frames)}
            else:
                self._start_thread(tmp)
        except BaseException:
            self._stack.__exit__(*sys.exc_info())
            raise
        self._open = True
        return self

    def _start_thread(self, tmp: Path) -> None:
        import cv2

        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*self.fourcc), self.fps, self.size)
        if not writer.isOpened():
            raise self._codec_error()
        self._writer = writer
        self._free: queue.Queue[np.ndarray] = queue.Queue()
        for k in range(self.n_buffers):
            buf = np.empty((self.size[1], self.size[0], 3), np.uint8)
            self._slot[id(buf)] = k
            self._free.put(buf)
        self._todo: queue.Queue[np.ndarray | None] = queue.Queue()
        self._thread = threading.Thread(target=self._encode, name="video-encoder", daemon=True)
        self._thread.start()

    def _encode(self) -> None:
        import cv2

        bgr = np.empty((self.size[1], self.size[0], 3), np.uint8)
        while True:
            frame = self._todo.get()
            if frame is None:
                return
            try:
                if self._error is None:
                    cv2.cvtColor(frame, cv2.COLOR_RGB2BGR, dst=bgr)
                    self._writer.write(bgr)
            except BaseException as exc:  # noqa: BLE001 - the writer thread reports it on the next write or close
                self._error = exc
            finally:
                self._free.put(frame)

    def _check(self) -> None:
        if not self._open:
            raise VideoError(f"{self.path.name}: the writer is not open (use 'with VideoWriter(...) as w')")
        error = self._error or (self._proc.error if self._proc is not None else None)
        if error is not None:
            raise VideoError(f"{self.path.name}: encoding failed: {error}")

    def buffer(self) -> np.ndarray:
        """A free ``(height, width, 3) uint8`` frame to fill and pass to :meth:`submit`."""
        self._check()
        if self._proc is None:
            return self._free.get()
        k = self._proc.acquire()
        if k is None:
            self._check()
        return self._proc.frames[k]

    def submit(self, frame: np.ndarray) -> None:
        """Queue a frame obtained from :meth:`buffer` for encoding (do not touch it afterwards)."""
        self._check()
        k = self._slot.get(id(frame))
        if k is None:
            raise VideoError(f"{self.path.name}: submit() takes a frame from buffer(); use write() for others")
        if self._proc is None:
            self._todo.put(frame)
        else:
            self._proc.submit(k)
        self.n_frames += 1

    def write(self, frame: np.ndarray) -> None:
        """Queue a copy of ``frame (height, width, 3) uint8`` RGB; a frame of another size is an error."""
        frame = np.asarray(frame)
        w, h = self.size
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise VideoError(f"{self.path.name}: frame {self.n_frames} is {frame.dtype} {frame.shape}; the video "
                             f"is ({h}, {w}, 3) uint8 (OpenCV would drop it silently)")
        buf = self.buffer()
        np.copyto(buf, frame)
        self.submit(buf)

    def __exit__(self, exc_type: object, exc: BaseException | None, tb: object) -> None:
        written = self.n_frames
        if self._proc is not None:
            self._slot = {}
            written = self._proc.close()
            if exc is None and self._proc.error is not None:
                self._error = self._proc.error
        if self._thread is not None:
            self._todo.put(None)
            self._thread.join()
            self._writer.release()
        self._open = False
        error = None
        if exc is None and self._error is not None:
            error = VideoError(f"{self.path.name}: encoding failed: {self._error}")
        elif exc is None and self.n_frames == 0:
            error = VideoError(f"{self.path.name}: no frames were written")
        elif exc is None and written != self.n_frames:
            error = VideoError(f"{self.path.name}: {self.n_frames} frames submitted, {written} encoded")
        if error is not None:
            self._stack.__exit__(type(error), error, None)
            raise error
        self._stack.__exit__(exc_type, exc, tb)


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float, *, encoder: str = "auto") -> int:
    """Write RGB frames (all the size of the first) to ``path``; returns the number written."""
    it = iter(frames)
    try:
        first = np.asarray(next(it))
    except StopIteration:
        raise VideoError(f"{Path(path).name}: no frames to write") from None
    with VideoWriter(path, fps, (first.shape[1], first.shape[0]), encoder=encoder) as w:
        w.write(first)
        for f in it:
            w.write(f)
    return w.n_frames


def read_video_info(path: str | Path) -> VideoInfo:
    """Frame count (by decoding every frame: container counts can lie), size and rate of a video."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f"{Path(path).name}: OpenCV cannot open it as a video")
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        n = 0
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return VideoInfo(n, w, h, fps)


def read_video_frames(path: str | Path) -> list[np.ndarray]:
    """All frames of a video as RGB ``(H, W, 3) uint8`` arrays (for tests and small clips)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    finally:
        cap.release()
    return frames


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB ``(H, W, 3) uint8`` image as PNG, atomically."""
    import cv2

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise VideoError(f"{Path(path).name}: expected an (H, W, 3) uint8 RGB image, got {image.dtype} {image.shape}")
    path = Path(path)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(image[..., ::-1])):
            raise VideoError(f"{path.name}: OpenCV could not write the PNG")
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
