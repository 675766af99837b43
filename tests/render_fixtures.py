"""Fixtures for the render tests: ONE headless OpenGL context, checked for errors around each test.

Import them into a test module (``from render_fixtures import gl_ctx, gl``). Without EGL the GL tests
skip, saying why -- unless ``CI`` or ``RENDER_REQUIRE_GL`` is set, where a missing context fails.
"""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def gl_ctx():
    """The process's shared moderngl context (made once)."""
    from render.errors import GLContextError
    from render.gl import gl_context

    try:
        return gl_context()
    except GLContextError as exc:
        if os.environ.get("CI") or os.environ.get("RENDER_REQUIRE_GL"):
            raise
        pytest.skip(f"no headless OpenGL context: {exc}")


@pytest.fixture
def gl(gl_ctx):
    """The context, with ``ctx.error`` checked before and after the test (it also clears the flag)."""
    before = gl_ctx.error
    assert before == "GL_NO_ERROR", f"a GL error was pending before the test: {before}"
    yield gl_ctx
    after = gl_ctx.error
    assert after == "GL_NO_ERROR", f"the test left a GL error: {after}"
