"""Closed-form starting poses for marker IK: a rigid fit of the root segment's markers.

A local solver started from the rest pose can fall into the wrong basin (a subject walking along −X
is 180° of yaw away from a T-pose facing +X). So the first frame, and the first frame after a long gap
of the root markers, starts from the root pose that best fits the root segment's markers rigidly
(Kabsch), converted into the root joint's DOF values.
"""

from __future__ import annotations

import math

import numpy as np

from mocap.rotations import matrix_from_axis_angle, tait_bryan_angles
from mocap.skeleton import Skeleton

__all__ = ["rigid_fit", "root_dofs_from_transform", "unwrap_towards"]


def rigid_fit(model: np.ndarray, measured: np.ndarray, weights: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, float]:
    """The rotation and translation that best map ``model`` points onto ``measured`` ones (Kabsch).

    Minimises ``Σ wₚ ‖R modelₚ + t − measuredₚ‖²`` over proper rotations ``R``.

    Parameters
    ----------
    model, measured : ndarray (P, 3), metres, P ≥ 3 and not all on a line
    weights : ndarray (P,) ≥ 0, or None for equal weights

    Returns
    -------
    R : ndarray (3, 3); t : ndarray (3,) metres; rms : float, metres (the fit's weighted RMS residual)
    """
    a = np.asarray(model, dtype=float)
    b = np.asarray(measured, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"model and measured must both have shape (P, 3), got {a.shape} and {b.shape}")
    w = np.ones(len(a)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(a),):
        raise ValueError(f"weights must have shape ({len(a)},), got {w.shape}")
    wsum = w.sum()
    if wsum <= 0:
        raise ValueError("rigid_fit needs a positive total weight")
    ca_ = (w[:, None] * a).sum(0) / wsum
    cb = (w[:, None] * b).sum(0) / wsum
    A, B = a - ca_, b - cb
    Hm = (w[:, None] * A).T @ B  # (3, 3) cross-covariance
    U, _, Vt = np.linalg.svd(Hm)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    t = cb - R @ ca_
    res = (A @ R.T) - B
    rms = float(np.sqrt((w * (res**2).sum(1)).sum() / wsum))
    return R, t, rms


def unwrap_towards(value: float, reference: float, lower: float, upper: float) -> float:
    """``value + 2πk`` closest to ``reference`` that lies in ``[lower, upper]`` (``value`` if none does)."""
    best = value
    best_d = math.inf
    for k in range(-3, 4):
        v = value + 2 * math.pi * k
        if lower - 1e-12 <= v <= upper + 1e-12 and abs(v - reference) < best_d:
            best, best_d = v, abs(v - reference)
    return best


def _rotation_of(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    R = np.eye(3)
    for a, th in zip(axes, angles):
        R = R @ matrix_from_axis_angle(a, th)
    return R


def _rotation_angles(axes: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Angles θ with ``R(a₁, θ₁) R(a₂, θ₂) … = R`` (least squares when not exactly representable)."""
    n = len(axes)
    if n == 0:
        return np.zeros(0)
    if n == 3 and np.abs(axes @ axes.T - np.eye(3)).max() < 1e-9:
        return tait_bryan_angles(axes, R)[0]  # the branch with the middle angle within ±90°
    # General case (1, 2 or more than 3 axes, or non-orthogonal ones): Gauss–Newton on the rotation
    # error from a few starting angles of the first axis, keep the best. (scipy.optimize is imported
    # here: it costs over a second of start-up, in every command and batch worker, for a rare case.)
    from scipy.optimize import least_squares

    def err(th: np.ndarray) -> np.ndarray:
        return (_rotation_of(axes, th) - R).ravel()

    best_x, best_cost = np.zeros(n), math.inf
    for start in (0.0, math.pi / 2, math.pi, -math.pi / 2):
        x0 = np.zeros(n)
        x0[0] = start
        sol = least_squares(err, x0, method="lm")
        if start == 0.0 or sol.cost < best_cost:
            best_x, best_cost = sol.x, sol.cost
    return np.asarray(best_x)


def root_dofs_from_transform(skeleton: Skeleton, world_T_root: np.ndarray, q: np.ndarray, *,
                             root: int | None = None) -> np.ndarray:
    """Set the root joint's DOFs in ``q (D,)`` so that the root frame is (as near as its DOFs allow)
    ``world_T_root (4, 4)``; returns a new ``q`` with the other DOFs unchanged.

    Follows the joint convention ``world_T_root = Translate(offset + Σ tᵢ axisᵢ) · R_rest · Π R(aₖ, θₖ)``:
    the translations are the least-squares solution along their axes, the rotations the (Davenport)
    angles of ``R_restᵀ R``. Rotation DOFs whose range exceeds a turn are unwrapped towards their value
    in ``q``; everything is clipped into the limits.
    """
    r = skeleton.roots[0] if root is None else int(root)
    q = np.array(q, dtype=float, copy=True)
    idx = np.flatnonzero(skeleton.dof_joint == r)
    rot = idx[skeleton.dof_is_rotation[idx]]
    trans = idx[~skeleton.dof_is_rotation[idx]]
    T = np.asarray(world_T_root, dtype=float)
    if trans.size:
        A = skeleton.dof_axis[trans].T  # (3, n_t)
        q[trans] = np.linalg.lstsq(A, T[:3, 3] - skeleton.offsets[r], rcond=None)[0]
    if rot.size:
        R_local = skeleton.rest_rotations[r].T @ T[:3, :3]
        angles = _rotation_angles(skeleton.dof_axis[rot], R_local)
        for i, th in zip(rot, angles):
            lo, hi = skeleton.lower[i], skeleton.upper[i]
            q[i] = unwrap_towards(float(th), float(q[i]), lo, hi) if hi - lo > 2 * math.pi else th
    return np.clip(q, skeleton.lower, skeleton.upper)
