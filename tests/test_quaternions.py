"""mocap.quaternions against scipy's Rotation (the independent reference)."""

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from mocap.quaternions import matrix_from_quaternion, quaternion_from_matrix
from mocap.spline_tangents import spline_derivatives


def test_quaternions_of_matrices_are_scipys_with_w_at_least_zero():
    half_turns = Rotation.from_rotvec(np.pi * np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.8, 0], [0, 0.6, -0.8]]))
    for rotations in (Rotation.random(2000, random_state=3), half_turns, Rotation.identity(3)):
        M = rotations.as_matrix()
        ref = rotations.as_quat()
        ref *= np.where(ref[:, 3:] < 0, -1.0, 1.0)
        q = quaternion_from_matrix(M)
        np.testing.assert_allclose(q, ref, atol=1e-12)
        np.testing.assert_allclose(matrix_from_quaternion(q), M, atol=1e-12)
        np.testing.assert_allclose(matrix_from_quaternion(-3.0 * q), M, atol=1e-12)  # normalised first
    assert quaternion_from_matrix(np.zeros((2, 0, 3, 3))).shape == (2, 0, 4)


def test_spline_derivatives_are_scipys_clamped_spline():
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0, 4, 40))
    y = rng.normal(size=(40, 3, 2))
    np.testing.assert_allclose(spline_derivatives(t, y), CubicSpline(t, y, axis=0, bc_type="clamped")(t, 1),
                               atol=1e-10)
