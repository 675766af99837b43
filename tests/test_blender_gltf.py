"""The project's glTF exports play in Blender (its glTF importer, default options) within the key bound.

A walk fitted on ``human`` and transferred to ``game`` (the demo's chain, shorter) is reduced to keys
at 10 mm with each interpolation, exported, and imported in Blender; every original frame time is
evaluated (the scene keeps its 24 fps, keys land at ``t · 24``: frames and subframes). Blender's joint
positions must be within the tolerance (+0.1 mm) of the dense motion at every frame, and within the
exporter's reader tolerance of the keys' own reconstruction (what three.js plays). Slow; skipped only
where bpy cannot be installed.
"""

from __future__ import annotations

import numpy as np
import pytest

from mocap.io.gltf import save_gltf
from mocap.io.gltf_curves import READER_TOLERANCE
from mocap.kinematics import joint_positions
from mocap.rigs import load_rig

pytestmark = pytest.mark.slow

TOLERANCE = 0.010  # metres, the key bound
FLOAT_TOL = 2e-6  # float32 in the file and in Blender


@pytest.fixture(scope="module")
def walk():
    from mocap.synth import CaptureSpec, MotionSpec, synthesize
    from retarget import pipeline

    capture, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=3.0, rate=60.0)), rng=5)
    return pipeline.transfer_motion(pipeline.fit_capture(capture, load_rig("human")).motion, "game").motion


def played_in_blender(blender, path, keys):
    sk = keys.skeleton
    out = blender.dump(path, sk.joint_names, np.arange(keys.n_frames) / keys.rate)
    assert out["missing"] == [] and out["fps"] == 24.0
    return np.array(out["heads"]), out


@pytest.mark.parametrize(("interp", "ext", "per_joint"),
                         [("spline", ".glb", False), ("cubic", ".glb", False), ("slerp", ".gltf", False),
                          ("slerp", ".glb", True), ("cubic", ".glb", True)])
def test_keys_play_within_the_bound_in_blender(blender, walk, tmp_path, interp, ext, per_joint):
    """Spline keys and slerp pose keys are written as found (the extractor bounded what Blender plays:
    the spline, nlerp); the others get keys added by the writer until Blender plays their curve."""
    from mocap.spline_tangents import secant_tangents
    from retarget.keyframes import extract_keyframes

    r = extract_keyframes(walk, TOLERANCE, interpolation=interp, per_joint=per_joint,
                          method="greedy" if per_joint else "optimal")
    path = tmp_path / f"walk_{interp}{ext}"
    save_gltf(r.keys, path, mesh=not per_joint)  # without a mesh the importer makes objects, not bones
    P, out = played_in_blender(blender, path, r.keys)
    as_found = interp == "spline" or (interp == "slerp" and not per_joint)
    if as_found:
        assert out["fcurves"]["max_keys_per_fcurve"] == r.n_keys  # nothing added for the readers
    # what Blender should play: the spline (the keys' own curve), nlerp for LINEAR keys as found
    blender_curve = secant_tangents(r.keys) if interp == "slerp" and as_found else r.keys
    own = joint_positions(walk.skeleton, blender_curve.reconstruct())
    vs_keys = float(np.linalg.norm(P - own, axis=-1).max())
    vs_dense = float(np.linalg.norm(P - walk.joint_positions(), axis=-1).max())
    print(f"[blender {out['blender']}] {path.name}: {r.n_keys} keys of {walk.n_frames} frames, "
          f"{out['fcurves']['max_keys_per_fcurve']} keys on the longest F-curve; Blender vs the keys' "
          f"reconstruction {vs_keys * 1e3:.4f} mm, vs the dense motion {vs_dense * 1e3:.3f} mm "
          f"(extractor {r.max_error * 1e3:.3f} mm)")
    assert vs_keys <= READER_TOLERANCE + FLOAT_TOL
    assert vs_dense <= TOLERANCE + 1e-4


def test_cubic_keys_written_as_they_are_are_not_what_blender_plays(blender, walk, tmp_path):
    """``curves="keys"`` keeps the fitted tangents, which Blender's importer drops: the reason for the default."""
    from retarget.keyframes import extract_keyframes

    r = extract_keyframes(walk, TOLERANCE, interpolation="cubic")
    path = tmp_path / "walk_keys.glb"
    save_gltf(r.keys, path, curves="keys")
    P, out = played_in_blender(blender, path, r.keys)
    assert out["fcurves"]["interpolation"] == ["BEZIER"] and out["fcurves"]["handle_types"] == ["AUTO"]
    err = float(np.linalg.norm(P - joint_positions(walk.skeleton, r.keys.reconstruct()), axis=-1).max())
    print(f"[blender {out['blender']}] fitted tangents as written: Blender {err * 1e3:.1f} mm from the keys' curve")
    assert err > TOLERANCE


def test_spline_keys_play_in_blender_with_no_key_added(blender, walk, tmp_path):
    """Keys whose tangents are the spline's (what an extractor bounding the spline would give) are written
    as they are, and Blender plays exactly their reconstruction."""
    from mocap.keyframes import Keyframes
    from mocap.spline_tangents import spline_tangents

    frames = np.unique(np.r_[np.arange(0, walk.n_frames, 6), walk.n_frames - 1])
    keys = spline_tangents(Keyframes.from_motion(walk, frames))
    path = tmp_path / "walk_spline.glb"
    save_gltf(keys, path)
    P, out = played_in_blender(blender, path, keys)
    assert out["fcurves"]["max_keys_per_fcurve"] == frames.size
    err = float(np.linalg.norm(P - joint_positions(walk.skeleton, keys.reconstruct()), axis=-1).max())
    assert err <= 1e-5, err
