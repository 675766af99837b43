"""Forward kinematics and the geometric Jacobian against analytic results and finite differences."""

import numpy as np
import pytest

from mocap import Dof, Skeleton, SpecificationError, load_rig
from mocap.kinematics import (
    attached_point_positions,
    forward_kinematics,
    forward_kinematics_matrix_stack,
    point_jacobian,
)


def two_link(l1=0.7, l2=0.45):
    """The seed's planar 2-link chain: x1 = l1 cos θ1 + l2 cos(θ1 − θ2)."""
    sk = Skeleton(
        ("link1", "link2"), np.array([-1, 0]), np.array([[0, 0, 0], [l1, 0, 0]], float), None,
        ((Dof("theta1", "rotation", (0, 0, 1)),), (Dof("theta2", "rotation", (0, 0, -1)),)),
    )
    return sk, np.array([1]), np.array([[l2, 0, 0]])


def test_two_link_position_and_jacobian_match_the_seed():
    l1, l2 = 0.7, 0.45
    sk, pj, po = two_link(l1, l2)
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (50, 2))
    x, J = point_jacobian(sk, q, pj, po)
    t1, t2 = q[:, 0], q[:, 1]
    np.testing.assert_allclose(x[:, 0, 0], l1 * np.cos(t1) + l2 * np.cos(t1 - t2), atol=1e-12)
    np.testing.assert_allclose(x[:, 0, 1], l1 * np.sin(t1) + l2 * np.sin(t1 - t2), atol=1e-12)
    J11 = -l1 * np.sin(t1) - l2 * np.sin(t1 - t2)
    J12 = l2 * np.sin(t1 - t2)
    J21 = l1 * np.cos(t1) + l2 * np.cos(t1 - t2)
    J22 = -l2 * np.cos(t1 - t2)
    np.testing.assert_allclose(J[:, 0, 0, 0], J11, atol=1e-12)
    np.testing.assert_allclose(J[:, 0, 0, 1], J12, atol=1e-12)
    np.testing.assert_allclose(J[:, 0, 1, 0], J21, atol=1e-12)
    np.testing.assert_allclose(J[:, 0, 1, 1], J22, atol=1e-12)
    np.testing.assert_allclose(J[:, 0, 2], 0.0, atol=1e-12)


def random_poses(sk, n, rng):
    lo = np.where(np.isfinite(sk.lower), sk.lower, -1.0)
    hi = np.where(np.isfinite(sk.upper), sk.upper, 1.0)
    return rng.uniform(lo, hi, (n, sk.n_dofs))


@pytest.mark.parametrize("rig", ["human", "game", "humanoid_robot", "robot_arm", "car"])
def test_vectorised_fk_equals_recursive_matrix_stack(rig):
    sk = load_rig(rig).skeleton
    q = random_poses(sk, 5, np.random.default_rng(1))
    T = forward_kinematics(sk, q)
    for f in range(len(q)):
        np.testing.assert_allclose(T[f], forward_kinematics_matrix_stack(sk, q[f]), atol=1e-12)


def test_vectorised_fk_equals_matrix_stack_on_skewed_axes_and_slides():
    """Axes off the coordinate axes (Rodrigues' path), negative coordinate axes and translation DOFs."""
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(6, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    dofs = (
        (Dof("tx", "translation", (1, 0, 0)), Dof("tz", "translation", (0, 0, 1)), Dof("r0", "rotation", axes[0])),
        (Dof("r1", "rotation", axes[1]), Dof("r2", "rotation", (0, -1, 0)), Dof("r3", "rotation", axes[2])),
        (Dof("slide", "translation", axes[3]), Dof("r4", "rotation", (-1, 0, 0))),
        (Dof("r5", "rotation", axes[4]),),
    )
    sk = Skeleton(("a", "b", "c", "d"), np.array([-1, 0, 1, 1]), rng.normal(size=(4, 3)), None, dofs)
    q = rng.uniform(-2.0, 2.0, (7, sk.n_dofs))
    T = forward_kinematics(sk, q)
    for f in range(len(q)):
        np.testing.assert_allclose(T[f], forward_kinematics_matrix_stack(sk, q[f]), atol=1e-12)


def test_jacobian_matches_central_differences_on_100_human_poses():
    rig = load_rig("human")
    sk, ms = rig.skeleton, rig.markers
    rng = np.random.default_rng(2)
    q = random_poses(sk, 100, rng)
    _, J = point_jacobian(sk, q, ms.joints, ms.offsets)
    h = 1e-6
    eye = np.eye(sk.n_dofs)
    # all DOFs at once: (F, D, D) perturbed poses
    qp = (q[:, None, :] + h * eye).reshape(-1, sk.n_dofs)
    qm = (q[:, None, :] - h * eye).reshape(-1, sk.n_dofs)
    xp = attached_point_positions(forward_kinematics(sk, qp), ms.joints, ms.offsets)
    xm = attached_point_positions(forward_kinematics(sk, qm), ms.joints, ms.offsets)
    fd = ((xp - xm) / (2 * h)).reshape(100, sk.n_dofs, ms.n_markers, 3).transpose(0, 2, 3, 1)
    assert np.abs(fd - J).max() < 1e-6


def test_fk_of_zero_pose_is_the_rest_pose_and_rotations_are_orthonormal():
    sk = load_rig("human").skeleton
    T = forward_kinematics(sk, random_poses(sk, 20, np.random.default_rng(3)))
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    T0 = forward_kinematics(sk, np.zeros(sk.n_dofs))
    # at rest a child sits at parent + offset (identity rest rotations in the human rig)
    for j in range(1, sk.n_joints):
        p = sk.parents[j]
        np.testing.assert_allclose(T0[j, :3, 3], T0[p, :3, 3] + sk.offsets[j], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"joint_names": ("a", "a"), "parents": [-1, 0]}, "duplicate joint name"),
        ({"joint_names": ("a", "b"), "parents": [-1, 5]}, "unknown parent"),
        ({"joint_names": ("a", "b"), "parents": [1, -1]}, "topological order"),
    ],
)
def test_invalid_skeletons_are_refused(kwargs, message):
    n = len(kwargs["joint_names"])
    with pytest.raises(ValueError, match=message):
        Skeleton(kwargs["joint_names"], kwargs["parents"], np.zeros((n, 3)), None, ((),) * n)


