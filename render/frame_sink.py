"""Encoders that take RGB frames one at a time: PyAV (H.264, VP9) and OpenCV (the ``mp4v`` fallback).

Both run wherever the frames are encoded: in the encoder process (:mod:`render.encode_worker`) or
on the writer's thread (:class:`render.video.VideoWriter`). Their errors propagate: an ``OSError``
from the disk (ENOSPC, EIO) raised by FFmpeg's muxer, including the final rewrite that moves the MP4
index to the front, reaches the caller with its ``errno``. OpenCV reports no write error at all,
which is why every video is re-read after writing (:mod:`render.video_check`).
"""

from __future__ import annotations

import contextlib
from fractions import Fraction
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from render.errors import VideoError
from render.video_format import VideoFormat

__all__ = ["FrameSink", "OpenCVSink", "PyAVSink", "frame_rate", "open_sink"]

# BT.601 limited range: what cv2.COLOR_RGB2YUV_I420 produces (white -> Y 235), tagged in the stream
# so that players use the same matrix back (AVCOL_SPC_SMPTE170M, AVCOL_RANGE_MPEG; BT.709 primaries
# and transfer, i.e. those of sRGB content).
_COLORSPACE, _RANGE, _PRIMARIES, _TRC = 6, 1, 1, 1


def frame_rate(fps: float) -> Fraction:
    """``fps`` as the exact fraction FFmpeg's time bases use (29.97 -> 2997/100, 24 -> 24)."""
    return Fraction(fps).limit_denominator(1001)


class FrameSink(Protocol):
    def write(self, rgb: np.ndarray) -> None:
        """Encode one ``(H, W, 3) uint8`` RGB frame."""

    def close(self) -> int:
        """Finish the file; the number of frames written."""

    def abort(self) -> None:
        """Stop without finishing the file (after an error); never raises."""


class PyAVSink:
    """H.264 or VP9 through PyAV: RGB -> I420 with OpenCV (SIMD, ~1 ms at 1280x720, a fifth of
    FFmpeg's swscale from ``rgb24``), then FFmpeg's encoder and muxer."""

    def __init__(self, path: str | Path, fmt: VideoFormat, fps: float, size: tuple[int, int],
                 threads: int = 1) -> None:
        import av

        w, h = size
        rate = frame_rate(fps)
        self._av = av
        self._container: Any = av.open(str(path), "w", format=fmt.container, options=dict(fmt.container_options))
        try:
            stream: Any = self._container.add_stream(fmt.encoder, rate=rate, options=dict(fmt.options))
            stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
            cc: Any = stream.codec_context
            # one encoder thread: the renderer's llvmpipe threads use the other core
            cc.thread_count = threads
            cc.gop_size = max(1, round(fmt.keyframe_seconds * float(rate)))
            cc.colorspace, cc.color_range, cc.color_primaries, cc.color_trc = _COLORSPACE, _RANGE, _PRIMARIES, _TRC
        except BaseException:
            self.abort()
            raise
        self._stream: Any = stream
        self._time_base = 1 / rate
        self._yuv = np.empty((h * 3 // 2, w), np.uint8)
        self.n = 0

    def write(self, rgb: np.ndarray) -> None:
        import cv2

        cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420, dst=self._yuv)
        frame = self._av.VideoFrame.from_ndarray(self._yuv, format="yuv420p")
        frame.pts, frame.time_base = self.n, self._time_base
        frame.colorspace, frame.color_range = _COLORSPACE, _RANGE
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.n += 1

    def close(self) -> int:
        try:
            for packet in self._stream.encode(None):
                self._container.mux(packet)
        except BaseException:
            self.abort()
            raise
        container, self._container = self._container, None
        container.close()  # writes the index (and, with +faststart, rewrites the file): may fail too
        return self.n

    def abort(self) -> None:
        container, self._container = getattr(self, "_container", None), None
        if container is not None:
            with contextlib.suppress(Exception):  # already failing; the file is discarded
                container.close()


class OpenCVSink:
    """``mp4v`` through ``cv2.VideoWriter`` (the fallback; it drops write errors silently)."""

    def __init__(self, path: str | Path, fmt: VideoFormat, fps: float, size: tuple[int, int]) -> None:
        import cv2

        self._writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fmt.encoder), float(fps), size)
        if not self._writer.isOpened():
            raise VideoError(f"{Path(path).name}: OpenCV could not open a {fmt.encoder!r} video writer "
                             f"({size[0]}x{size[1]} at {fps:g} fps)")
        self._bgr = np.empty((size[1], size[0], 3), np.uint8)
        self.n = 0

    def write(self, rgb: np.ndarray) -> None:
        import cv2

        cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR, dst=self._bgr)
        self._writer.write(self._bgr)
        self.n += 1

    def close(self) -> int:
        self._writer.release()
        return self.n

    def abort(self) -> None:
        self._writer.release()


def open_sink(path: str | Path, fmt: VideoFormat, fps: float, size: tuple[int, int]) -> FrameSink:
    """The encoder of ``fmt`` writing ``size = (width, height)`` frames at ``fps`` to ``path``."""
    if fmt.backend == "pyav":
        return PyAVSink(path, fmt, fps, size)
    return OpenCVSink(path, fmt, fps, size)
