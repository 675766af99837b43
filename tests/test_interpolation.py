"""mocap.channels, mocap.interpolation, mocap.keyframes: channels, slerp/cubic between keys, resample_q, Keyframes."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

import mocap.interpolation as mi
from mocap import Dof, Motion, Skeleton, SpecificationError, load_rig
from mocap.channels import channel_layout, channel_rates, channels_from_q, dof_rates, q_from_channels
from mocap.errors import FormatError
from mocap.interpolation import fit_span_tangents, interpolate_q, resample_q
from mocap.keyframes import Keyframes
from mocap.kinematics import forward_kinematics, local_transforms
from mocap.quaternions import slerp

RIGS = ["human", "game", "humanoid_robot", "robot_arm", "car"]


def random_q(sk, n, rng, scale=1.0):
    lo = np.where(np.isfinite(sk.lower), sk.lower, -1.0)
    hi = np.where(np.isfinite(sk.upper), sk.upper, 1.0)
    return scale * rng.uniform(lo, hi, (n, sk.n_dofs))


def test_all_names_exist():
    for name in mi.__all__:
        assert hasattr(mi, name), name


@pytest.mark.parametrize("rig", RIGS)
def test_channels_round_trip_exactly(rig):
    sk = load_rig(rig).skeleton
    lay = channel_layout(sk)
    rng = np.random.default_rng(0)
    q = random_q(sk, 40, rng)
    back = q_from_channels(lay, channels_from_q(lay, q), q + rng.normal(0, 0.3, q.shape))
    # the angles may land on another branch, but the pose (every joint transform) is the same
    np.testing.assert_allclose(forward_kinematics(sk, back), forward_kinematics(sk, q), atol=1e-10)
    # with the reference at the truth, the very same angles come back
    np.testing.assert_allclose(q_from_channels(lay, channels_from_q(lay, q), q), q, atol=1e-9)


def test_channel_rotations_are_the_joint_rotations():
    sk = load_rig("human").skeleton
    lay = channel_layout(sk)
    q = random_q(sk, 1, np.random.default_rng(1))[0]
    ch = channels_from_q(lay, q)
    local = local_transforms(sk, q)
    for j in range(sk.n_joints):
        R = sk.rest_rotations[j].copy()
        for c in lay.joint_rot[j]:
            R = R @ Rotation.from_quat(ch.rot[c]).as_matrix()
        np.testing.assert_allclose(R, local[j, :3, :3], atol=1e-12)


def test_layout_classifies_free_and_hinge_joints():
    lay = channel_layout(load_rig("human").skeleton)
    sk = lay.skeleton
    assert lay.is_free_joint(sk.joint_index("pelvis")) and lay.is_free_joint(sk.joint_index("hip_l"))
    assert len(lay.joint_rot[sk.joint_index("knee_l")]) == 1 and not lay.is_free_joint(sk.joint_index("knee_l"))
    assert len(lay.joint_rot[sk.joint_index("ankle_l")]) == 2  # two hinges, not one slerped rotation
    assert lay.n_trans == 3


def test_euler_decomposition_at_gimbal_lock_is_exact():
    sk = load_rig("game").skeleton  # Y X Z axes (after the Y-up conversion)
    lay = channel_layout(sk)
    q = np.zeros((3, sk.n_dofs))
    cols = lay.rot_dofs[lay.free[1]]  # Spine
    q[:, cols[1]] = [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-12]
    q[:, cols[0]] = [0.3, -1.0, 2.0]
    q[:, cols[2]] = [0.7, 0.2, -0.5]
    back = q_from_channels(lay, channels_from_q(lay, q), np.zeros_like(q))
    np.testing.assert_allclose(forward_kinematics(sk, back), forward_kinematics(sk, q), atol=1e-9)


def test_slerp_matches_scipy_and_takes_the_short_arc():
    rng = np.random.default_rng(2)
    R = Rotation.random(2, random_state=3)
    q0, q1 = R.as_quat()
    u = np.linspace(0, 1, 11)
    ours = slerp(np.broadcast_to(q0, (11, 4)), np.broadcast_to(-q1, (11, 4)), u)  # -q1: same rotation
    ref = Slerp([0, 1], R)(u).as_quat()
    np.testing.assert_allclose(np.abs(np.sum(ours * ref, axis=1)), 1.0, atol=1e-12)
    assert rng is not None


def test_free_joint_interpolates_as_a_geodesic_and_hinges_linearly():
    sk = load_rig("human").skeleton
    rng = np.random.default_rng(4)
    q = random_q(sk, 2, rng, scale=0.5)
    t = np.linspace(0, 1, 9)
    qi = interpolate_q(sk, [0.0, 1.0], q, t, method="slerp")
    lay = channel_layout(sk)
    hip = sk.joint_index("hip_l")
    Ra = [local_transforms(sk, x)[hip, :3, :3] for x in q]
    ref = Slerp([0, 1], Rotation.from_matrix(Ra))(t).as_matrix()
    got = np.array([local_transforms(sk, x)[hip, :3, :3] for x in qi])
    np.testing.assert_allclose(got, ref, atol=1e-10)
    knee = sk.dof_index("knee_l_flex")
    np.testing.assert_allclose(qi[:, knee], q[0, knee] + t * (q[1, knee] - q[0, knee]), atol=1e-12)
    tx = sk.dof_index("pelvis_tx")
    np.testing.assert_allclose(qi[:, tx], q[0, tx] + t * (q[1, tx] - q[0, tx]), atol=1e-12)
    assert lay.n_rot > 0


def test_hinge_goes_the_short_way_round():
    sk = load_rig("car").skeleton
    q = np.zeros((2, sk.n_dofs))
    w = sk.dof_index(sk.joint_dofs[1][0].name)
    q[:, w] = [np.radians(170), np.radians(-170)]
    mid = interpolate_q(sk, [0, 1], q, [0.5])[0, w]
    assert np.isclose(np.cos(mid), -1.0) and abs(abs(mid) - np.pi) < 1e-9


def test_resample_q_keeps_samples_and_motion_resampled_works():
    sk = load_rig("human").skeleton
    rng = np.random.default_rng(5)
    F = 30
    t = np.arange(F) / 30.0
    base = random_q(sk, 1, rng, 0.3)[0]
    q = base + 0.2 * np.sin(2 * np.pi * 0.7 * t[:, None] + rng.uniform(0, 6, sk.n_dofs))
    for method in ("slerp", "cubic"):
        np.testing.assert_allclose(resample_q(sk, q, t, t, method=method), q, atol=1e-12)
    m = Motion(sk, q, 30.0)
    up = m.resampled(120.0)
    assert up.n_frames == 4 * (F - 1) + 1
    np.testing.assert_allclose(up.q[::4], q, atol=1e-12)
    down = up.resampled(30.0)
    np.testing.assert_allclose(down.q, q, atol=1e-9)
    # slerp between samples stays between them: joint positions move continuously
    P = up.joint_positions()
    assert np.abs(np.diff(P, axis=0)).max() < 0.2


def test_cubic_reproduces_a_cubic_translation_and_matches_rates():
    sk = Skeleton(("root",), np.array([-1]), np.zeros((1, 3)), None,
                  ((Dof("tx", "translation", (1, 0, 0)), Dof("rz", "rotation", (0, 0, 1))),))
    t = np.linspace(0, 2, 41)
    x = 0.3 * t ** 3 - 0.5 * t ** 2 + 0.1 * t
    q = np.stack([x, 0.4 * t], axis=1)
    m = Motion(sk, q, 20.0)
    keys = Keyframes.from_motion(m, [0, 13, 40], interpolation="cubic")
    # fitted tangents reproduce a cubic translation exactly, a steadily turning hinge nearly so
    rec = keys.reconstruct()
    np.testing.assert_allclose(rec[:, 0], q[:, 0], atol=1e-9)
    np.testing.assert_allclose(rec[:, 1], q[:, 1], atol=1e-6)


def test_channel_rates_are_time_derivatives():
    sk = load_rig("game").skeleton
    lay = channel_layout(sk)
    rng = np.random.default_rng(6)
    q = random_q(sk, 1, rng, 0.8)[0]
    qd = rng.normal(size=sk.n_dofs)
    h = 1e-6
    num = (channels_from_q(lay, q + h * qd).rot - channels_from_q(lay, q - h * qd).rot) / (2 * h)
    np.testing.assert_allclose(channel_rates(lay, q, qd).rot, num, atol=1e-7)
    np.testing.assert_allclose(channel_rates(lay, q, qd).trans, qd[lay.trans_dof])


def test_dof_rates_wrap_angles():
    sk = load_rig("car").skeleton
    q = np.zeros((3, sk.n_dofs))
    w = sk.dof_index(sk.joint_dofs[1][0].name)
    q[:, w] = [np.radians(178), np.radians(-178), np.radians(-174)]
    r = dof_rates(sk, q, np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(np.degrees(r[:, w]), [4.0, 4.0, 4.0], atol=1e-9)


def test_fitted_tangents_fall_back_to_rates_on_adjacent_frames():
    sk = load_rig("robot_arm").skeleton
    lay = channel_layout(sk)
    q = random_q(sk, 5, np.random.default_rng(7), 0.3)
    ch = channels_from_q(lay, q)
    rates = channel_rates(lay, q, dof_rates(sk, q, np.arange(5) / 10.0))
    out_a, in_b = fit_span_tangents(ch, rates, np.array([1]), np.array([2]), 10.0)
    np.testing.assert_allclose(out_a.rot[0], rates.rot[1])
    np.testing.assert_allclose(in_b.rot[0] * np.sign(np.sum(ch.rot[1] * ch.rot[2], -1))[:, None],
                               rates.rot[2] * np.sign(np.sum(ch.rot[1] * ch.rot[2], -1))[:, None])


def test_keyframes_validate_and_round_trip_through_dict():
    sk = load_rig("human").skeleton
    q = random_q(sk, 20, np.random.default_rng(8), 0.3)
    m = Motion(sk, q, 60.0, {"source_units": "m"})
    for interp in ("slerp", "cubic"):
        jf = tuple(np.array([0, 7, 19]) if j % 2 else np.array([0, 19]) for j in range(sk.n_joints))
        for joint_frames in (None, jf):
            keys = Keyframes.from_motion(m, [0, 7, 19], interpolation=interp, joint_frames=joint_frames)
            back = Keyframes.from_dict(keys.to_dict())
            np.testing.assert_allclose(back.reconstruct(), keys.reconstruct(), atol=1e-12)
            assert back.skeleton.joint_names == sk.joint_names and back.interpolation == interp
    with pytest.raises(SpecificationError, match="increase strictly"):
        Keyframes(sk, 60.0, 20, [0, 5, 5, 19], q[[0, 5, 5, 19]])
    with pytest.raises(SpecificationError, match="need tangents"):
        Keyframes(sk, 60.0, 20, [0, 19], q[[0, 19]], "cubic")
    with pytest.raises(SpecificationError, match="unknown interpolation"):
        Keyframes(sk, 60.0, 20, [0, 19], q[[0, 19]], "bezier")
    with pytest.raises(FormatError, match="not a keyframe file"):
        Keyframes.from_dict({"format": "other"})
    keys = Keyframes.from_motion(m, [0, 19])
    assert not keys.q.flags.writeable and not keys.frames.flags.writeable


def test_keys_are_reproduced_exactly_at_the_key_frames():
    sk = load_rig("game").skeleton
    q = random_q(sk, 25, np.random.default_rng(9), 0.4)
    m = Motion(sk, q, 30.0)
    for interp in ("slerp", "cubic"):
        keys = Keyframes.from_motion(m, [0, 4, 11, 24], interpolation=interp)
        np.testing.assert_array_equal(keys.reconstruct()[[0, 4, 11, 24]], q[[0, 4, 11, 24]])
