"""Writing preview videos: H.264 MP4 or VP9 WebM through PyAV, checked before they appear.

The format follows the extension (:func:`render.video_format.video_format`): ``.mp4`` is H.264
(``yuv420p``, index at the front: it plays in every browser), ``.webm`` is VP9, and ``mp4v`` through
OpenCV remains as a warned fallback. Frames are encoded while the next one renders, in a separate
process fed through shared memory (:mod:`render.encoder`) or on a thread.

A video that is not what was rendered never appears at its path: it is written to a temporary file
beside the target (:func:`mocap.atomic.atomic_path`), re-opened and checked
(:func:`render.video_check.check_video`: frames counted, last frame decoded, size, index first), and
only then renamed. Any failure -- the encoder's, the disk's (``ENOSPC``), the check's -- is one
:class:`~render.errors.VideoError` naming the file, with ``errno`` set for OS errors.
"""

from __future__ import annotations

import contextlib
import errno
import queue
import sys
import threading
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np

from mocap.atomic import atomic_path
from render.encoder import EncoderFailure, ProcessEncoder
from render.errors import VideoError, write_error
from render.frame_sink import FrameSink, open_sink
from render.stills import contact_sheet, load_png, save_png
from render.video_check import VideoInfo, check_video
from render.video_format import VideoFormat, video_format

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


def _failure(path: Path, error: BaseException | EncoderFailure) -> VideoError:
    """One :class:`VideoError` for whatever stopped the encoder (OS errors in words, with errno)."""
    if isinstance(error, VideoError):
        return error
    code = error.errno if isinstance(error, (OSError, EncoderFailure)) else None
    if isinstance(code, int) and code:
        return write_error(path, OSError(code, str(error)))
    return VideoError(f"{path.name}: encoding failed: {error}; no file was left in its place")


