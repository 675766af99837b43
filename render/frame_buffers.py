"""Shared-memory frame buffers that never outlive their run.

Segments are named ``mocap-render-<pid>-<token>-<k>`` after the process that made them. They are
unlinked on every exit path of their owner (close, an exception, garbage collection, interpreter
exit); a process killed outright (SIGKILL, the OOM killer) cannot do that, so every new set of
buffers first removes the segments of owners that are no longer alive (:func:`remove_stale_segments`).
Linux lists POSIX shared memory in ``/dev/shm``; where there is no such directory nothing is listed.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import weakref
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np

__all__ = ["SEGMENT_PREFIX", "FrameBuffers", "remove_stale_segments", "segment_owner"]

SEGMENT_PREFIX = "mocap-render-"
_NAME = re.compile(re.escape(SEGMENT_PREFIX) + r"(\d+)-[0-9a-f]+-\d+$")
SHM_DIR = Path("/dev/shm")


def segment_owner(name: str) -> int | None:
    """The pid in a segment name made here, or None for other names."""
    m = _NAME.match(name)
    return int(m.group(1)) if m else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def remove_stale_segments(directory: str | Path = SHM_DIR) -> list[str]:
    """Unlink this project's segments whose owning process is gone; returns their names.

    A reused pid keeps its segments until that process ends too: they are never taken from a live one.
    """
    directory = Path(directory)
    removed: list[str] = []
    try:
        names = sorted(p.name for p in directory.iterdir())
    except OSError:
        return removed
    for name in names:
        pid = segment_owner(name)
        if pid is None or pid == os.getpid() or _alive(pid):
            continue
        with contextlib.suppress(FileNotFoundError, PermissionError):
            (directory / name).unlink()
            removed.append(name)
    return removed


def _release(segments: list[shared_memory.SharedMemory]) -> None:
    """Close and unlink ``segments`` (idempotent; runs from close, a finaliser or at exit)."""
    while segments:
        s = segments.pop()
        with contextlib.suppress(BufferError):  # a view is still held: the segment is unlinked anyway
            s.close()
        with contextlib.suppress(FileNotFoundError):
            s.unlink()


class FrameBuffers:
    """``count`` shared ``(height, width, 3) uint8`` frames, made by this process and unlinked by it.

    ``frames[k]`` is a NumPy view of segment ``names[k]``. :meth:`release` (also run when the object
    is collected and at interpreter exit) unlinks them all; stale segments of dead runs are removed
    before new ones are made.
    """

    def __init__(self, count: int, width: int, height: int) -> None:
        remove_stale_segments()
        token = secrets.token_hex(4)
        self._segments: list[shared_memory.SharedMemory] = []
        self._finalizer = weakref.finalize(self, _release, self._segments)
        try:
            for k in range(count):
                name = f"{SEGMENT_PREFIX}{os.getpid()}-{token}-{k}"
                self._segments.append(shared_memory.SharedMemory(name=name, create=True, size=width * height * 3))
        except BaseException:
            self.release()
            raise
        self.names = [s.name for s in self._segments]
        self.frames = [np.ndarray((height, width, 3), np.uint8, buffer=s.buf) for s in self._segments]

    def release(self) -> None:
        """Drop the views and unlink every segment (idempotent)."""
        self.frames = []
        self._finalizer()
