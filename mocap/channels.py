"""A skeleton's DOFs grouped into **channels** that interpolate as rotations, and the way back to DOFs.

A pose ``q`` holds Euler-like DOF angles, which are a poor thing to interpolate: the curve between
two keys depends on the axis order and goes the long way round near gimbal lock. So the DOFs are
grouped into channels:

* a **free** joint has exactly three rotation DOFs about mutually orthogonal axes (every BVH joint, the
  pelvis and hips of the human rig). Its rotation ``R(a₁,θ₁)·R(a₂,θ₂)·R(a₃,θ₃)`` is one unit-quaternion
  channel. Every rotation is reachable, so any quaternion converts back to three angles exactly
  (:func:`euler_from_quaternion`, by :func:`mocap.rotations.tait_bryan_angles`).
* every rotation DOF of any other joint (a knee's one, a wrist's two) is a **hinge** channel of its own:
  the quaternion ``(sin(θ/2)·a, cos(θ/2))`` of a rotation about its fixed axis ``a``. Slerp and Hermite
  combinations of such quaternions stay in their plane, so a hinge too converts back exactly
  (``θ = 2·atan2(v·a, w)``). Slerping a two-DOF joint's *whole* rotation would leave the joint's DOF
  manifold and could not be converted back.
* every translation DOF is a scalar channel (metres along its axis in the parent frame).

A joint's rotation is its rest rotation times the product of its rotation channels in DOF order.
Converting back, each angle is taken on the 2π branch nearest to a reference pose, and a free joint's
Euler solution (there are two) is the one nearest to it too, so curves stay continuous.
Quaternions are scalar-last ``(x, y, z, w)``. :mod:`mocap.interpolation` interpolates channels.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.arrays import frozen_array
from mocap.quaternions import (
    matrix_from_quaternion,
    quaternion_from_axis_angle,
    quaternion_multiply,
)
from mocap.rotations import matrix_from_axis_angle, tait_bryan_angles, wrap_angle
from mocap.skeleton import Skeleton

__all__ = [
    "ChannelLayout",
    "Channels",
    "Tangents",
    "channel_layout",
    "channel_rates",
    "channels_from_q",
    "dof_rates",
    "euler_from_quaternion",
    "q_from_channels",
    "rate_tangents",
]

_ORTHO_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class ChannelLayout:
    """How a skeleton's DOFs group into interpolation channels (see the module docstring).

    ``R`` rotation channels (free joints and hinges, joint by joint in DOF order), ``T`` translation DOFs.

    rot_joint : (R,) int; rot_free : (R,) bool; rot_order : (R,) int, position among its joint's channels
    rot_dofs : (R, 3) int columns of ``q`` (a hinge uses column 0, the rest are −1)
    rot_axes : (R, 3, 3) DOF axes as rows in the joint frame (a hinge: row 0)
    free_basis : (R, 3, 3) ``B = s·[a₁ a₂ a₃]`` (columns) with ``det B = +1``; free_sign : (R,) ``s``
    trans_dof, trans_joint : (T,) int; trans_axis : (T, 3) in the parent frame
    joint_rot : per joint, its rotation channels in order
    """

    skeleton: Skeleton
    rot_joint: np.ndarray
    rot_free: np.ndarray
    rot_order: np.ndarray
    rot_dofs: np.ndarray
    rot_axes: np.ndarray
    free_basis: np.ndarray
    free_sign: np.ndarray
    trans_dof: np.ndarray
    trans_joint: np.ndarray
    trans_axis: np.ndarray
    joint_rot: tuple[tuple[int, ...], ...] = field(repr=False)

    @property
    def n_rot(self) -> int:
        return int(self.rot_joint.size)

    @property
    def n_trans(self) -> int:
        return int(self.trans_dof.size)

    @property
    def free(self) -> np.ndarray:
        """Indices of the free channels."""
        return np.flatnonzero(self.rot_free)

    @property
    def hinge(self) -> np.ndarray:
        """Indices of the hinge channels."""
        return np.flatnonzero(~self.rot_free)

    def is_free_joint(self, joint: int) -> bool:
        chans = self.joint_rot[joint]
        return len(chans) == 1 and bool(self.rot_free[chans[0]])


_LAYOUTS: weakref.WeakKeyDictionary[Skeleton, ChannelLayout] = weakref.WeakKeyDictionary()


def channel_layout(skeleton: Skeleton) -> ChannelLayout:
    """The (cached) :class:`ChannelLayout` of ``skeleton``."""
    cached = _LAYOUTS.get(skeleton)
    if cached is not None:
        return cached
    rot_joint: list[int] = []
    rot_free: list[bool] = []
    rot_order: list[int] = []
    rot_dofs: list[list[int]] = []
    rot_axes: list[np.ndarray] = []
    basis: list[np.ndarray] = []
    sign: list[float] = []
    trans_dof: list[int] = []
    trans_joint: list[int] = []
    trans_axis: list[np.ndarray] = []
    joint_rot: list[tuple[int, ...]] = []
    d0 = 0
    for j, dofs in enumerate(skeleton.joint_dofs):
        cols = list(range(d0, d0 + len(dofs)))
        rot = [c for c in cols if skeleton.dof_is_rotation[c]]
        for c in cols:
            if not skeleton.dof_is_rotation[c]:
                trans_dof.append(c)
                trans_joint.append(j)
                trans_axis.append(skeleton.dof_axis[c])
        axes = skeleton.dof_axis[rot] if rot else np.zeros((0, 3))
        chans = []
        if len(rot) == 3 and np.abs(axes @ axes.T - np.eye(3)).max() < _ORTHO_TOL:
            B = axes.T.copy()
            s = float(np.sign(np.linalg.det(B)))
            chans.append(len(rot_joint))
            rot_joint.append(j)
            rot_free.append(True)
            rot_order.append(0)
            rot_dofs.append(rot)
            rot_axes.append(axes)
            basis.append(s * B)
            sign.append(s)
        else:
            for order, c in enumerate(rot):
                chans.append(len(rot_joint))
                rot_joint.append(j)
                rot_free.append(False)
                rot_order.append(order)
                rot_dofs.append([c, -1, -1])
                rot_axes.append(np.array([skeleton.dof_axis[c], np.zeros(3), np.zeros(3)]))
                basis.append(np.eye(3))
                sign.append(1.0)
        joint_rot.append(tuple(chans))
        d0 += len(dofs)
    layout = ChannelLayout(
        skeleton=skeleton,
        rot_joint=frozen_array(rot_joint, np.int64),
        rot_free=frozen_array(rot_free, bool),
        rot_order=frozen_array(rot_order, np.int64),
        rot_dofs=frozen_array(np.reshape(rot_dofs, (-1, 3)), np.int64),
        rot_axes=frozen_array(np.reshape(rot_axes, (-1, 3, 3))),
        free_basis=frozen_array(np.reshape(basis, (-1, 3, 3))),
        free_sign=frozen_array(sign),
        trans_dof=frozen_array(trans_dof, np.int64),
        trans_joint=frozen_array(trans_joint, np.int64),
        trans_axis=frozen_array(np.reshape(trans_axis, (-1, 3))),
        joint_rot=tuple(joint_rot),
    )
    _LAYOUTS[skeleton] = layout
    return layout


class Channels(NamedTuple):
    """Channel values (or their time derivatives) over leading batch axes ``…``.

    rot : (…, R, 4) unit quaternions of the rotation channels (derivatives: per second)
    trans : (…, T) metres (derivatives: m/s)
    """

    rot: np.ndarray
    trans: np.ndarray

    def take(self, idx) -> Channels:
        """Channels at ``idx`` along the first axis."""
        return Channels(self.rot[idx], self.trans[idx])


class Tangents(NamedTuple):
    """Per-key glTF tangents of every channel, per second: ``into`` (in-tangents), ``out`` (out-tangents).

    Each is :class:`Channels` shaped ``(K, …)``, expressed for the key's own quaternion as
    :func:`channels_from_q` gives it (an interpolator that negates a key negates its tangent too).
    """

    into: Channels
    out: Channels


def channels_from_q(layout: ChannelLayout, q: np.ndarray) -> Channels:
    """Channel values of poses ``q (…, D)``."""
    q = np.asarray(q, dtype=float)
    ax = layout.rot_axes
    free = layout.rot_free
    cols = np.where(layout.rot_dofs >= 0, layout.rot_dofs, 0)
    ang = np.where(layout.rot_dofs >= 0, q[..., cols], 0.0)  # (…, R, 3); hinges carry zeros after col 0
    quat = quaternion_from_axis_angle(ax[:, 0], ang[..., 0])
    for k in (1, 2):
        step = quaternion_from_axis_angle(np.where(free[:, None], ax[:, k], 0.0), np.where(free, ang[..., k], 0.0))
        quat = quaternion_multiply(quat, step)
    return Channels(quat, q[..., layout.trans_dof])


def channel_rates(layout: ChannelLayout, q: np.ndarray, qdot: np.ndarray) -> Channels:
    """Time derivatives of the channels at poses ``q (…, D)`` moving at ``qdot (…, D)`` (rad/s, m/s).

    A rotation ``R = R₁R₂R₃`` turns at body rate ``ω = R₃ᵀR₂ᵀa₁θ̇₁ + R₃ᵀa₂θ̇₂ + a₃θ̇₃`` (a hinge:
    ``ω = θ̇a``) and its quaternion moves at ``½ q ⊗ (ω, 0)``.
    """

    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    ax = layout.rot_axes
    valid = layout.rot_dofs >= 0
    cols = np.where(valid, layout.rot_dofs, 0)
    ang = np.where(valid, q[..., cols], 0.0)
    rate = np.where(valid, qdot[..., cols], 0.0)
    R2t = np.swapaxes(matrix_from_axis_angle(ax[:, 1], ang[..., 1]), -1, -2)
    R3t = np.swapaxes(matrix_from_axis_angle(ax[:, 2], ang[..., 2]), -1, -2)
    a0 = np.broadcast_to(ax[:, 0], ang.shape)
    a1 = np.broadcast_to(ax[:, 1], ang.shape)
    a2 = np.broadcast_to(ax[:, 2], ang.shape)
    w = (np.einsum("...ab,...bc,...c->...a", R3t, R2t, a0) * rate[..., 0, None]
         + np.einsum("...ab,...b->...a", R3t, a1) * rate[..., 1, None]
         + a2 * rate[..., 2, None])
    quat = channels_from_q(layout, q).rot
    dquat = 0.5 * quaternion_multiply(quat, np.concatenate([w, np.zeros(w.shape[:-1] + (1,))], axis=-1))
    return Channels(dquat, qdot[..., layout.trans_dof])


def euler_from_quaternion(layout: ChannelLayout, quat: np.ndarray, ref: np.ndarray,
                          channels: np.ndarray | None = None) -> np.ndarray:
    """DOF angles ``(…, C, 3)`` of free-channel rotations ``quat (…, C, 4)``, nearest to ``ref (…, C, 3)``.

    ``channels`` (default: every free channel) says which channels ``quat`` holds. Both solutions of
    :func:`mocap.rotations.tait_bryan_angles` (at gimbal lock with ``θ₁`` from ``ref``) are unwrapped
    towards ``ref`` and the nearer kept. Exact: the angles reproduce the rotation to rounding.
    """
    ch = layout.free if channels is None else np.asarray(channels)
    ref = np.asarray(ref, dtype=float)
    axes = layout.free_sign[ch][:, None, None] * np.swapaxes(layout.free_basis[ch], -1, -2)
    branches = tait_bryan_angles(axes, matrix_from_quaternion(quat), first_at_lock=ref[..., 0])
    # each angle on the 2π branch nearest the reference, then the nearer of the two solutions
    th = branches + 2.0 * np.pi * np.round((ref[..., None, :] - branches) / (2.0 * np.pi))
    cost = np.sum((th - ref[..., None, :]) ** 2, axis=-1)
    return np.where((cost[..., 1] < cost[..., 0])[..., None], th[..., 1, :], th[..., 0, :])


def q_from_channels(layout: ChannelLayout, ch: Channels, ref_q: np.ndarray) -> np.ndarray:
    """Poses ``(…, D)`` from channel values; angles on the branch nearest to ``ref_q (…, D)``."""
    ref_q = np.asarray(ref_q, dtype=float)
    q = ref_q.copy()
    free, hinge = layout.free, layout.hinge
    if free.size:
        cols = layout.rot_dofs[free]
        q[..., cols] = euler_from_quaternion(layout, ch.rot[..., free, :], ref_q[..., cols], free)
    if hinge.size:
        cols = layout.rot_dofs[hinge, 0]
        v = ch.rot[..., hinge, :]
        th = 2.0 * np.arctan2(np.sum(v[..., :3] * layout.rot_axes[hinge, 0], axis=-1), v[..., 3])
        r = ref_q[..., cols]
        q[..., cols] = th + 2.0 * np.pi * np.round((r - th) / (2.0 * np.pi))
    if layout.n_trans:
        q[..., layout.trans_dof] = ch.trans
    return q


def dof_rates(skeleton: Skeleton, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """DOF velocities ``(F, D)`` (rad/s, m/s) by central differences over times ``t (F,)``.

    Angle differences are wrapped into [−π, π) (an Euler curve that wraps at ±180° has a finite rate);
    the first and last samples use one-sided differences; a single sample has zero rate.
    """
    q = np.asarray(q, dtype=float)
    t = np.asarray(t, dtype=float)
    if q.shape[0] < 2:
        return np.zeros_like(q)
    rot = skeleton.dof_is_rotation
    dq = np.diff(q, axis=0)
    dq[:, rot] = wrap_angle(dq[:, rot])
    dt = np.diff(t)[:, None]
    out = np.empty_like(q)
    out[0] = dq[0] / dt[0]
    out[-1] = dq[-1] / dt[-1]
    if q.shape[0] > 2:
        out[1:-1] = (dq[:-1] + dq[1:]) / (dt[:-1] + dt[1:])
    return out


def rate_tangents(layout: ChannelLayout, q: np.ndarray, qdot: np.ndarray) -> Tangents:
    """Unbroken tangents (in = out) from DOF rates: the channels' time derivatives at ``q (K, D)``."""
    r = channel_rates(layout, q, qdot)
    return Tangents(r, r)

