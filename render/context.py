"""The headless OpenGL context (moderngl on EGL) and small helpers shared by the GL passes.

The context is created on first use, so ``import render`` works on machines without EGL;
:func:`gl_context` raises :class:`~render.errors.GLContextError` naming the packages to install.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from render.errors import EGL_PACKAGES, GLContextError

__all__ = ["gl_context", "mat4_bytes", "parking_framebuffer", "set_uniforms", "shader_source"]

_context = None


def gl_context(*, fresh: bool = False):  # -> moderngl.Context
    """The process's shared headless OpenGL 3.3+ context (created on first call), or a new one."""
    global _context
    if _context is not None and not fresh:
        return _context
    try:
        import moderngl

        # moderngl-stubs type every **settings value as a dict; the library takes a backend name
        ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    except Exception as exc:  # ImportError, or the EGL library/driver is missing or refused
        raise GLContextError(
            f"cannot create a headless OpenGL context through EGL ({type(exc).__name__}: {exc}). "
            f"Rendering needs EGL and Mesa's OpenGL drivers (llvmpipe runs on the CPU); on Debian or "
            f"Ubuntu install them with: apt-get install {' '.join(EGL_PACKAGES)}"
        ) from exc
    if not fresh:
        _context = ctx
    return ctx


_parking: dict[int, tuple[Any, Any]] = {}


def parking_framebuffer(ctx):
    """A 1x1 framebuffer that lives as long as the context, bound while others are released."""
    if id(ctx) not in _parking:
        _parking[id(ctx)] = (ctx, ctx.framebuffer(ctx.renderbuffer((1, 1))))
    return _parking[id(ctx)][1]


def shader_source(name: str) -> str:
    """The text of ``render/shaders/NAME``."""
    return (Path(__file__).with_name("shaders") / name).read_text(encoding="utf-8")


def mat4_bytes(m: np.ndarray) -> bytes:
    """Row-major numpy (4, 4) -> column-major float32 bytes for a GLSL mat4."""
    return np.ascontiguousarray(np.asarray(m, dtype=np.float32).T).tobytes()


def set_uniforms(prog, values: dict) -> None:
    """Set the uniforms of ``prog`` that exist (the GLSL compiler drops the unused ones)."""
    for name, value in values.items():
        member = prog.get(name, None)
        if member is not None:
            member.value = value
