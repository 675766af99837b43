"""glibc's malloc thresholds in a batch worker that was started with them fixed (Dask's nanny).

Dask's nanny starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``), so that freed memory goes back to the OS soon. Setting a
glibc malloc threshold also stops glibc from raising its mmap threshold as the program frees large
blocks: it stays at 128 KiB, so every numpy temporary above that (a clip's ``(frames, joints, 3, 3)``
arrays are megabytes) is a fresh ``mmap``, zero-filled by the kernel page by page on first use and
unmapped again when it is freed. The demo walk's transfer took 0.46 s so against 0.40 s.

:func:`reuse_large_blocks` sets the mmap threshold to 32 MiB (the ceiling glibc's own dynamic
threshold reaches on 64-bit systems) and the trim threshold to twice that (glibc's own rule), once per
process, only where such a variable is set and the C library is glibc. The worker then keeps up to
64 MiB of freed memory for reuse instead of returning it at once.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["FIXED_THRESHOLD_VARIABLES", "reuse_large_blocks"]

#: Environment variables with which glibc fixes its malloc thresholds (and stops adapting them).
FIXED_THRESHOLD_VARIABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_")

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters (<malloc.h>)
MMAP_THRESHOLD = 32 * 1024 * 1024
_done: list[bool] = []


def reuse_large_blocks(environ: dict | None = None) -> bool:
    """Raise glibc's mmap and trim thresholds if the process started with fixed ones (module
    docstring); True if it did so now. Idempotent; a no-op without glibc or without such a variable."""
    env = os.environ if environ is None else environ
    if _done or not any(v in env for v in FIXED_THRESHOLD_VARIABLES):
        return False
    _done.append(True)
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl, macOS): nothing to undo
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD))