def test_cycles_unknown_parents_and_bad_limits_name_the_problem():
    rows = [("a", "c", [0, 0, 0], None, []), ("b", "a", [0, 0, 1], None, []), ("c", "b", [0, 0, 1], None, [])]
    with pytest.raises(SpecificationError, match="cycle"):
        Skeleton.from_parent_names(rows)
    with pytest.raises(SpecificationError, match="unknown parent 'zz'"):
        Skeleton.from_parent_names([("a", "zz", [0, 0, 0], None, [])])
    with pytest.raises(SpecificationError, match="lower limit"):
        Dof("knee", "rotation", (0, 1, 0), 1.0, 0.5)
    with pytest.raises(SpecificationError, match="unknown rig 'humna'; available: human"):
        load_rig("humna")
    # a .json name is a file the user meant: its absence is said as such, not "unknown rig"
    with pytest.raises(SpecificationError, match="subject_missing.json: no such rig file"):
        load_rig("subject_missing.json")


def test_skeleton_arrays_are_read_only():
    sk = load_rig("human").skeleton
    for arr in (sk.offsets, sk.parents, sk.lower, sk.rest_rotations):
        with pytest.raises(ValueError):
            arr[0] = 0


def test_human_rig_meets_the_specification():
    rig = load_rig("human")
    sk = rig.skeleton
    assert sk.n_joints >= 20 and rig.markers.n_markers >= 39
    assert [d.kind for d in sk.joint_dofs[0]] == ["translation"] * 3 + ["rotation"] * 3
    assert len(sk.joint_dofs[sk.joint_index("shoulder_l")]) == 3
    assert len(sk.joint_dofs[sk.joint_index("hip_r")]) == 3
    assert np.all(np.isfinite(sk.lower[6:])) and np.all(sk.lower <= sk.upper)
    # at rest, no marker is below the floor and the subject is ~1.75 m tall
    x = rig.markers.positions(sk.zero_pose())[0]
    assert x[:, 2].min() > 0 and 1.6 < x[:, 2].max() < 1.9


def test_game_rig_is_y_up_centimetres_converted_on_load():
    rig = load_rig("game")
    assert (rig.source_units, rig.source_up) == ("cm", "Y")
    P = forward_kinematics(rig.skeleton, rig.skeleton.zero_pose())[0, :, :3, 3]
    head_top = P[rig.skeleton.joint_index("HeadTop_End")]
    np.testing.assert_allclose(head_top[2], 1.84, atol=1e-6)  # 184 cm up the Y axis becomes 1.84 m up Z


def test_rest_rotations_rounded_in_a_file_are_stored_as_rotations():
    """A rig file's 9 decimals leave rest rotations ~1e-9 from orthonormal: the skeleton keeps the
    nearest rotations (exact to rounding, within 1e-8 of what was given), and leaves exact ones as given."""
    from scipy.spatial.transform import Rotation

    exact = Rotation.from_rotvec([[0.3, -0.2, 0.9], [0.0, 0.0, 0.0], [1.0, 2.0, -0.5]]).as_matrix()
    rounded = np.round(exact, 9)
    assert np.abs(np.swapaxes(rounded, 1, 2) @ rounded - np.eye(3)).max() > 1e-10  # what a file gives
    dofs = ((Dof("a", "rotation", (0, 0, 1)),), (), ())
    sk = Skeleton(("a", "b", "c"), [-1, 0, 1], np.zeros((3, 3)), rounded, dofs)
    R = sk.rest_rotations
    assert np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() < 1e-14
    assert np.abs(R - rounded).max() < 1e-8 and np.abs(R - exact).max() < 1e-8
    assert np.all(np.linalg.det(R) > 0)
    kept = Skeleton(("a", "b", "c"), [-1, 0, 1], np.zeros((3, 3)), R, dofs)
    assert np.array_equal(kept.rest_rotations, R)  # already rotations: stored bit for bit
    game = load_rig("game").skeleton.rest_rotations  # its file's rotations have 9 decimals
    assert np.abs(np.swapaxes(game, 1, 2) @ game - np.eye(3)).max() < 1e-14
