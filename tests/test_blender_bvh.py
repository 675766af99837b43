"""Every BVH the project writes imports in Blender (its own importer, default options) as written.

Blender's bone heads, frame by frame, are compared with the project's forward kinematics of the
motion that was written: the fit of a synthetic capture on the ``human`` rig, its transfers to the
built-in rigs and to the real BVH skeletons (``tests/data/real/bvh``, and ``../shared/data/real/bvh``
beside the repository when it is there), and a motion of every built-in rig. Slow: Blender runs once
per file in its own virtualenv (``./dev.sh setup``); skipped only where bpy cannot be installed.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mocap.io import load, save
from mocap.motion import Motion
from mocap.rigs import RIG_NAMES, load_rig

pytestmark = pytest.mark.slow

HEAD_TOL_M = 1e-5  # 0.01 mm: the acceptance bound (the file holds 1e-6 cm; Blender computes in float32)
_REAL_DIRS = [Path(__file__).parent / "data" / "real" / "bvh",
              Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "bvh"]
REAL_BVH = {p.name: p for d in reversed(_REAL_DIRS) if d.is_dir() for p in sorted(d.glob("*.bvh"))}
#: the CMU conversions' unit (0.0254/0.45 m) cannot be guessed from the skeleton's size
BVH_UNITS = {"cmu_12_01_walk_cgspeed.bvh": 0.05644}
#: transfer targets among the built-in rigs (``car`` has no joint a human corresponds to: it needs a map file)
TARGET_RIGS = ("game", "humanoid_robot", "robot_arm")


def blender_head_error(blender, motion: Motion, path: Path) -> float:
    """Max distance (m) over frames and joints between Blender's bone heads and the project's FK."""
    save(motion, path)
    sk = motion.skeleton
    bones = [j for j in range(sk.n_joints) if sk.children(j) or sk.joint_dofs[j] or sk.parents[j] < 0]
    names = [re.sub(r"[\s{}]+", "_", sk.joint_names[j]) for j in bones]
    out = blender.dump(path, names)
    assert out["missing"] == [], out["missing"]
    heads = np.array(out["heads"]) / 100.0  # written in centimetres, Blender keeps the file's numbers
    assert out["frame_start"] == 1 and heads.shape == (motion.n_frames, len(bones), 3)
    err = float(np.linalg.norm(heads - motion.joint_positions()[:, bones], axis=-1).max())
    print(f"[blender {out['blender']}] {path.name}: {motion.n_frames} frames, {len(bones)} bones, "
          f"max bone-head error {err * 1e3:.5f} mm (scene at {out['fps']:g} fps)")
    return err


@pytest.fixture(scope="module")
def fit():
    from mocap.synth import CaptureSpec, MotionSpec, synthesize
    from retarget import pipeline

    capture, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=2.0, rate=60.0)), rng=3)
    return pipeline.fit_capture(capture, load_rig("human")).motion


def test_the_fit_imports_as_written(blender, fit, tmp_path):
    assert blender_head_error(blender, fit, tmp_path / "walk_fit.bvh") <= HEAD_TOL_M


@pytest.mark.parametrize("rig", TARGET_RIGS)
def test_transfers_to_built_in_rigs_import_as_written(blender, fit, rig, tmp_path):
    from retarget.motion_transfer import transfer

    motion = transfer(fit, rig).motion
    assert blender_head_error(blender, motion, tmp_path / f"walk_{rig}.bvh") <= HEAD_TOL_M


@pytest.mark.parametrize("name", sorted(REAL_BVH))
def test_transfers_to_real_bvh_skeletons_import_as_written(blender, fit, name, tmp_path):
    from retarget.motion_transfer import transfer

    target = load(REAL_BVH[name], **({"units": BVH_UNITS[name]} if name in BVH_UNITS else {}))
    target = Motion(target.skeleton, target.q[:240], target.rate, dict(target.meta))  # its standing frames
    motion = transfer(fit, target).motion
    assert blender_head_error(blender, motion, tmp_path / f"walk_to_{Path(name).stem}.bvh") <= HEAD_TOL_M


@pytest.mark.parametrize("rig", RIG_NAMES)
def test_every_built_in_rig_imports_as_written(blender, rig, tmp_path):
    """Hinges, two-DOF joints, fixed roots, translation DOFs, rest rotations (baked channels)."""
    sk = load_rig(rig).skeleton
    rng = np.random.default_rng(len(rig))
    lo, hi = np.maximum(sk.lower, -1.0), np.minimum(sk.upper, 1.0)
    q = rng.uniform(lo, hi, (30, sk.n_dofs))
    assert blender_head_error(blender, Motion(sk, q, 30.0), tmp_path / f"{rig}.bvh") <= HEAD_TOL_M


def test_the_native_layout_is_what_blender_refuses(blender, tmp_path):
    """Why three channels are the default: hinges written with one channel stop Blender's importer."""
    sk = load_rig("human").skeleton
    path = tmp_path / "native.bvh"
    save(Motion(sk, sk.zero_pose(3), 30.0), path, rotations="native")
    with pytest.raises(RuntimeError, match="KeyError"):
        blender.dump(path, ["pelvis"])
