"""4x4 homogeneous transforms for rendering: pure numpy, column vectors, batch axes first.

``x_world = world_T_object @ x_object`` (docs/CONVENTIONS.md). Every function accepts leading batch
axes and returns ``float64`` arrays; nothing here touches OpenGL.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mocap.rotations import matrix_from_axis_angle as matrix_from_axis_angle_3
from mocap.rotations import matrix_from_euler

__all__ = [
    "invert_rigid",
    "look_at",
    "matrix_from_axis_angle",
    "matrix_from_euler_xyz",
    "matrix_from_rotation",
    "matrix_from_rotation_vector",
    "matrix_from_scale",
    "matrix_from_translation",
    "rotation_vector_from_matrix",
    "rotations_aligning_z",
]


def matrix_from_translation(t: npt.ArrayLike) -> np.ndarray:
    """``Translate(t)``: ``t (..., 3)`` metres -> ``(..., 4, 4)``."""
    t = np.asarray(t, dtype=float)
    out = np.zeros(t.shape[:-1] + (4, 4))
    out[..., 0, 0] = out[..., 1, 1] = out[..., 2, 2] = out[..., 3, 3] = 1.0
    out[..., :3, 3] = t
    return out


def matrix_from_scale(s: npt.ArrayLike) -> np.ndarray:
    """``Scale(s)``: ``s (..., 3)`` or a scalar (uniform) -> ``(..., 4, 4)``."""
    s = np.asarray(s, dtype=float)
    if s.ndim == 0:
        s = np.full(3, float(s))
    out = np.zeros(s.shape[:-1] + (4, 4))
    out[..., 0, 0], out[..., 1, 1], out[..., 2, 2] = s[..., 0], s[..., 1], s[..., 2]
    out[..., 3, 3] = 1.0
    return out


def matrix_from_rotation(r: np.ndarray) -> np.ndarray:
    """Embed rotations ``r (..., 3, 3)`` in ``(..., 4, 4)`` transforms without translation."""
    r = np.asarray(r, dtype=float)
    out = np.zeros(r.shape[:-2] + (4, 4))
    out[..., :3, :3] = r
    out[..., 3, 3] = 1.0
    return out


def _rotation3_from_axis_angle(axis: npt.ArrayLike, angle: npt.ArrayLike) -> np.ndarray:
    """Rodrigues (``mocap.rotations``) for axes of any length; a zero axis gives the identity."""
    axis = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    u = np.divide(axis, norm, out=np.zeros_like(axis), where=norm > 0)
    return matrix_from_axis_angle_3(u, np.where(norm[..., 0] > 0, angle, 0.0))


def matrix_from_axis_angle(axis: npt.ArrayLike, angle: npt.ArrayLike) -> np.ndarray:
    """``Rotate(axis, angle)`` like ``glRotate`` but in radians: ``axis (..., 3)``, ``angle (...)``.

    Rodrigues: ``R = c I + s [u]x + (1 - c) u uᵀ`` with ``u = axis / |axis|``. Returns ``(..., 4, 4)``.
    """
    return matrix_from_rotation(_rotation3_from_axis_angle(axis, angle))


def matrix_from_rotation_vector(rvec: np.ndarray) -> np.ndarray:
    """Rotation vector (OpenCV ``rvec``, axis * angle in radians) ``(..., 3)`` -> ``(..., 3, 3)``.

    Equals ``cv2.Rodrigues(rvec)[0]``.
    """
    rvec = np.asarray(rvec, dtype=float)
    angle = np.linalg.norm(rvec, axis=-1)
    return _rotation3_from_axis_angle(rvec, angle)


def rotation_vector_from_matrix(r: np.ndarray) -> np.ndarray:
    """Rotation ``(3, 3)`` -> rotation vector ``(3,)`` radians (the inverse of the above)."""
    r = np.asarray(r, dtype=float)
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-12:
        return 0.5 * w
    if np.pi - angle < 1e-6:  # near 180 degrees: axis from the symmetric part
        m = (r + np.eye(3)) / 2.0
        axis = m[int(np.argmax(np.diag(m)))]
        axis = axis / np.linalg.norm(axis)
        return axis * angle
    return w / (2.0 * np.sin(angle)) * angle


def matrix_from_euler_xyz(angles: npt.ArrayLike) -> np.ndarray:
    """``Rx(a) @ Ry(b) @ Rz(c)``: the seed's ``glRotate(x); glRotate(y); glRotate(z)``.

    ``angles (..., 3)`` radians -> ``(..., 4, 4)``.
    """
    return matrix_from_rotation(matrix_from_euler("XYZ", angles))


def rotations_aligning_z(direction: np.ndarray) -> np.ndarray:
    """Rotations whose third column is ``direction / |direction|``: ``(N, 3)`` -> ``(N, 3, 3)``.

    The first column is horizontal where possible (perpendicular to world Z), which keeps capsule
    tessellation from twisting between frames. Zero vectors get a rotation whose third column is +Z.
    """
    d = np.asarray(direction, dtype=float).reshape(-1, 3)
    length = np.linalg.norm(d, axis=1, keepdims=True)
    ok = length[:, 0] > 1e-12
    z = np.where(ok[:, None], d / np.where(ok, length[:, 0], 1.0)[:, None], [0.0, 0.0, 1.0])
    ref = np.where((np.abs(z[:, 2]) > 0.99)[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def invert_rigid(a_T_b: np.ndarray) -> np.ndarray:
    """``b_T_a`` from a rigid ``a_T_b (..., 4, 4)`` (rotation + translation, no scale)."""
    a_T_b = np.asarray(a_T_b, dtype=float)
    r = a_T_b[..., :3, :3]
    t = a_T_b[..., :3, 3]
    out = np.zeros_like(a_T_b)
    rt = np.swapaxes(r, -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t)
    out[..., 3, 3] = 1.0
    return out


def look_at(eye: npt.ArrayLike, target: npt.ArrayLike, up: npt.ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``world_T_camera (4, 4)`` of an OpenCV camera (x right, y down, z forward) at ``eye`` looking
    at ``target``, with world ``up`` pointing up in the image. Metres."""
    eye = np.asarray(eye, dtype=float)
    target = np.asarray(target, dtype=float)
    up = np.asarray(up, dtype=float)
    z = target - eye
    if np.linalg.norm(z) < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: pick any horizontal right vector
        x = np.cross(z, [0.0, 1.0, 0.0] if abs(up[1]) < 0.9 else [1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, y, z, eye
    return out
