"""Errors of the render package (part of the project's :class:`mocap.errors.MocapError` hierarchy)."""

from __future__ import annotations

import errno as _errno
import os
from pathlib import Path

from mocap.errors import MocapError

__all__ = ["EGL_PACKAGES", "GLContextError", "RenderError", "VideoError", "write_error"]

#: Debian/Ubuntu packages that provide headless OpenGL through EGL (Mesa's llvmpipe, no GPU needed).
EGL_PACKAGES = ("libegl1", "libgl1-mesa-dri", "libegl-mesa0")


class RenderError(MocapError):
    """Rendering could not be done as asked (bad camera size, too many lights, ...)."""


class GLContextError(RenderError):
    """No OpenGL context could be created; the message names the system packages to install."""


class VideoError(RenderError):
    """A video or image could not be written (codec missing, wrong frame size, a full disk, ...).

    ``errno`` is the operating system's error number when the cause was one (``errno.ENOSPC``), else None.
    """

    def __init__(self, message: str, *, errno: int | None = None) -> None:
        super().__init__(message)
        self.errno = errno


def write_error(path: str | Path, exc: OSError, what: str = "video") -> VideoError:
    """A :class:`VideoError` for an OS error while writing ``path``: says what failed, in words
    (a full disk, no permission, a directory in the way), and that nothing was left in place."""
    code = exc.errno if isinstance(exc.errno, int) else None
    reason = {
        _errno.ENOSPC: "the disk is full",
        _errno.EDQUOT: "the disk quota is exceeded",
        _errno.EACCES: "permission denied",
        _errno.EPERM: "permission denied",
        _errno.EROFS: "the file system is read-only",
        _errno.EISDIR: "a directory of that name is in the way",
        _errno.ENOTDIR: "a part of the path is a file, not a directory",
        _errno.EEXIST: "a part of the path is a file, not a directory",
        _errno.EFBIG: "the file is too large for the file system",
    }.get(code or -1)
    detail = os.strerror(code) if code else str(exc)
    text = f"{reason} ({detail})" if reason else detail
    return VideoError(f"{Path(path).name}: could not write the {what}: {text}; no file was left in its place",
                      errno=code)
