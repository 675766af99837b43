"""Rotation matrices from axis-angle and Euler channels, batched over leading axes.

All functions are pure and vectorised: angles in radians, axes unit vectors, matrices act on column
vectors. Quaternions are scalar-last ``(x, y, z, w)`` (the order of ``scipy.spatial.transform``).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "AXIS_VECTORS",
    "apply_component_first",
    "euler_from_matrix",
    "matrix_and_moving_axes",
    "matrix_from_axes_angles",
    "matrix_from_axis_angle",
    "matrix_from_euler",
    "nearest_rotations",
    "rotation_angle_between",
    "rotation_angle_from_matrix",
    "rotation_vector_from_matrix",
    "skew",
    "tait_bryan_angles",
    "times_axis_rotation",
    "wrap_angle",
]

#: Below this cosine of the middle angle a three-axis decomposition is at gimbal lock.
_LOCK_TOL = 1e-9

#: Unit vectors for the channel letters of BVH and of the rig files.
AXIS_VECTORS = {
    "X": np.array([1.0, 0.0, 0.0]),
    "Y": np.array([0.0, 1.0, 0.0]),
    "Z": np.array([0.0, 0.0, 1.0]),
}


def skew(v: npt.ArrayLike) -> np.ndarray:
    """Cross-product matrix ``[v]×`` with ``skew(v) @ u == cross(v, u)``; ``v (..., 3) -> (..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def matrix_from_axis_angle(axis: npt.ArrayLike, angle: npt.ArrayLike) -> np.ndarray:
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


def rotation_angle_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation angles ``θ ∈ [0, π]`` (radians) of rotation matrices ``R (..., 3, 3)``:
    ``atan2(‖v‖, (tr R − 1)/2)`` with ``v = sin θ · axis`` from the skew part, accurate at every angle."""
    R = np.asarray(R, dtype=float)
    v = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    return np.arctan2(np.linalg.norm(v, axis=-1), 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0))


def nearest_rotations(R: np.ndarray) -> np.ndarray:
    """The proper rotations nearest ``R (..., 3, 3)`` (Frobenius norm): ``U Vᵀ`` of the SVD ``R = U S Vᵀ``,
    for matrices within rounding of a rotation (``det R > 0``; a file's 9 decimals leave ~1e-9)."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=float))
    return U @ Vt


def rotation_angle_between(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angles ``(F,)`` (radians, ``[0, π]``) of the rotations ``A Bᵀ`` for ``A, B (F, 3, 3)``: how far
    ``A`` is from ``B``, as :func:`rotation_angle_from_matrix` of the product, without forming it
    (numpy's stacked 3×3 products cost three times the nine row-by-row dot products used here)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)

    def entry(i: int, j: int) -> np.ndarray:  # (A Bᵀ)_ij = row i of A · row j of B
        return A[:, i, 0] * B[:, j, 0] + A[:, i, 1] * B[:, j, 1] + A[:, i, 2] * B[:, j, 2]

    vx, vy, vz = entry(2, 1) - entry(1, 2), entry(0, 2) - entry(2, 0), entry(1, 0) - entry(0, 1)
    trace = (A * B).sum(axis=(1, 2))
    return np.arctan2(0.5 * np.sqrt(vx * vx + vy * vy + vz * vz), 0.5 * (trace - 1.0))


def rotation_vector_from_matrix(R: np.ndarray) -> np.ndarray:
    """``log(R)`` as rotation vectors ``θ · axis`` ``(F, 3)`` of rotation matrices ``R (F, 3, 3)``.

    The axis is ``v / sin θ`` from the skew part; within 0.14 rad of π, where ``sin θ`` vanishes, it is
    read from the symmetric part ``(R + Rᵀ)/2 − cos θ I = (1 − cos θ) a aᵀ`` (its largest column, the
    sign taken from ``v``). A numpy-only, several times faster stand-in for scipy's ``as_rotvec``.
    """
    R = np.asarray(R, dtype=float)
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(v, axis=1)
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    theta = np.arctan2(s, c)
    small = s < 1e-12
    out = v * np.where(small, 1.0 + theta ** 2 / 6.0, theta / np.where(small, 1.0, s))[:, None]
    near = np.flatnonzero(theta > 3.0)
    if near.size:
        B = 0.5 * (R[near] + np.swapaxes(R[near], 1, 2)) - c[near, None, None] * np.eye(3)
        k = np.argmax(np.einsum("fii->fi", B), axis=1)
        axis = B[np.arange(near.size), :, k]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        axis *= np.where(np.einsum("fa,fa->f", axis, v[near]) < 0, -1.0, 1.0)[:, None]
        out[near] = axis * theta[near, None]
    return out


def matrix_from_euler(order: str, angles: npt.ArrayLike) -> np.ndarray:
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


def euler_from_matrix(order: str, matrix: npt.ArrayLike) -> np.ndarray:
    """Inverse of :func:`matrix_from_euler` for three distinct axes; ``(..., 3, 3) -> (..., 3)`` radians."""
    # scipy is imported on use: it costs a few tenths of a second of every command's start-up
    from scipy.spatial.transform import Rotation

    order = order.upper()
    if len(order) != 3 or len(set(order)) != 3:
        raise ValueError(f"euler_from_matrix needs three distinct axes, got {order!r}")
    m = np.asarray(matrix, dtype=float)
    flat = m.reshape(-1, 3, 3)
    # Upper-case letters make scipy use intrinsic rotations, matching R(a0) R(a1) R(a2).
    angles = Rotation.from_matrix(flat).as_euler(order)
    return angles.reshape(m.shape[:-2] + (3,))


def wrap_angle(a: npt.ArrayLike) -> np.ndarray:
    """Angles wrapped into ``[−π, π)`` radians."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def matrix_from_axes_angles(axes: npt.ArrayLike, angles: npt.ArrayLike) -> np.ndarray:
    """Product ``R(a₁, θ₁) R(a₂, θ₂) …`` of rotations about ordered axes (a joint's rotation DOFs).

    Parameters
    ----------
    axes : ndarray (K, 3), unit vectors, in the order the rotations are applied (outermost first)
    angles : ndarray (..., K), radians

    Returns
    -------
    ndarray (..., 3, 3); the identity for ``K = 0``
    """
    return matrix_and_moving_axes(axes, angles, moving=False)[0]


def matrix_and_moving_axes(axes: npt.ArrayLike, angles: npt.ArrayLike, *,
                           moving: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`matrix_from_axes_angles` and the axes as the product turns them, ``[a₁, R₁a₂, R₁R₂a₃, …]``
    ``(..., 3, K)`` — the moving-axis Jacobian of the product's orientation (empty with ``moving=False``)."""
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    angles = np.asarray(angles, dtype=float)
    lead = angles.shape[:-1]
    K = axes.shape[0]
    theta = angles.reshape(-1, K).T  # (K, N): component first, see times_axis_rotation
    N = theta.shape[1]
    R = np.zeros((3, 3, N))
    R[0, 0] = R[1, 1] = R[2, 2] = 1.0
    moved = np.empty((3, K if moving else 0, N))
    cos, sin = np.cos(theta), np.sin(theta)
    for k in range(K):
        if moving:
            moved[:, k] = apply_component_first(R, axes[k])
        R = times_axis_rotation(R, axes[k], cos[k], sin[k])
    return R.transpose(2, 0, 1).reshape(lead + (3, 3)), moved.transpose(2, 0, 1).reshape(lead + (3, moved.shape[1]))


def apply_component_first(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R v`` for rotations stored component first, ``R (3, 3, N)``, and a vector ``v (3,)`` or
    vectors ``(3, N)``: ``(3, N)`` (see :func:`times_axis_rotation` for the layout)."""
    v = v[:, None] if v.ndim == 1 else v
    return R[:, 0] * v[0] + R[:, 1] * v[1] + R[:, 2] * v[2]


def times_axis_rotation(R: np.ndarray, axis: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """``R · R(axis, θ)`` for rotations stored component first, ``R (3, 3, N)``, a unit ``axis (3,)``
    and ``cos θ``, ``sin θ`` ``(N,)``.

    Component first (the N rotations in the innermost axis) because numpy then runs every operation
    over the N in its inner loop; stacked ``(N, 3, 3)`` products loop over threes, ~10× slower. About a
    coordinate axis (most DOFs) only the two other columns of ``R`` mix; otherwise it is Rodrigues'
    formula multiplied out, ``R R(a, θ) = cos θ · R + (1 − cos θ) · (R a) aᵀ + sin θ · R [a]×``.
    """
    k = int(np.argmax(np.abs(axis)))
    if abs(axis[k]) == 1.0:
        sin = sin if axis[k] > 0 else -sin
        i, j = (k + 1) % 3, (k + 2) % 3  # R(e_k, θ) turns e_i towards e_j
        out = np.empty_like(R)
        out[:, k] = R[:, k]
        out[:, i] = cos * R[:, i] + sin * R[:, j]
        out[:, j] = cos * R[:, j] - sin * R[:, i]
        return out
    Ra = apply_component_first(R, axis)  # (3, N)
    return cos * R + ((1.0 - cos) * Ra)[:, None, :] * axis[None, :, None] + sin * np.einsum("abn,bc->acn", R, skew(axis))


def tait_bryan_angles(axes: npt.ArrayLike, R: npt.ArrayLike, *, first_at_lock: npt.ArrayLike = 0.0
                      ) -> np.ndarray:
    """Both solutions θ of ``R(a₁, θ₁) R(a₂, θ₂) R(a₃, θ₃) = R`` for three orthonormal axes.

    The one decomposition of a rotation into angles about a joint's ordered axes, used wherever a
    rotation becomes DOF values (interpolation, retargeting, the IK's root initialisation). With
    ``B = s·[a₁ a₂ a₃]`` (columns, ``s = ±1`` so that ``det B = +1``) and ``M = Bᵀ R B =
    R_x(sθ₁) R_y(sθ₂) R_z(sθ₃)``: ``sθ₂ = atan2(M₀₂, ±√(M₁₂² + M₂₂²))``, ``sθ₁ = atan2(−M₁₂, M₂₂)``
    (+π on the second branch) and ``sθ₃`` from ``(R_x R_y)ᵀ M``. At gimbal lock (``cos θ₂ = 0``) only
    ``θ₁ ± θ₃`` is determined: ``θ₁`` is then ``first_at_lock``. Exact: both reproduce ``R`` to rounding.

    Parameters
    ----------
    axes : ndarray (..., 3, 3), rows ``a₁, a₂, a₃``, mutually orthogonal unit vectors (either handedness)
    R : ndarray (..., 3, 3), rotation matrices
    first_at_lock : ndarray (...) or float, radians, ``θ₁`` where the decomposition is locked

    Returns
    -------
    ndarray (..., 2, 3) radians, each angle within ``[−π, π]``: the branch with ``|θ₂| ≤ π/2`` first
    """
    axes = np.asarray(axes, dtype=float)
    R = np.asarray(R, dtype=float)
    B = np.swapaxes(axes, -1, -2)
    s = np.where(np.linalg.det(B) < 0.0, -1.0, 1.0)
    B = B * s[..., None, None]
    M = np.swapaxes(B, -1, -2) @ R @ B
    lock_value = s * np.asarray(first_at_lock, dtype=float)
    cb = np.hypot(M[..., 1, 2], M[..., 2, 2])
    locked = cb < _LOCK_TOL
    out = []
    for branch in (0, 1):
        b = np.arctan2(M[..., 0, 2], cb if branch == 0 else -cb)
        a = np.arctan2(-M[..., 1, 2], M[..., 2, 2]) + (np.pi if branch else 0.0)
        a = np.where(locked, lock_value, a)
        ca, sa, cbb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        # N = (R_x(a) R_y(b))ᵀ M = R_z(c): c = atan2(N₁₀, N₀₀)
        n00 = cbb * M[..., 0, 0] + sa * sb * M[..., 1, 0] - ca * sb * M[..., 2, 0]
        n10 = ca * M[..., 1, 0] + sa * M[..., 2, 0]
        c = np.arctan2(n10, n00)
        out.append(np.stack([wrap_angle(a) if branch else a, b, c], -1))
    return s[..., None, None] * np.stack(out, -2)
