"""Forward kinematics of an :class:`~mocap.osim.model.OsimModel` in numpy.

Poses are vectors of all the model's coordinates in ``model.coordinates`` order, ``q (C,)`` or
``(F, C)`` (radians, metres); results are in the model's ground frame (metres; Y up for OpenSim's
models). Coupled coordinates are inputs like the others: :func:`apply_couplers` sets them from their
independent coordinates first, as OpenSim's constraints would.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mocap.osim.model import Joint, OsimModel

__all__ = [
    "apply_couplers",
    "body_origins",
    "body_transforms",
    "default_coordinates",
    "joint_transforms",
    "marker_positions",
    "rotation_about_axis",
    "transform_from_xyz",
]


def rotation_about_axis(axis: np.ndarray, angle: ArrayLike) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` by ``angle`` (radians, any shape) about the unit ``axis (3,)``."""
    angle = np.asarray(angle, dtype=float)
    x, y, z = (float(v) for v in axis)
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    R = np.empty(angle.shape + (3, 3))
    R[..., 0, 0] = t * x * x + c
    R[..., 0, 1] = t * x * y - s * z
    R[..., 0, 2] = t * x * z + s * y
    R[..., 1, 0] = t * x * y + s * z
    R[..., 1, 1] = t * y * y + c
    R[..., 1, 2] = t * y * z - s * x
    R[..., 2, 0] = t * x * z - s * y
    R[..., 2, 1] = t * y * z + s * x
    R[..., 2, 2] = t * z * z + c
    return R


def transform_from_xyz(translation: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    """OpenSim's offset transform ``(4, 4)``: ``translation`` (3,) metres and ``orientation`` (3,)
    radians as a body-fixed X–Y–Z sequence, ``R = Rx(a) · Ry(b) · Rz(c)``."""
    a, b, c = (float(v) for v in orientation)
    T = np.eye(4)
    T[:3, :3] = (rotation_about_axis(np.array([1.0, 0, 0]), a) @ rotation_about_axis(np.array([0, 1.0, 0]), b)
                 @ rotation_about_axis(np.array([0, 0, 1.0]), c))
    T[:3, 3] = np.asarray(translation, dtype=float)
    return T


def _as_poses(model: OsimModel, q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    C = len(model.coordinates)
    if q.shape[-1:] != (C,) or q.ndim > 2:
        raise ValueError(f"q must have shape (C,) or (F, C) with C = {C}, got {q.shape}")
    return q.reshape(-1, C)


def apply_couplers(model: OsimModel, q: np.ndarray) -> np.ndarray:
    """``q`` with every coupled coordinate set to ``scale · f(independent)`` (same shape, a copy)."""
    q = np.array(q, dtype=float, copy=True)
    index = {c.name: i for i, c in enumerate(model.coordinates)}
    # a coupler may depend on another coupler's result: repeat as many times as there are couplers
    for _ in range(max(1, len(model.couplers))):
        for cc in model.couplers:
            q[..., index[cc.dependent]] = cc.scale * cc.function(q[..., index[cc.independent]])
    return q


def joint_transforms(joint: Joint, values: dict[str, np.ndarray], n: int) -> np.ndarray:
    """The joint's ``F_T_M (n, 4, 4)`` for coordinate values ``values[name] (n,)``."""
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for ax in joint.axes:
        x = values[ax.coordinate] if ax.coordinate is not None else np.zeros(n)
        v = ax.function(x)
        if ax.is_rotation:
            T[:, :3, :3] = T[:, :3, :3] @ rotation_about_axis(ax.axis, v)
        else:
            T[:, :3, 3] += v[:, None] * ax.axis
    return T


def body_transforms(model: OsimModel, q: np.ndarray) -> np.ndarray:
    """``ground_T_body (F, B, 4, 4)`` for poses ``q (F, C)`` (or ``(B, 4, 4)`` for ``q (C,)``);
    bodies in ``model.bodies`` order, ground first."""
    single = np.ndim(q) == 1
    Q = _as_poses(model, q)
    n = Q.shape[0]
    values = {c.name: Q[:, i] for i, c in enumerate(model.coordinates)}
    index = {b: i for i, b in enumerate(model.bodies)}
    out = np.empty((n, len(model.bodies), 4, 4))
    out[:, 0] = np.eye(4)
    for joint in model.joints:
        parent = out[:, index[joint.parent]]
        out[:, index[joint.child]] = (parent @ joint.parent_T_frame @ joint_transforms(joint, values, n)
                                      @ np.linalg.inv(joint.child_T_frame))
    return out[0] if single else out


def body_origins(model: OsimModel, q: np.ndarray) -> np.ndarray:
    """Body origins in ground ``(F, B, 3)`` (or ``(B, 3)``), metres."""
    return body_transforms(model, q)[..., :3, 3]


def marker_positions(model: OsimModel, q: np.ndarray) -> np.ndarray:
    """Marker positions in ground ``(F, M, 3)`` (or ``(M, 3)``), metres, in ``model.markers`` order."""
    T = body_transforms(model, q)
    index = {b: i for i, b in enumerate(model.bodies)}
    bodies = np.array([index[m.body] for m in model.markers], dtype=int)
    local = np.array([m.location for m in model.markers]).reshape(-1, 3)
    Tm = T[..., bodies, :, :]  # (..., M, 4, 4)
    return np.einsum("...mij,mj->...mi", Tm[..., :3, :3], local) + Tm[..., :3, 3]


def default_coordinates(model: OsimModel) -> np.ndarray:
    """Default values of all coordinates ``(C,)`` (radians or metres), couplers applied."""
    return apply_couplers(model, np.array([c.default for c in model.coordinates]))
