"""glibc's malloc thresholds for a batch worker: large blocks kept for reuse, not handed back at once.

A clip's arrays are megabytes (``(frames, joints, 3, 3)`` transforms, Jacobians), allocated and freed
many times a clip. glibc gives a block above its *mmap threshold* its own ``mmap``, which the kernel
zero-fills page by page on first use and takes back when it is freed; it raises that threshold only
up to the blocks freed so far, and it hands the top of the heap back whenever more than twice the
threshold is free there. Dask's nanny also starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``), which freezes the mmap threshold at 128 KiB: every such
array is then a fresh ``mmap``. The demo walk's transfer took 0.46 s so against 0.40 s, and a clip on
a Dask worker ~25 % longer than in the process pool.

:func:`reuse_large_blocks` sets the mmap threshold to 32 MiB (the ceiling glibc's own dynamic
threshold reaches on 64-bit systems) and the trim threshold to twice that (glibc's own rule), once per
process, where the C library is glibc. A worker then keeps up to 64 MiB of freed memory for reuse: a
10 s clip ran in 1.86-1.90 s against 1.95-1.96 s with glibc's adapting thresholds.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["MMAP_THRESHOLD", "reuse_large_blocks"]

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters (<malloc.h>)
#: bytes; blocks below it come from the heap and are reused
MMAP_THRESHOLD = 32 * 1024 * 1024
_done: list[bool] = []


def reuse_large_blocks() -> bool:
    """Set glibc's mmap and trim thresholds (module docstring); True if it did so now. Idempotent; a
    no-op where the C library is not glibc."""
    if _done:
        return False
    _done.append(True)
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc (musl, macOS): its allocator is left alone
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD))
