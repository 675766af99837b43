"""Errors of the render package (part of the project's :class:`mocap.errors.MocapError` hierarchy)."""

from __future__ import annotations

from mocap.errors import MocapError

__all__ = ["EGL_PACKAGES", "GLContextError", "RenderError", "VideoError"]

#: Debian/Ubuntu packages that provide headless OpenGL through EGL (Mesa's llvmpipe, no GPU needed).
EGL_PACKAGES = ("libegl1", "libgl1-mesa-dri", "libegl-mesa0")


class RenderError(MocapError):
    """Rendering could not be done as asked (bad camera size, too many lights, ...)."""


class GLContextError(RenderError):
    """No OpenGL context could be created; the message names the system packages to install."""


class VideoError(RenderError):
    """A video or image could not be written (codec missing, wrong frame size, ...)."""
