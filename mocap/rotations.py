"""Rotation matrices from axis-angle and Euler channels, batched over leading axes.

All functions are pure and vectorised: angles in radians, axes unit vectors, matrices act on column
vectors. Quaternions are scalar-last ``(x, y, z, w)`` (the order of ``scipy.spatial.transform``).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "matrix_from_axis_angle",
    "skew",
    "AXIS_VECTORS",
    "matrix_from_euler",
    "euler_from_matrix",
]

#: Unit vectors for the channel letters of BVH and of the rig files.
AXIS_VECTORS = {
    "X": np.array([1.0, 0.0, 0.0]),
    "Y": np.array([0.0, 1.0, 0.0]),
    "Z": np.array([0.0, 0.0, 1.0]),
}


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v]×`` with ``skew(v) @ u == cross(v, u)``; ``v (..., 3) -> (..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def matrix_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, the seed's ``R(θ, w) l = l cos θ + (1 − cos θ)(w·l) w + (w × l) sin θ``.

    Parameters
    ----------
    axis : ndarray, shape (3,) or (..., 3), unit vector(s)
    angle : ndarray, shape (...), radians

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)
    c = np.cos(angle)[..., None, None]
    s = np.sin(angle)[..., None, None]
    outer = axis[..., :, None] * axis[..., None, :]
    return c * np.eye(3) + (1.0 - c) * outer + s * skew(axis)


def matrix_from_euler(order: str, angles: np.ndarray) -> np.ndarray:
    """Product ``R(order[0], a0) @ R(order[1], a1) @ …`` (intrinsic rotations, the BVH convention).

    ``order`` is a string of axis letters such as ``"ZXY"``; ``angles (..., len(order))`` radians.
    """
    angles = np.asarray(angles, dtype=float)
    if angles.shape[-1] != len(order):
        raise ValueError(f"order {order!r} needs {len(order)} angles, got shape {angles.shape}")
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for k, letter in enumerate(order.upper()):
        out = out @ matrix_from_axis_angle(AXIS_VECTORS[letter], angles[..., k])
    return out


def euler_from_matrix(order: str, matrix: np.ndarray) -> np.ndarray:
    """Inverse of :func:`matrix_from_euler` for three distinct axes; ``(..., 3, 3) -> (..., 3)`` radians."""
    from scipy.spatial.transform import Rotation

    order = order.upper()
    if len(order) != 3 or len(set(order)) != 3:
        raise ValueError(f"euler_from_matrix needs three distinct axes, got {order!r}")
    m = np.asarray(matrix, dtype=float)
    flat = m.reshape(-1, 3, 3)
    # Upper-case letters make scipy use intrinsic rotations, matching R(a0) R(a1) R(a2).
    angles = Rotation.from_matrix(flat).as_euler(order)
    return angles.reshape(m.shape[:-2] + (3,))
