"""Write-then-rename, so that an interrupted program never leaves a half-written output; and what an
OS error while writing means, in words (:func:`write_failure_text`).

An ``OSError`` raised while writing through :func:`atomic_path` names the output asked for in its
``filename`` (not the temporary file), so the message about a full disk names the right file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["TEMP_PREFIX", "WRITE_REASONS", "atomic_path", "atomic_write_bytes", "atomic_write_text",
           "os_error_reason", "write_failure_text"]

#: Temporary outputs start with this prefix, so a resumed batch can find and delete leftovers.
TEMP_PREFIX = ".tmp-"

#: What an OS error number means for an output, in words (the system's own text follows in brackets).
WRITE_REASONS = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.EROFS: "the file system is read-only",
    errno.EISDIR: "a directory of that name is in the way",
    errno.ENOTDIR: "a part of the path is a file, not a directory",
    errno.EEXIST: "a part of the path is a file, not a directory",
    errno.EFBIG: "the file is too large for the file system",
    errno.ENOENT: "no file can be created there",
}


def os_error_reason(exc: OSError) -> str:
    """Why ``exc`` stopped a write, in words: ``"the disk is full (No space left on device)"``."""
    code = exc.errno if isinstance(exc.errno, int) else None
    detail = exc.strerror or (os.strerror(code) if code else str(exc))
    reason = WRITE_REASONS.get(code or -1)
    return f"{reason} ({detail})" if reason else str(detail)


def write_failure_text(exc: OSError) -> str:
    """``"cannot write FILE: REASON"`` for an OS error while writing (FILE from ``exc.filename``)."""
    name = exc.filename
    where = f"cannot write {os.fsdecode(name)}" if isinstance(name, (str, bytes, os.PathLike)) \
        else "cannot write an output"
    return f"{where}: {os_error_reason(exc)}"


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` if the block succeeds.

    The temporary file keeps the target's suffix (``.tmp-xxxx.mp4``) because some writers (OpenCV)
    choose the format by extension. On any exception the temporary file is removed and the target is
    left as it was.
    """
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=TEMP_PREFIX, suffix=target.suffix, dir=target.parent)
    except OSError as exc:
        _name_target(exc, target)
        raise
    os.close(fd)
    tmp = Path(name)
    # mkstemp makes the file private (0600); outputs should get the usual permissions
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if isinstance(exc, OSError):
            _name_target(exc, target, tmp)
        raise


def _name_target(exc: OSError, target: Path, tmp: Path | None = None) -> None:
    """``exc`` naming ``target`` where it named nothing, a folder on the way or the temporary file: a
    message about a full disk or a directory in the way names the output asked for, not ``.tmp-x1y2``.
    ``tmp`` None: the error came from making the folder or the temporary file, all on the way to ``target``."""
    if tmp is None or exc.filename is None or str(exc.filename) in (str(tmp), str(target.parent)):
        exc.filename, exc.filename2 = str(target), None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(target: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    atomic_write_bytes(target, text.encode("utf-8"))
