"""Encoding video frames in a separate process, fed through shared memory.

moderngl holds the GIL while llvmpipe renders and while it reads pixels back, so an encoder *thread*
in the rendering process stalls whenever the renderer waits for the rasteriser. An encoder process
does not: the renderer reads each frame straight into a shared-memory buffer (no copy), writes its
index to the encoder's stdin, and reads it back from the encoder's stdout once it is encoded.

The process is ``python -m render.encode_worker`` started with :mod:`subprocess` (not
:mod:`multiprocessing`, whose "spawn" would re-run the user's main script in the child). The buffers
(:class:`render.frame_buffers.FrameBuffers`) belong to this process and are unlinked whatever happens.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

from render.frame_buffers import FrameBuffers
from render.video_format import VideoFormat

__all__ = ["INDEX", "EncoderFailure", "ProcessEncoder"]

INDEX = struct.Struct("<i")  # parent -> child: a buffer index, or -1 to finish


@dataclasses.dataclass(frozen=True)
class EncoderFailure:
    """What went wrong in the encoder: a message and, for OS errors (ENOSPC, EIO), their errno."""

    message: str
    errno: int | None = None

    def __str__(self) -> str:
        return self.message


class ProcessEncoder:
    """``buffers`` shared RGB frames and a process encoding them to ``path`` in format ``fmt``."""

    def __init__(self, path: str, fmt: VideoFormat, fps: float, size: tuple[int, int], buffers: int = 8) -> None:
        w, h = size
        self._buffers = FrameBuffers(buffers, w, h)
        self.frames: list[np.ndarray] = self._buffers.frames
        self.error: EncoderFailure | None = None
        self._free = list(range(buffers))
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])  # so that the child finds this very package
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        job = {"path": path, "format": dataclasses.asdict(fmt), "fps": float(fps), "width": w, "height": h,
               "buffers": self._buffers.names}
        try:
            self._proc = subprocess.Popen([sys.executable, "-m", "render.encode_worker", json.dumps(job)],
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        except BaseException:
            self._buffers.release()
            raise
        # not waiting for "opened": the renderer fills the free buffers while the child imports
        # PyAV and NumPy (~0.5 s); a failure to open arrives as an error line when it is first read

    def _expect(self, kind: str) -> str | None:
        """Read messages until one of ``kind``; buffers freed meanwhile are kept. None after an error."""
        assert self._proc.stdout is not None
        while True:
            line = self._proc.stdout.readline().decode("utf-8", "replace").strip()
            if not line:
                self.error = self.error or EncoderFailure(f"the encoder process ended (exit code {self._proc.poll()})")
                return None
            word, _, rest = line.partition(" ")
            if word == "free":
                self._free.append(int(rest))
                if kind == "free":
                    return rest
            elif word == "error":
                code, _, text = rest.partition(" ")
                self.error = EncoderFailure(text, int(code) or None)
                return None
            elif word == kind:
                return rest

    def acquire(self) -> int | None:
        """Index of a free buffer (waits for the encoder if all are queued); None after an error."""
        if not self._free and self._expect("free") is None:
            return None
        return self._free.pop()

    def submit(self, index: int) -> None:
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(INDEX.pack(index))
            self._proc.stdin.flush()
        except OSError:
            if self._expect("closed") is None and self.error is None:  # the child's own message, if any
                self.error = EncoderFailure("the encoder process ended early")

    def close(self, *, abort: bool = False) -> int | None:
        """Finish encoding (or, with ``abort``, stop the process); frames written, None after an error.

        The shared memory is released on every path, even if waiting for the process is interrupted.
        """
        n = None
        try:
            if not abort and self.error is None:
                if self._proc.poll() is None:
                    self.submit(-1)
                # a child that has already ended (a full disk) left its error line unread: read it now
                done = self._expect("closed")
                n = None if done is None else int(done)
            elif self._proc.poll() is None:
                self._proc.kill()
            for pipe in (self._proc.stdin, self._proc.stdout):
                if pipe is not None:
                    with contextlib.suppress(OSError):  # the child is gone: a broken pipe
                        pipe.close()
            try:
                self._proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        finally:
            self.frames = []
            self._buffers.release()
        return n
