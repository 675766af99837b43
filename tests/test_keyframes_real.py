"""Keyframes of the real BVH captures in tests/data/real/bvh: the bound holds on every frame.

The error is measured here, independently of the search: reconstruct the keys, run forward
kinematics, compare every joint (root included) and leaf tip with the capture.
"""

import numpy as np
import pytest
from support.keyframe_motions import bvh_files, load_bvh

from mocap.kinematics import attached_point_positions, forward_kinematics
from retarget.keyframes import extract_keyframes, measurement_points

FILES = bvh_files()
SLACK = 1e-9


def measured_error(motion, keys):
    pts = measurement_points(motion.skeleton)
    ref = attached_point_positions(forward_kinematics(motion.skeleton, motion.q), *pts)
    rec = attached_point_positions(forward_kinematics(motion.skeleton, keys.reconstruct()), *pts)
    return np.linalg.norm(rec - ref, axis=-1)


def test_the_real_captures_are_there():
    assert len(FILES) >= 3, "tests/data/real/bvh should hold the real BVH captures"


CASES = [(p, interp) for p in FILES for interp in ("slerp", "cubic")
         if interp == "cubic" or p.stat().st_size < 1_000_000]  # the 1.4 MB dance: the default interpolation only


@pytest.mark.parametrize("path, interp", CASES, ids=[f"{p.stem}-{i}" for p, i in CASES])
def test_bound_holds_on_real_captures(path, interp):
    m = load_bvh(path)
    tol = 0.01
    r = extract_keyframes(m, tol, method="greedy", interpolation=interp, contacts="auto")
    err = measured_error(m, r.keys)
    assert err.shape == (m.n_frames, len(measurement_points(m.skeleton)[0]))
    assert err.max() <= tol + SLACK
    assert set(r.forced_frames.tolist()) <= set(r.keys.frames.tolist())
    assert r.n_keys < m.n_frames


@pytest.mark.parametrize("path", [p for p in FILES if "mocapbank" in p.name or "mixamo" in p.name],
                         ids=lambda p: p.stem)
def test_optimal_on_real_captures(path):
    m = load_bvh(path).frames(slice(0, 240))
    for interp in ("slerp", "cubic"):
        o = extract_keyframes(m, 0.01, method="optimal", interpolation=interp, contacts="auto")
        assert measured_error(m, o.keys).max() <= 0.01 + SLACK
        assert o.n_keys <= o.greedy_keys