class VideoWriter:
    """Write RGB frames ``(height, width, 3) uint8`` to a video file; use as a context manager.

    ``codec`` is ``None`` (by extension: ``.mp4`` H.264, ``.webm`` VP9), ``"h264"``, ``"vp9"`` or
    ``"mp4v"`` (OpenCV's MPEG-4 part 2, which no browser plays: with a warning). ``encoder="process"``
    encodes in a separate process fed through shared memory (moderngl keeps the GIL while it waits
    for llvmpipe, which would stall an encoder thread), ``"thread"`` on a thread; ``"auto"`` takes
    the process from 640x360 up, where it pays for its start (~0.3 s).
    Either :meth:`write` a frame (copied), or take a :meth:`buffer`, fill it, and :meth:`submit` it
    (no copy: the renderer reads pixels straight into it). The file appears at ``path`` only when the
    writer closes without error and the file has passed :func:`~render.video_check.check_video`.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], *, codec: str | None = None,
                 buffers: int = 8, encoder: str = "auto") -> None:
        width, height = int(size[0]), int(size[1])
        if width <= 0 or height <= 0 or width % 2 or height % 2:
            raise VideoError(f"{Path(path).name}: video size must be positive and even (yuv420 halves it), "
                             f"got {width}x{height}")
        if not 0 < fps < 1000:
            raise VideoError(f"{Path(path).name}: fps must be positive and below 1000, got {fps}")
        if encoder not in ("auto", "process", "thread"):
            raise VideoError(f"VideoWriter: encoder must be 'auto', 'process' or 'thread', got {encoder!r}")
        if encoder == "auto":
            encoder = "process" if width * height >= 640 * 360 else "thread"
        self.path, self.fps, self.size = Path(path), float(fps), (width, height)
        self.format: VideoFormat = video_format(self.path, codec)
        self.encoder, self.n_buffers = encoder, max(2, int(buffers))
        self.n_frames = 0
        self.info: VideoInfo | None = None
        self._stack = contextlib.ExitStack()
        self._open = False
        self._tmp: Path | None = None
        self._proc: ProcessEncoder | None = None
        self._sink: FrameSink | None = None
        self._slot: dict[int, int] = {}  # id(buffer) -> buffer index
        self._error: BaseException | EncoderFailure | None = None
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Self:
        if self.path.is_dir():  # found now, not after the whole clip has been rendered
            raise write_error(self.path, IsADirectoryError(errno.EISDIR, "Is a directory"))
        try:
            self._tmp = self._stack.enter_context(atomic_path(self.path))
        except OSError as exc:
            raise write_error(self.path, exc) from None
        try:
            if self.encoder == "process":
                self._proc = ProcessEncoder(str(self._tmp), self.format, self.fps, self.size, self.n_buffers)
                self._slot = {id(f): k for k, f in enumerate(self._proc.frames)}
            else:
                self._start_thread(self._tmp)
        except BaseException:
            self._stack.__exit__(*sys.exc_info())
            raise
        self._open = True
        return self

    def _start_thread(self, tmp: Path) -> None:
        try:
            self._sink = open_sink(tmp, self.format, self.fps, self.size)
        except Exception as exc:  # noqa: BLE001 - FFmpeg's errors, as the encoder process reports them
            raise _failure(self.path, exc) from None
        self._free: queue.Queue[np.ndarray] = queue.Queue()
        for k in range(self.n_buffers):
            buf = np.empty((self.size[1], self.size[0], 3), np.uint8)
            self._slot[id(buf)] = k
            self._free.put(buf)
        self._todo: queue.Queue[np.ndarray | None] = queue.Queue()
        self._thread = threading.Thread(target=self._encode, name="video-encoder", daemon=True)
        self._thread.start()

    def _encode(self) -> None:
        assert self._sink is not None
        while True:
            frame = self._todo.get()
            if frame is None:
                return
            try:
                if self._error is None:
                    self._sink.write(frame)
            except BaseException as exc:  # noqa: BLE001 - reported on the next write or on close
                self._error = exc
            finally:
                self._free.put(frame)

    def _check(self) -> None:
        if not self._open:
            raise VideoError(f"{self.path.name}: the writer is not open (use 'with VideoWriter(...) as w')")
        error = self._error or (self._proc.error if self._proc is not None else None)
        if error is not None:
            raise _failure(self.path, error)

    def buffer(self) -> np.ndarray:
        """A free ``(height, width, 3) uint8`` frame to fill and pass to :meth:`submit`."""
        self._check()
        if self._proc is None:
            return self._free.get()
        k = self._proc.acquire()
        if k is None:
            self._check()
            raise VideoError(f"{self.path.name}: the encoder stopped")  # not reached: _check raises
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
                             f"is ({h}, {w}, 3) uint8")
        buf = self.buffer()
        np.copyto(buf, frame)
        self.submit(buf)

    def _finish(self, abort: bool) -> int | None:
        """Stop the encoder (finishing the file unless ``abort``); the frames it wrote, None if unknown."""
        written: int | None = None
        if self._proc is not None:
            self._slot = {}
            written = self._proc.close(abort=abort)
            if self._proc.error is not None and self._error is None:
                self._error = self._proc.error
        if self._thread is not None:
            self._todo.put(None)
            self._thread.join()
            assert self._sink is not None
            if abort or self._error is not None:
                self._sink.abort()
            else:
                try:
                    written = self._sink.close()
                except BaseException as exc:  # noqa: BLE001 - the muxer's last writes (index, faststart)
                    self._error = exc
        return written

    def _verify(self, written: int | None) -> VideoError | None:
        """The reason the temporary file must not become the video, or None."""
        if self._error is not None:
            return _failure(self.path, self._error)
        if self.n_frames == 0:
            return VideoError(f"{self.path.name}: no frames were written")
        if written != self.n_frames:
            return VideoError(f"{self.path.name}: {self.n_frames} frames submitted, {written} encoded; "
                              f"no file was left in its place")
        assert self._tmp is not None
        try:
            self.info = check_video(self._tmp, frames=self.n_frames, size=self.size,
                                    index_first=("movflags", "+faststart") in self.format.container_options)
        except VideoError as exc:
            return VideoError(str(exc).replace(self._tmp.name, self.path.name), errno=exc.errno)
        return None

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            written = self._finish(abort=exc is not None)
        except BaseException:
            self._open = False
            self._stack.__exit__(*sys.exc_info())
            raise
        self._open = False
        error = None if exc is not None else self._verify(written)
        if error is not None:
            self._stack.__exit__(type(error), error, None)
            raise error
        try:
            self._stack.__exit__(exc_type, exc, tb)
        except OSError as rename:  # the rename into place (a directory in the way, ...)
            if exc is not None:
                raise
            raise write_error(self.path, rename) from None


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float, *, codec: str | None = None,
                encoder: str = "auto") -> int:
    """Write RGB frames (all the size of the first) to ``path``; returns the number written."""
    it = iter(frames)
    try:
        first = np.asarray(next(it))
    except StopIteration:
        raise VideoError(f"{Path(path).name}: no frames to write") from None
    with VideoWriter(path, fps, (first.shape[1], first.shape[0]), codec=codec, encoder=encoder) as w:
        w.write(first)
        for f in it:
            w.write(f)
    return w.n_frames


def read_video_info(path: str | Path) -> VideoInfo:
    """Frame count (packets counted: container headers can lie), size and rate of a video (PyAV)."""
    return check_video(path)


def read_video_frames(path: str | Path) -> list[np.ndarray]:
    """All frames of a video as RGB ``(H, W, 3) uint8`` arrays (for tests and small clips; PyAV)."""
    import av

    try:
        with av.open(str(path)) as container:
            return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    except (av.error.FFmpegError, OSError) as exc:
        raise VideoError(f"{Path(path).name}: cannot read it as a video ({exc})") from None
