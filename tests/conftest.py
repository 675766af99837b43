"""Fixtures shared by the test modules: a tiny full-able disk, and a headless Chromium with a local web server.

- ``tiny_disk(kib)``: a freshly mounted tmpfs of ``kib`` KiB (unmounted afterwards), for "disk full"
  tests. Mounting needs root (CAP_SYS_ADMIN); elsewhere the test is skipped, saying so.
- ``chromium``: Debian's ``chromium`` driven by Playwright (never Playwright's own browser downloads);
  skipped, saying which part is missing, when the browser or the ``playwright`` package is absent.
- ``web_server(directory)``: serves a directory on 127.0.0.1 from a thread; returns the base URL.
- ``shared_data``: ``../shared/data`` beside the repository (real corpora, OpenSim trials) for the slow
  tests that read it; skipped, saying so, where it is absent.
- ``blender``: runs Blender's own importers (PyPI's ``bpy`` in ``.venv-blender``, made by ``./dev.sh
  setup``) on a file and returns the joint positions it plays; skipped, saying why, without it.
- ``viewer_browser``: chromium with software WebGL (SwiftShader) for the viewer's page;
  ``viewer_walk``: a 1 s synthetic walk of the ``human`` rig as BVH and C3D.
- ``written_samples``: small files of every format as the project writes them (fuzz seeds).
- ``dirty_walk`` / ``cleaned_walk``: a 3 s synthetic walk with noise, gaps, swaps and spikes and its
  truth; the same after :func:`mocap.clean.clean_trajectories`.
- ``gl_ctx`` / ``gl``: ONE headless OpenGL context for the session, checked for errors around each test
  (``gl``). Without EGL the GL tests skip, saying why — unless ``CI`` or ``RENDER_REQUIRE_GL`` is set,
  where a missing context fails.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from support.paths import shared_data_dir


@pytest.fixture
def tiny_disk(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[[int], Path]]:
    """A factory: ``tiny_disk(kib)`` mounts a tmpfs of ``kib`` KiB and returns its directory."""
    mounted: list[Path] = []

    def mount(kib: int) -> Path:
        where = tmp_path_factory.mktemp("tiny_disk")
        if os.geteuid() != 0 or shutil.which("mount") is None:
            pytest.skip("mounting a small tmpfs (a disk that fills up) needs root and mount(8)")
        run = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={int(kib)}k", "tmpfs", str(where)],
                             check=False, capture_output=True, text=True)
        if run.returncode:
            pytest.skip(f"cannot mount a tmpfs here: {run.stderr.strip() or run.returncode}")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", "-l", str(where)], check=False, capture_output=True)


def chromium_executable() -> str | None:
    """The system Chromium: ``$CHROMIUM``, else ``chromium`` or ``chromium-browser`` on the PATH."""
    for name in (os.environ.get("CHROMIUM"), "chromium", "chromium-browser"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="session")
def playwright_driver():
    """The one Playwright (sync API) of the session: a second ``sync_playwright()`` cannot start while
    one is open, so every browser fixture launches its browser from this one."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("the playwright Python package is not installed (pip install playwright)")
    with sync_playwright() as p:
        yield p


@pytest.fixture(scope="session")
def chromium(playwright_driver):
    """A headless Playwright ``Browser`` running the system Chromium (autoplay allowed)."""
    exe = chromium_executable()
    if exe is None:
        pytest.skip("Debian's chromium is not installed (apt-get install -y chromium; ./dev.sh setup does it)")
    args = ["--autoplay-policy=no-user-gesture-required"]
    if os.geteuid() == 0:  # Chromium refuses to start its sandbox as root
        args.append("--no-sandbox")
    browser = playwright_driver.chromium.launch(executable_path=exe, args=args, headless=True)
    try:
        yield browser
    finally:
        browser.close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args: object) -> None:  # keep the test output clean
        pass


