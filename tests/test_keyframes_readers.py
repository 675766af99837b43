"""retarget.keyframes for the glTF readers: spline keys (the curve Blender and three.js both play) and
slerp keys bounded with nlerp (Blender's LINEAR) too.

The bounds are checked here independently of the search: the spline through the key values is made
with scipy's ``CubicSpline(bc_type="clamped")`` (what Blender's automatic handles produce, see
:mod:`mocap.spline_tangents`), nlerp is written out, and both go through the reference forward kinematics.
"""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from support.keyframe_motions import make_motion

from mocap import SpecificationError
from mocap.channels import Channels, channel_layout, channels_from_q, q_from_channels
from mocap.io.gltf_curves import NLERP_CHECKED
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.spline_tangents import clamped_slopes
from retarget.contacts import contact_key_frames
from retarget.keyframes import extract_keyframes, measurement_points
from retarget.keyframes.channel_kinematics import channel_joint_positions
from retarget.keyframes.spline_search import SplinePlayer

TOL = 0.010
SLACK = 1e-9


def positions(motion, q):
    return attached_point_positions(forward_kinematics(motion.skeleton, q), *measurement_points(motion.skeleton))


def played(motion, frames, *, spline: bool) -> np.ndarray:
    """q (F, D) as a reader plays keys at ``frames``: the clamped spline per component, or nlerp."""
    lay = channel_layout(motion.skeleton)
    ch = channels_from_q(lay, motion.q)
    q = ch.rot[frames].copy()
    for k in range(1, q.shape[0]):  # consecutive keys in one hemisphere, as the readers take them
        q[k] *= np.where(np.sum(q[k] * q[k - 1], axis=-1, keepdims=True) < 0, -1.0, 1.0)
    t, tk = np.arange(motion.n_frames) / motion.rate, frames / motion.rate
    if spline:
        rot = CubicSpline(tk, q, axis=0, bc_type="clamped")(t)
        trans = CubicSpline(tk, ch.trans[frames], axis=0, bc_type="clamped")(t)
    else:
        rot = np.stack([np.stack([np.interp(t, tk, q[:, r, c]) for c in range(4)], -1)
                        for r in range(q.shape[1])], 1)
        trans = np.stack([np.interp(t, tk, ch.trans[frames, c]) for c in range(ch.trans.shape[1])], -1)
    rot /= np.linalg.norm(rot, axis=-1, keepdims=True)
    return q_from_channels(lay, Channels(rot, trans.reshape(motion.n_frames, -1)), motion.q)


@pytest.fixture(scope="module")
def walk():
    return make_motion("walk", duration=2.0)


def test_spline_keys_hold_the_bound_as_the_readers_play_them(walk):
    m, contacts = walk
    r = extract_keyframes(m, TOL, interpolation="spline", contacts=contacts)
    assert r.interpolation == "spline" and r.keys.interpolation == "cubic" and r.keys.meta["tangents"] == "spline"
    err = np.linalg.norm(positions(m, played(m, r.keys.frames, spline=True)) - positions(m, m.q), axis=-1)
    cubic = extract_keyframes(m, TOL, interpolation="cubic", contacts=contacts)
    print(f"spline {r.n_keys} keys (cubic {cubic.n_keys}) of {m.n_frames}: {err.max() * 1e3:.3f} mm")
    assert err.max() <= TOL + SLACK
    assert abs(err.max() - r.max_error) < 1e-7  # the extractor's own measurement agrees
    assert r.n_keys < m.n_frames / 4
    assert np.isin(contact_key_frames(contacts), r.keys.frames).all()  # where contacts begin and end


def test_spline_keys_are_pruned(walk):
    """The pruned keys are not far more than needed: the worst frame uses over half the bound."""
    m, contacts = walk
    r = extract_keyframes(m, TOL, interpolation="spline", contacts=contacts)
    assert r.max_error > 0.5 * TOL  # the keys are not far more than needed


def test_slerp_pose_keys_hold_the_bound_with_nlerp_too(walk):
    m, contacts = walk
    r = extract_keyframes(m, TOL, interpolation="slerp", contacts=contacts)
    assert r.keys.meta[NLERP_CHECKED] is True
    nlerp = np.linalg.norm(positions(m, played(m, r.keys.frames, spline=False)) - positions(m, m.q), axis=-1)
    slerp = np.linalg.norm(positions(m, r.keys.reconstruct()) - positions(m, m.q), axis=-1)
    print(f"slerp {r.n_keys} keys: slerp {slerp.max() * 1e3:.3f} mm, nlerp {nlerp.max() * 1e3:.3f} mm")
    assert max(nlerp.max(), slerp.max()) <= TOL + SLACK
    per_joint = extract_keyframes(m, TOL, interpolation="slerp", contacts=contacts, per_joint=True, method="greedy")
    assert NLERP_CHECKED not in per_joint.keys.meta  # the glTF writer adds keys where nlerp strays


def test_clamped_slopes_are_scipys():
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0, 3, (5, 8)), axis=1)
    y = rng.normal(size=(5, 8, 3))
    got = clamped_slopes(t, y)
    for n in range(5):
        np.testing.assert_allclose(got[n], CubicSpline(t[n], y[n], axis=0, bc_type="clamped")(t[n], 1),
                                   atol=1e-12)


def test_clamped_slopes_with_given_end_slopes_are_scipys():
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0, 3, (4, 9)), axis=1)
    y = rng.normal(size=(4, 9, 2))
    start, end = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
    got = clamped_slopes(t, y, start, end)
    for n in range(4):
        for c in range(2):
            ref = CubicSpline(t[n], y[n, :, c], bc_type=((1, start[n, c]), (1, end[n, c])))(t[n], 1)
            np.testing.assert_allclose(got[n, :, c], ref, atol=1e-12)


def test_local_removal_errors_match_the_exact_ones(walk):
    """Trying a key's removal solves the slopes of its neighbourhood only (and measures in float32):
    the same worst errors as solving the whole spline again, to far below a decision's resolution."""
    m, _ = walk
    player = SplinePlayer(m, measurement_points(m.skeleton), TOL)
    for step in (3, 7):
        keys = np.unique(np.r_[np.arange(0, m.n_frames, step), m.n_frames - 1])
        cand = np.arange(1, keys.size - 1)
        exact = player.removal_errors_exact(keys, cand)
        local = player.removal_errors(keys, cand)
        assert exact.max() > 0.05  # the trials measure something
        np.testing.assert_allclose(local, exact, rtol=1e-3, atol=1e-4)
        np.testing.assert_allclose(player.frame_errors(keys, single=True), player.frame_errors(keys), atol=1e-3)


def test_channel_joint_positions_are_the_reference_fk(walk):
    m, _ = walk
    np.testing.assert_allclose(channel_joint_positions(m.skeleton, m.q), m.joint_positions(), atol=1e-12)


def test_spline_refuses_per_joint_keys_and_unknown_interpolations(walk):
    m, _ = walk
    with pytest.raises(SpecificationError, match="per-joint"):
        extract_keyframes(m, TOL, interpolation="spline", per_joint=True)
    with pytest.raises(SpecificationError, match="spline, cubic, slerp"):
        extract_keyframes(m, TOL, interpolation="bezier")
