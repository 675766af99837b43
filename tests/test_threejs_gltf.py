"""The project's glTF exports play in three.js within the key bound, in a real browser.

The same walk as :mod:`test_blender_gltf` (fitted on ``human``, transferred to ``game``) is reduced to
keys at 10 mm with each interpolation and exported. A page served from 127.0.0.1 loads each file with
three.js's own ``GLTFLoader`` (from npm, as the viewer uses it) in Debian's Chromium (headless,
through Playwright), plays its clip with an ``AnimationMixer`` at every original frame time and
returns every joint's world position. Those must be within the tolerance (+0.1 mm) of the dense
motion at every frame. Keys written as they are (``curves="keys"``) must play as their own
reconstruction, since three.js uses the file's tangents (the contrast with Blender, which drops them).
Slow; skipped only where chromium, playwright or three.js cannot be installed.
"""

from __future__ import annotations

import functools
import http.server
import threading
from pathlib import Path

import numpy as np
import pytest

from mocap.io.gltf import save_gltf
from mocap.kinematics import joint_positions
from mocap.rigs import load_rig
from mocap.units import YUP_FROM_ZUP

pytestmark = pytest.mark.slow

TOLERANCE = 0.010  # metres, the key bound
FLOAT_TOL = 2e-6  # float32 in the file and in three.js's tracks

PAGE = """<!doctype html><html><head><meta charset="utf-8">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
                                      "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
window.play = async (url, names, times) => {
  const gltf = await new GLTFLoader().loadAsync(url);
  const scene = gltf.scene;
  const mixer = new THREE.AnimationMixer(scene);
  const action = mixer.clipAction(gltf.animations[0]);
  action.setLoop(THREE.LoopOnce); action.clampWhenFinished = true; action.play();
  const nodes = names.map(n => scene.getObjectByName(THREE.PropertyBinding.sanitizeNodeName(n)) || null);
  const missing = names.filter((n, i) => nodes[i] === null);
  const out = [];
  const p = new THREE.Vector3();
  for (const t of times) {
    mixer.setTime(t);
    scene.updateMatrixWorld(true);
    out.push(nodes.map(o => o ? o.getWorldPosition(p).toArray() : [NaN, NaN, NaN]));
  }
  return {positions: out, missing, revision: THREE.REVISION, n_tracks: gltf.animations[0].tracks.length,
          interpolants: [...new Set(gltf.animations[0].tracks.map(k => k.createInterpolant().constructor.name))]};
};
window.ready = true;
</script></head><body></body></html>"""


@pytest.fixture(scope="module")
def walk():
    from mocap.synth import CaptureSpec, MotionSpec, synthesize
    from retarget import pipeline

    capture, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=3.0, rate=60.0)), rng=5)
    return pipeline.transfer_motion(pipeline.fit_capture(capture, load_rig("human")).motion, "game").motion


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """``(folder, base_url)``: a folder served from 127.0.0.1 with the page and three.js under ``/three``."""
    from retarget.viewer.server import find_three

    folder: Path = tmp_path_factory.mktemp("threejs_gltf")
    (folder / "three").symlink_to(find_three(), target_is_directory=True)
    (folder / "index.html").write_text(PAGE, encoding="utf-8")

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):  # the test's output is the figures, not the request log
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(folder)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield folder, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def page(viewer_browser, site):
    _, base = site
    pg = viewer_browser.new_page()
    pg.goto(base + "/index.html")
    pg.wait_for_function("window.ready === true", timeout=30000)
    yield pg
    pg.close()


def played_in_threejs(page, site, path: Path, keys) -> tuple[np.ndarray, dict]:
    """Joint positions ``(F, J, 3)`` in metres, Z up, as three.js plays ``path`` at every frame time."""
    folder, _ = site
    (folder / path.name).write_bytes(path.read_bytes())
    times = (np.arange(keys.n_frames) / keys.rate).tolist()
    out = page.evaluate("([u, n, t]) => window.play(u, n, t)", ["/" + path.name, list(keys.skeleton.joint_names), times])
    assert out["missing"] == []
    P = np.array(out["positions"], dtype=float) @ np.asarray(YUP_FROM_ZUP)  # back from glTF's Y up
    return P, out


@pytest.mark.parametrize(("interp", "ext", "per_joint"),
                         [("spline", ".glb", False), ("cubic", ".glb", False), ("slerp", ".gltf", False),
                          ("slerp", ".glb", True), ("cubic", ".glb", True)])
def test_keys_play_within_the_bound_in_threejs(page, site, walk, tmp_path, interp, ext, per_joint):
    from retarget.keyframes import extract_keyframes

    r = extract_keyframes(walk, TOLERANCE, interpolation=interp, per_joint=per_joint,
                          method="greedy" if per_joint else "optimal")
    path = tmp_path / f"walk_{interp}{'_joint' if per_joint else ''}{ext}"
    save_gltf(r.keys, path, mesh=not per_joint)
    P, out = played_in_threejs(page, site, path, r.keys)
    vs_dense = float(np.linalg.norm(P - walk.joint_positions(), axis=-1).max())
    print(f"[three.js r{out['revision']}] {path.name}: {r.n_keys} keys of {walk.n_frames} frames, "
          f"{out['n_tracks']} tracks ({', '.join(map(str, out['interpolants']))}); three.js vs the dense "
          f"motion {vs_dense * 1e3:.3f} mm (extractor {r.max_error * 1e3:.3f} mm)")
    assert vs_dense <= TOLERANCE + 1e-4


def test_cubic_keys_written_as_they_are_play_exactly_in_threejs(page, site, walk, tmp_path):
    """three.js uses the file's tangents: the fitted cubic keys play as their own reconstruction."""
    from retarget.keyframes import extract_keyframes

    r = extract_keyframes(walk, TOLERANCE, interpolation="cubic")
    path = tmp_path / "walk_keys.glb"
    save_gltf(r.keys, path, curves="keys")
    P, out = played_in_threejs(page, site, path, r.keys)
    own = float(np.linalg.norm(P - joint_positions(walk.skeleton, r.keys.reconstruct()), axis=-1).max())
    dense = float(np.linalg.norm(P - walk.joint_positions(), axis=-1).max())
    print(f"[three.js r{out['revision']}] cubic keys as written ({r.n_keys} keys): {own * 1e3:.4f} mm from "
          f"their reconstruction, {dense * 1e3:.3f} mm from the dense motion")
    assert own <= 1e-4
    assert dense <= TOLERANCE + 1e-4
