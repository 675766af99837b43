"""Encoding video frames in a separate process, fed through shared memory.

moderngl holds the GIL while llvmpipe renders and while it reads pixels back, so an encoder *thread*
in the rendering process stalls whenever the renderer waits for the rasteriser. An encoder process
does not: the renderer reads each frame straight into a shared-memory buffer (no copy), writes its
index to the encoder's stdin, and reads it back from the encoder's stdout once OpenCV has encoded it.

The process is ``python -m render.encode_worker`` started with :mod:`subprocess` (not
:mod:`multiprocessing`, whose "spawn" would re-run the user's main script in the child).
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np

__all__ = ["INDEX", "ProcessEncoder"]

INDEX = struct.Struct("<i")  # parent -> child: a buffer index, or -1 to finish


class ProcessEncoder:
    """``buffers`` shared ``(h, w, 3) uint8`` RGB frames and a process encoding them to ``path``."""

    def __init__(self, path: str, fourcc: str, fps: float, size: tuple[int, int], buffers: int = 4) -> None:
        w, h = size
        self._shms = [shared_memory.SharedMemory(create=True, size=w * h * 3) for _ in range(buffers)]
        self.frames = [np.ndarray((h, w, 3), np.uint8, buffer=s.buf) for s in self._shms]
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])  # so that the child finds this very package
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        args = [sys.executable, "-m", "render.encode_worker", path, fourcc, repr(float(fps)), str(w), str(h),
                *[s.name for s in self._shms]]
        self._proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._free = list(range(buffers))
        self.error: str | None = None
        self.opened = self._expect("opened") == "1"

    def _expect(self, kind: str) -> str | None:
        """Read messages until one of ``kind``; buffers freed meanwhile are kept. None after an error."""
        while True:
            line = self._proc.stdout.readline().decode("utf-8", "replace").strip()
            if not line:
                self.error = self.error or f"the encoder process ended (exit code {self._proc.poll()})"
                return None
            word, _, rest = line.partition(" ")
            if word == "free":
                self._free.append(int(rest))
                if kind == "free":
                    return rest
            elif word == "error":
                self.error = rest
                return None
            elif word == kind:
                return rest

    def acquire(self) -> int | None:
        """Index of a free buffer (waits for the encoder if all are queued); None after an error."""
        if not self._free and self._expect("free") is None:
            return None
        return self._free.pop()

    def submit(self, index: int) -> None:
        try:
            self._proc.stdin.write(INDEX.pack(index))
            self._proc.stdin.flush()
        except OSError:
            self.error = self.error or "the encoder process ended early"

    def close(self) -> int | None:
        """Finish encoding; the number of frames written, or None after an error."""
        n = None
        if self.error is None and self._proc.poll() is None:
            self.submit(-1)
            done = self._expect("closed")
            n = None if done is None else int(done)
        for pipe in (self._proc.stdin, self._proc.stdout):
            try:
                pipe.close()
            except OSError:
                pass
        try:
            self._proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self.frames = []
        for s in self._shms:
            try:
                s.close()
            except BufferError:  # a view of the buffer is still held; the segment is unlinked anyway
                pass
            s.unlink()
        self._shms = []
        return n
