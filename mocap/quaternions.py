"""Unit quaternions, scalar-last ``(x, y, z, w)`` as everywhere in the project (and in scipy and glTF).

Batched over leading axes; pure functions. Conversions to and from matrices go through
``scipy.spatial.transform.Rotation``; the products and slerp are written out because they run on
arrays of any shape inside the keyframe search.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "matrix_from_quaternion",
    "quaternion_from_axis_angle",
    "quaternion_from_matrix",
    "quaternion_multiply",
    "slerp",
]


def quaternion_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``(sin(θ/2)·a, cos(θ/2))`` for unit ``axis (…, 3)`` and ``angle (…)`` radians → ``(…, 4)``."""
    angle = np.asarray(angle, dtype=float)
    h = 0.5 * angle[..., None]
    return np.concatenate([np.sin(h) * np.asarray(axis, dtype=float), np.cos(h)], axis=-1)


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of scalar-last quaternions (the rotation ``R(a) @ R(b)``)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def matrix_from_quaternion(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(…, 3, 3)`` of quaternions ``(…, 4)`` (normalised first; nonzero)."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def quaternion_from_matrix(matrix: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(…, 4)`` of rotation matrices ``(…, 3, 3)``, with ``w ≥ 0`` (scipy's sign).

    Shepperd's method: from whichever of ``w, x, y, z`` is largest (the trace and the diagonal tell),
    so that no division is by a small number. (Written out rather than through scipy, whose
    ``spatial`` package costs ~0.5 s of import to the first key search of a process.)
    """
    m = np.asarray(matrix, dtype=float)
    flat = m.reshape(-1, 3, 3)
    d = np.stack([flat[:, 0, 0] + flat[:, 1, 1] + flat[:, 2, 2], flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]], 1)
    k = np.argmax(d, axis=1)
    m00, m11, m22 = flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]
    a = flat[:, 2, 1] - flat[:, 1, 2]  # 4 w x
    b = flat[:, 0, 2] - flat[:, 2, 0]  # 4 w y
    c = flat[:, 1, 0] - flat[:, 0, 1]  # 4 w z
    xy, xz, yz = flat[:, 0, 1] + flat[:, 1, 0], flat[:, 0, 2] + flat[:, 2, 0], flat[:, 1, 2] + flat[:, 2, 1]
    q = np.empty((flat.shape[0], 4))
    with np.errstate(invalid="ignore", divide="ignore"):
        cases = (
            (np.stack([a, b, c, 1 + m00 + m11 + m22], 1)),  # from w: 4w·(x, y, z), 4w²
            (np.stack([1 + m00 - m11 - m22, xy, xz, a], 1)),  # from x
            (np.stack([xy, 1 - m00 + m11 - m22, yz, b], 1)),  # from y
            (np.stack([xz, yz, 1 - m00 - m11 + m22, c], 1)),  # from z
        )
        for i, v in enumerate(cases):
            sel = k == i
            q[sel] = v[sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, 3:] < 0, -1.0, 1.0)
    return q.reshape(m.shape[:-2] + (4,))


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """glTF's spherical linear interpolation on the short arc; ``q0, q1 (…, 4)``, ``u (…)`` in [0, 1].

    With ``d = q₀·q₁``, ``a = arccos|d|`` and ``s = sign d``:
    ``sin(a(1−u))/sin a · q₀ + s · sin(au)/sin a · q₁`` (linear where ``sin a`` vanishes), normalised.
    """
    u = np.asarray(u, dtype=float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    s = np.where(d < 0.0, -1.0, 1.0)
    a = np.arccos(np.clip(np.abs(d), 0.0, 1.0))
    sa = np.sin(a)
    small = sa < 1e-9
    safe = np.where(small, 1.0, sa)
    w0 = np.where(small, 1.0 - u, np.sin(a * (1.0 - u)) / safe)
    w1 = np.where(small, u, np.sin(a * u) / safe) * s
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
