"""Shared fixtures.

Viewer (``retarget view``) fixtures, self-contained: ``viewer_browser`` (Debian's chromium driven by
playwright; playwright's own browsers are never downloaded) and ``viewer_walk`` (a short synthetic
walk of the ``human`` rig written as BVH and C3D).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

#: WebGL without a GPU: chromium's SwiftShader (a software rasteriser shipped with it)
VIEWER_CHROMIUM_ARGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                        "--no-sandbox")


@pytest.fixture(scope="session")
def viewer_browser():
    """A headless chromium (``$VIEWER_CHROMIUM`` or ``chromium`` on the PATH) under playwright, per session."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("the playwright package is not installed (pip install playwright; no browser download needed)")
    exe = os.environ.get("VIEWER_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe:
        pytest.skip("no chromium executable (apt-get install chromium, or set VIEWER_CHROMIUM)")
    from retarget.viewer.server import ViewerError, find_three

    try:
        find_three()
    except ViewerError as exc:
        pytest.skip(f"three.js is not installed: {exc}")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=list(VIEWER_CHROMIUM_ARGS))
        yield browser
        browser.close()


@pytest.fixture(scope="session")
def viewer_walk(tmp_path_factory) -> dict:
    """A 1 s walk of the standard ``human`` rig at 60 Hz: ``bvh``, ``c3d`` (its markers) paths, ``motion``, ``rig``."""
    from mocap.io import save
    from mocap.rigs import load_rig
    from mocap.synth import MotionSpec, make_motion

    rig = load_rig("human")
    motion = make_motion(MotionSpec("walk", seconds=1.0, rate=60.0), rng=3, subject=rig)
    folder: Path = tmp_path_factory.mktemp("viewer")
    bvh, c3d = folder / "walk.bvh", folder / "walk.c3d"
    save(motion, bvh)
    save(rig.markers.to_trajectories(motion.q, motion.rate), c3d)
    return {"bvh": bvh, "c3d": c3d, "motion": motion, "rig": rig, "folder": folder}