@pytest.fixture
def web_server() -> Iterator[Callable[[Path], str]]:
    """A factory: ``web_server(directory)`` serves it on 127.0.0.1 (a free port) and returns the base URL."""
    servers: list[http.server.ThreadingHTTPServer] = []

    def serve(directory: Path) -> str:
        handler = functools.partial(_QuietHandler, directory=str(directory))
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=server.serve_forever, name="test-web-server", daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_address[1]}"

    yield serve
    for server in servers:
        server.shutdown()
        server.server_close()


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


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared real-data folder (corpora, OpenSim trials); skips the test, saying so, when it is absent."""
    path = shared_data_dir()
    if path is None:
        pytest.skip("the shared data folder ../shared/data (next to the repository) is not on this machine")
    return path


BLENDER_SCRIPT = Path(__file__).parent / "blender" / "dump_heads.py"


def _blender_python() -> tuple[Path | None, str]:
    """The Python of the Blender virtualenv (``./dev.sh setup`` makes it), or None and why not."""
    venv = Path(os.environ.get("BLENDER_VENV", ROOT / ".venv-blender"))
    py = venv / "bin" / "python"
    if not py.exists():
        return None, (f"Blender (PyPI's bpy) is not installed in {venv}: ./dev.sh setup installs it where a "
                      "Python 3.13 or 3.11 exists and PyPI serves bpy")
    proc = subprocess.run([str(py), "-c", "import bpy"], check=False, capture_output=True,
                          text=True, timeout=120)
    if proc.returncode:
        return None, f"bpy does not import in {venv}: {proc.stderr.strip().splitlines()[-1:]}"
    return py, ""


class Blender:
    """Runs ``tests/blender/dump_heads.py`` in the Blender virtualenv: Blender's importers, defaults."""

    def __init__(self, python: Path):
        self.python = python

    def dump(self, path: Path, names, times=None, *, timeout: float = 600) -> dict:
        """Joint world positions as Blender plays ``path`` (see the script); raises on an import error."""
        req = path.with_suffix(path.suffix + ".request.json")
        out = path.with_suffix(path.suffix + ".blender.json")
        req.write_text(json.dumps({"file": str(path), "names": list(names),
                                   "times": [float(t) for t in times] if times is not None else None}))
        proc = subprocess.run([str(self.python), str(BLENDER_SCRIPT), str(req), str(out)],
                              check=False, capture_output=True, text=True, timeout=timeout)
        if proc.returncode:
            raise RuntimeError(f"Blender failed on {path.name}:\n{proc.stderr[-3000:]}")
        return json.loads(out.read_text())


@pytest.fixture(scope="session")
def blender() -> Blender:
    py, why = _blender_python()
    if py is None:
        pytest.skip(why)
    return Blender(py)


#: Chromium as it runs without a GPU: WebGL by SwiftShader (a software rasteriser shipped with it), the
#: page composited in software (compositing forced onto SwiftShader cost 20-30 ms per frame);
#: bench/viewer_latency.py uses the same flags
VIEWER_CHROMIUM_ARGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                        "--disable-gpu-compositing", "--no-sandbox")


@pytest.fixture(scope="session")
def viewer_browser(playwright_driver):
    """A headless chromium (``$VIEWER_CHROMIUM`` or ``chromium`` on the PATH) for the viewer's WebGL pages."""
    exe = os.environ.get("VIEWER_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe:
        pytest.skip("no chromium executable (apt-get install chromium, or set VIEWER_CHROMIUM)")
    from retarget.viewer.server import ViewerError, find_three

    try:
        find_three()
    except ViewerError as exc:
        pytest.skip(f"three.js is not installed: {exc}")
    browser = playwright_driver.chromium.launch(executable_path=exe, args=list(VIEWER_CHROMIUM_ARGS))
    try:
        yield browser
    finally:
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


@pytest.fixture(scope="session")
def dirty_walk():
    """A 3 s synthetic walk at 120 Hz with σ 2 mm noise, 10 % gaps, 3 swaps and 12 spikes, and its truth."""
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize

    spec = CaptureSpec(motion=MotionSpec("walk", seconds=3.0),
                       artifacts=ArtifactSpec(noise_mm=2.0, gap_fraction=0.10, long_gap_share=0.3,
                                              long_gap_seconds=(0.5, 1.0), swaps=3, spikes=12))
    return synthesize(spec, rng=3)


@pytest.fixture(scope="session")
def cleaned_walk(dirty_walk):
    """:func:`mocap.clean.clean_trajectories` of ``dirty_walk`` with its true marker set and poses."""
    from mocap.clean import clean_trajectories

    traj, truth = dirty_walk
    return clean_trajectories(traj, marker_set=truth.subject().markers, q=truth.q)


@pytest.fixture(scope="session")
def written_samples() -> dict[str, bytes]:
    """Small files as the project writes them (C3D, TRC, BVH, MOT, glTF, GLB), by name; ~3 s to make."""
    from mocap.io.fuzzing import written_samples

    return written_samples()
