"""Interpolation of poses between keys: slerp of joint rotations and lerp of translations, or cubic Hermite.

A pose ``q`` holds Euler-like DOF angles, but angles are a poor thing to interpolate: the curve between
two keys depends on the axis order and goes the long way round near gimbal lock. So the DOFs are
grouped into **channels** that are interpolated as rotations and then converted back to DOF values:

* a **free** joint has exactly three rotation DOFs about mutually orthogonal axes (every BVH joint, the
  pelvis and hips of the human rig). Its rotation ``R(a₁,θ₁)·R(a₂,θ₂)·R(a₃,θ₃)`` is one unit-quaternion
  channel. Every rotation is reachable, so the interpolated quaternion converts back to three angles
  exactly (:func:`euler_from_quaternion`).
* every rotation DOF of any other joint (a knee's one, a wrist's two) is a **hinge** channel of its own:
  the quaternion ``(sin(θ/2)·a, cos(θ/2))`` of a rotation about its fixed axis ``a``. Slerp and Hermite
  combinations of such quaternions stay in their plane, so a hinge too converts back exactly
  (``θ = 2·atan2(v·a, w)``). Slerping a two-DOF joint's *whole* rotation would leave the joint's DOF
  manifold and could not be converted back.
* every translation DOF is a scalar channel (metres along its axis in the parent frame).

A joint's rotation is its rest rotation times the product of its rotation channels in DOF order.

Between a key at ``t₀`` and the next at ``t₁`` (``u = (t − t₀)/(t₁ − t₀)``, ``Δt = t₁ − t₀``):

``"slerp"``
    quaternions by spherical linear interpolation on the short arc (glTF ``LINEAR``: with ``d = q₀·q₁``,
    ``a = arccos|d|``, ``s = sign d``: ``sin(a(1−u))/sin a·q₀ + s·sin(au)/sin a·q₁``); for a hinge this is
    ``θ₀ + u·wrap(θ₁ − θ₀)``; translations linearly.
``"cubic"``
    glTF ``CUBICSPLINE``: per component (quaternion components too, the second key and its in-tangent
    negated when ``d < 0``) the cubic Hermite ``h₀₀(u)v₀ + Δt·h₁₀(u)b₀ + h₀₁(u)v₁ + Δt·h₁₁(u)a₁`` with the
    first key's *out*-tangent ``b₀`` and the second key's *in*-tangent ``a₁`` (per second); quaternions
    are normalised afterwards. Tangents may be "broken" (``a ≠ b`` at a key). :func:`rate_tangents` makes
    them from DOF rates (the time derivative of each channel, ``½ q ⊗ (ω, 0)`` for a rotation turning
    at body rate ``ω``); :func:`fit_span_tangents` fits them, span by span, to a dense motion by least
    squares — what :class:`Keyframes` uses.

Both modes are exactly what a glTF viewer computes for a node whose rotation is the joint's rest
rotation times the channel's quaternion (left multiplication by a constant unit quaternion is an
isometry of R⁴, so it commutes with slerp, Hermite and normalisation). :mod:`mocap.io.gltf` relies on
that to write keys that play back as :func:`interpolate_q` reconstructs them.

Converting back, each angle is taken on the 2π branch nearest to the short-way linear interpolation of
the key values, and a free joint's Euler solution (there are two) is the one nearest to it too, so the
reconstructed curves are continuous and equal the keys at the keys. Joint limits are not enforced: the
interpolated rotation between two poses inside the limits may decompose slightly outside them.

Quaternions are scalar-last ``(x, y, z, w)`` as everywhere in the project.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.skeleton import Skeleton

__all__ = [
    "INTERPOLATIONS",
    "ChannelLayout",
    "Channels",
    "Keyframes",
    "Tangents",
    "channel_layout",
    "channel_rates",
    "channels_from_q",
    "check_interpolation",
    "dof_rates",
    "euler_from_quaternion",
    "fit_span_tangents",
    "hermite",
    "hermite_quaternion",
    "interpolate_channels",
    "interpolate_q",
    "matrix_from_quaternion",
    "q_from_channels",
    "quaternion_from_axis_angle",
    "quaternion_multiply",
    "rate_tangents",
    "resample_q",
    "slerp",
    "wrap_angle",
]

#: Interpolation modes: ``"slerp"`` (glTF LINEAR) and ``"cubic"`` (glTF CUBICSPLINE).
INTERPOLATIONS = ("slerp", "cubic")

#: Interior frames (at most) a span's tangents are fitted to, evenly spread (see :func:`fit_span_tangents`).
FIT_SAMPLES = 10

_ORTHO_TOL = 1e-9
_LOCK_TOL = 1e-9


def check_interpolation(name: str) -> str:
    """``name`` if it is one of :data:`INTERPOLATIONS`, else a :class:`SpecificationError` listing them."""
    if name not in INTERPOLATIONS:
        raise SpecificationError(f"unknown interpolation {name!r}; use one of {', '.join(INTERPOLATIONS)}")
    return name


# --- small quaternion and angle helpers ----------------------------------------------------------
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into ``[−π, π)``."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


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
    """Rotation matrices ``(…, 3, 3)`` of quaternions ``(…, 4)`` (normalised first)."""
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    x, y, z, w = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return np.stack([
        np.stack([1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)], -1),
        np.stack([2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)], -1),
        np.stack([2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)], -1),
    ], -2)


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """glTF's spherical linear interpolation on the short arc (module docstring); ``(…, 4)``, ``u (…)``."""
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


def hermite_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``h₀₀, h₁₀, h₀₁, h₁₁`` of the cubic Hermite at ``u``."""
    u = np.asarray(u, dtype=float)
    u2 = u * u
    u3 = u2 * u
    return 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2


def hermite(v0: np.ndarray, b0: np.ndarray, v1: np.ndarray, a1: np.ndarray, u: np.ndarray,
            dt: np.ndarray) -> np.ndarray:
    """glTF cubic spline: values ``v``, out-tangent ``b₀`` and in-tangent ``a₁`` (per second), ``dt`` s."""
    h00, h10, h01, h11 = hermite_basis(u)
    dt = np.asarray(dt, dtype=float)
    return h00 * v0 + dt * h10 * b0 + h01 * v1 + dt * h11 * a1


def hermite_quaternion(q0: np.ndarray, b0: np.ndarray, q1: np.ndarray, a1: np.ndarray, u: np.ndarray,
                       dt: np.ndarray) -> np.ndarray:
    """glTF CUBICSPLINE on quaternions ``(…, 4)``, normalised; ``q1`` and ``a1`` negated where ``q0·q1 < 0``."""
    s = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    u = np.asarray(u, float)[..., None]
    dt = np.asarray(dt, float)[..., None]
    out = hermite(q0, b0, s * q1, s * a1, u, dt)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


# --- the channel layout of a skeleton -------------------------------------------------------------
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


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def channel_layout(skeleton: Skeleton) -> ChannelLayout:
    """The (cached) :class:`ChannelLayout` of ``skeleton``."""
    cached = _LAYOUTS.get(skeleton)
    if cached is not None:
        return cached
    rot_joint, rot_free, rot_order, rot_dofs, rot_axes, basis, sign = [], [], [], [], [], [], []
    trans_dof, trans_joint, trans_axis = [], [], []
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
        rot_joint=_readonly(np.array(rot_joint, dtype=np.int64)),
        rot_free=_readonly(np.array(rot_free, dtype=bool)),
        rot_order=_readonly(np.array(rot_order, dtype=np.int64)),
        rot_dofs=_readonly(np.array(rot_dofs, dtype=np.int64).reshape(-1, 3)),
        rot_axes=_readonly(np.array(rot_axes, dtype=float).reshape(-1, 3, 3)),
        free_basis=_readonly(np.array(basis, dtype=float).reshape(-1, 3, 3)),
        free_sign=_readonly(np.array(sign, dtype=float)),
        trans_dof=_readonly(np.array(trans_dof, dtype=np.int64)),
        trans_joint=_readonly(np.array(trans_joint, dtype=np.int64)),
        trans_axis=_readonly(np.array(trans_axis, dtype=float).reshape(-1, 3)),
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
    from mocap.rotations import matrix_from_axis_angle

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

    ``channels`` (default: every free channel) says which channels ``quat`` holds. With
    ``M = Bᵀ R B = R_x(sθ₁)R_y(sθ₂)R_z(sθ₃)``: ``sθ₂ = atan2(M₀₂, ±√(M₁₂² + M₂₂²))``,
    ``sθ₁ = atan2(−M₁₂, M₂₂)`` (+π on the second branch) and ``θ₃`` from ``(R_x R_y)ᵀ M``; at gimbal
    lock ``θ₁`` is taken from ``ref``. Exact: the angles reproduce the rotation to rounding.
    """
    ch = layout.free if channels is None else np.asarray(channels)
    R = matrix_from_quaternion(quat)
    B = layout.free_basis[ch]
    s = layout.free_sign[ch]
    M = np.swapaxes(B, -1, -2) @ R @ B
    ref = np.asarray(ref, dtype=float)
    cb = np.hypot(M[..., 1, 2], M[..., 2, 2])
    locked = cb < _LOCK_TOL
    best = best_cost = None
    for branch in (0, 1):
        b = np.arctan2(M[..., 0, 2], cb if branch == 0 else -cb)
        a = np.arctan2(-M[..., 1, 2], M[..., 2, 2]) + (np.pi if branch else 0.0)
        a = np.where(locked, s * ref[..., 0], a)
        ca, sa, cbb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        # N = (R_x(a) R_y(b))ᵀ M = R_z(c): c = atan2(N₁₀, N₀₀)
        n00 = cbb * M[..., 0, 0] + sa * sb * M[..., 1, 0] - ca * sb * M[..., 2, 0]
        n10 = ca * M[..., 1, 0] + sa * M[..., 2, 0]
        c = np.arctan2(n10, n00)
        th = s[..., None] * np.stack([a, b, c], -1)
        th = th + 2.0 * np.pi * np.round((ref - th) / (2.0 * np.pi))
        cost = np.sum((th - ref) ** 2, axis=-1)
        if best is None:
            best, best_cost = th, cost
        else:
            best = np.where((cost < best_cost)[..., None], th, best)
    return best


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


def _align(ref: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """``±1`` per quaternion so that ``sign · quat`` lies in the hemisphere of ``ref``."""
    return np.where(np.sum(ref * quat, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)


def fit_span_tangents(dense: Channels, rates: Channels, i: np.ndarray, j: np.ndarray, rate: float, *,
                      samples: int = FIT_SAMPLES) -> tuple[Channels, Channels]:
    """Hermite tangents of spans ``i → j`` fitted to the dense channels between them.

    ``dense`` are the channels at every frame ``(F, …)``, ``rates`` their time derivatives (the
    fallback and the regulariser), ``i, j (B,)`` frame indices with ``i < j``, frames ``rate`` Hz apart.
    For each channel component the out-tangent at ``i`` and in-tangent at ``j`` minimise the squared
    deviation of the Hermite curve from the dense values at up to ``samples`` evenly spread interior
    frames, plus ``λ·|tangent − rate|²`` with ``λ`` 10⁻⁹ of the basis energy (10⁻³ for a span with one
    interior frame, which alone cannot fix two tangents). A span without interior frames keeps the
    rates. A dense curve that is a cubic of time is reproduced exactly. Returns ``(out at i, in at j)``,
    each ``Channels (B, …)`` in the keys' own quaternion signs.
    """
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    span = j - i
    n_int = span - 1
    S = int(samples)
    m = np.arange(1, S + 1)[None, :]
    # interior sample frames: all of them when there are at most S, else S spread evenly
    frac = m / (np.minimum(n_int, S)[:, None] + 1.0)
    ks = i[:, None] + np.clip(np.rint(frac * span[:, None]).astype(np.int64), 1, np.maximum(span - 1, 1)[:, None])
    used = (m <= n_int[:, None])  # (B, S) which samples exist
    u = (ks - i[:, None]) / span[:, None]
    h00, h10, h01, h11 = hermite_basis(u)
    h10 = np.where(used, h10, 0.0)
    h11 = np.where(used, h11, 0.0)
    dt = span / float(rate)
    a11 = np.sum(h10 * h10, 1)
    a12 = np.sum(h10 * h11, 1)
    a22 = np.sum(h11 * h11, 1)
    # a whisper of regularisation, more where one interior sample cannot fix two tangents
    lam = np.where(n_int == 1, 1e-3, 1e-9) * (a11 + a22) + 1e-15
    det = (a11 + lam) * (a22 + lam) - a12 * a12

    # Σ_s h10·r and Σ_s h11·r with r = x_s − h00·x0 − h01·x1, without forming r
    c10 = (np.sum(h10 * h00, 1), np.sum(h10 * h01, 1))
    c11 = (np.sum(h11 * h00, 1), np.sum(h11 * h01, 1))
    has = n_int > 0

    def solve(x0, x1, xs, d0, d1):
        # unknowns A = dt·b₀, B = dt·a₁ per component; x0, x1 (B, C…), xs (B, S, C…)
        ext = (slice(None),) + (None,) * (x0.ndim - 1)
        flat = xs.reshape(xs.shape[0], xs.shape[1], -1)
        s10 = np.einsum("bs,bsc->bc", h10, flat).reshape(x0.shape) - c10[0][ext] * x0 - c10[1][ext] * x1
        s11 = np.einsum("bs,bsc->bc", h11, flat).reshape(x0.shape) - c11[0][ext] * x0 - c11[1][ext] * x1
        b1 = s10 + (lam * dt)[ext] * d0
        b2 = s11 + (lam * dt)[ext] * d1
        A = ((a22 + lam)[ext] * b1 - a12[ext] * b2) / det[ext]
        Bv = ((a11 + lam)[ext] * b2 - a12[ext] * b1) / det[ext]
        return np.where(has[ext], A / dt[ext], d0), np.where(has[ext], Bv / dt[ext], d1)

    q0, q1 = dense.rot[i], dense.rot[j]
    s1 = _align(q0, q1)
    qs = dense.rot[ks]
    qs = qs * np.where(np.einsum("bsrc,brc->bsr", qs, q0) < 0.0, -1.0, 1.0)[..., None]
    out_r, in_r = solve(q0, s1 * q1, qs, rates.rot[i], s1 * rates.rot[j])
    out_t, in_t = solve(dense.trans[i], dense.trans[j], dense.trans[ks], rates.trans[i], rates.trans[j])
    return Channels(out_r, out_t), Channels(s1 * in_r, in_t)


def interpolate_channels(a: Channels, b: Channels, u: np.ndarray, dt: np.ndarray, *, method: str,
                         out_a: Channels | None = None, in_b: Channels | None = None) -> Channels:
    """Channels between keys ``a`` and ``b`` (batched ``(B, …)``) at fractions ``u (B,)``.

    ``dt (B,)`` seconds between the keys; for cubic, ``out_a`` and ``in_b`` are the out-tangent of the
    first key and the in-tangent of the second (per second, in the keys' own signs).
    """
    u = np.asarray(u, float)
    dt = np.asarray(dt, float)
    if method == "slerp":
        return Channels(slerp(a.rot, b.rot, np.broadcast_to(u[:, None], a.rot.shape[:-1])),
                        a.trans + u[:, None] * (b.trans - a.trans))
    if method == "cubic":
        if out_a is None or in_b is None:
            raise ValueError("cubic interpolation needs the tangents at the keys")
        shape = a.rot.shape[:-1]
        return Channels(
            hermite_quaternion(a.rot, out_a.rot, b.rot, in_b.rot, np.broadcast_to(u[:, None], shape),
                               np.broadcast_to(dt[:, None], shape)),
            hermite(a.trans, out_a.trans, b.trans, in_b.trans, u[:, None], dt[:, None]),
        )
    check_interpolation(method)
    raise AssertionError("unreachable")


def _reference_q(skeleton: Skeleton, q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Short-way linear interpolation of DOF values (the branch decoded angles stay near)."""
    d = q1 - q0
    d[..., skeleton.dof_is_rotation] = wrap_angle(d[..., skeleton.dof_is_rotation])
    return q0 + u[..., None] * d


def interpolate_q(skeleton: Skeleton, t_keys: np.ndarray, q_keys: np.ndarray, t_new: np.ndarray, *,
                  method: str = "slerp", tangents: Tangents | None = None,
                  qdot_keys: np.ndarray | None = None) -> np.ndarray:
    """Poses at ``t_new (N,)`` seconds interpolated from keys ``q_keys (K, D)`` at ``t_keys (K,)``.

    ``method`` is ``"slerp"`` or ``"cubic"`` (module docstring). For cubic, give ``tangents`` (per key,
    :class:`Tangents`), or ``qdot_keys (K, D)`` DOF rates to make them with :func:`rate_tangents`, or
    neither: the rates are then estimated from the keys by :func:`dof_rates` (a Catmull–Rom-like
    spline). Times outside the keys hold the first or last key. Returns ``(N, D)``.
    """
    check_interpolation(method)
    t_keys = np.asarray(t_keys, dtype=float).reshape(-1)
    q_keys = np.asarray(q_keys, dtype=float)
    t_new = np.asarray(t_new, dtype=float).reshape(-1)
    if q_keys.ndim != 2 or q_keys.shape != (t_keys.size, skeleton.n_dofs):
        raise ValueError(f"q_keys must have shape ({t_keys.size}, {skeleton.n_dofs}), got {q_keys.shape}")
    if t_keys.size == 0:
        raise ValueError("at least one key is needed")
    if np.any(np.diff(t_keys) <= 0):
        raise ValueError("key times must be strictly increasing")
    if t_keys.size == 1:
        return np.repeat(q_keys, t_new.size, axis=0)
    layout = channel_layout(skeleton)
    ch = channels_from_q(layout, q_keys)
    if method == "cubic" and tangents is None:
        if qdot_keys is None:
            qdot_keys = dof_rates(skeleton, q_keys, t_keys)
        tangents = rate_tangents(layout, q_keys, np.asarray(qdot_keys, dtype=float))
    tc = np.clip(t_new, t_keys[0], t_keys[-1])
    i = np.clip(np.searchsorted(t_keys, tc, side="right") - 1, 0, t_keys.size - 2)
    j = i + 1
    dt = t_keys[j] - t_keys[i]
    u = np.clip((tc - t_keys[i]) / dt, 0.0, 1.0)
    out = interpolate_channels(ch.take(i), ch.take(j), u, dt, method=method,
                               out_a=None if tangents is None else tangents.out.take(i),
                               in_b=None if tangents is None else tangents.into.take(j))
    q = q_from_channels(layout, out, _reference_q(skeleton, q_keys[i], q_keys[j], u))
    # exactly the key where a sample falls on one (no rounding from the round trip)
    on_i, on_j = u == 0.0, u == 1.0
    q[on_i] = q_keys[i[on_i]]
    q[on_j] = q_keys[j[on_j]]
    return q


def resample_q(skeleton: Skeleton, q: np.ndarray, t_old: np.ndarray, t_new: np.ndarray, *,
               method: str = "slerp") -> np.ndarray:
    """Resample poses ``q (F, D)`` sampled at ``t_old (F,)`` seconds to ``t_new (N,)``: ``(N, D)``.

    Free joints (three orthogonal rotation DOFs) are slerped as rotations and converted back to their
    angles; every other rotation DOF is slerped about its own axis (the short way, ``θ₀ + u·wrap(Δθ)``);
    translations are interpolated linearly. ``method="cubic"`` uses glTF-style cubic Hermite curves with
    tangents from central differences. Times outside ``t_old`` hold the end samples.
    """
    q = np.asarray(q, dtype=float)
    t_old = np.asarray(t_old, dtype=float).reshape(-1)
    qdot = dof_rates(skeleton, q, t_old) if method == "cubic" and q.shape[0] > 1 else None
    return interpolate_q(skeleton, t_old, q, t_new, method=method, qdot_keys=qdot)


# --- keyframes ---------------------------------------------------------------------------------
def _frozen_int(a: np.ndarray) -> np.ndarray:
    return _readonly(np.array(a, dtype=np.int64).reshape(-1))


def _frozen(a: np.ndarray) -> np.ndarray:
    return _readonly(np.array(a, dtype=float, copy=True))


def _frozen_tangents(t: Tangents) -> Tangents:
    return Tangents(Channels(_frozen(t.into.rot), _frozen(t.into.trans)),
                    Channels(_frozen(t.out.rot), _frozen(t.out.trans)))


@dataclass(frozen=True, eq=False)
class Keyframes:
    """Keys of a motion: poses at chosen frames, and how to interpolate between them.

    Attributes
    ----------
    skeleton : Skeleton
    rate : float, frames per second of the original motion (frame ``f`` is at ``f / rate`` s)
    n_frames : int, length of the original motion
    frames : (K,) int, strictly increasing key frames from 0 to ``n_frames − 1``
    q : (K, D) poses at the key frames (radians, metres)
    interpolation : ``"slerp"`` or ``"cubic"``
    tangents : :class:`Tangents` ``(K, …)`` for cubic (None for slerp). With per-joint keys, a channel's
        tangents are read only at its joint's own key frames.
    joint_frames : None (pose keys: every joint is keyed at every frame of ``frames``) or, per joint,
        the subset of ``frames`` where it is keyed (each from 0 to ``n_frames − 1``)
    meta : dict
    """

    skeleton: Skeleton
    rate: float
    n_frames: int
    frames: np.ndarray
    q: np.ndarray
    interpolation: str = "slerp"
    tangents: Tangents | None = None
    joint_frames: tuple[np.ndarray, ...] | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_interpolation(self.interpolation)
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise SpecificationError(f"rate must be positive, got {self.rate}")
        frames = _frozen_int(self.frames)
        n = int(self.n_frames)
        if frames.size == 0 or frames[0] != 0 or frames[-1] != n - 1 or np.any(np.diff(frames) <= 0):
            raise SpecificationError(f"key frames must increase strictly from 0 to {n - 1}")
        q = _frozen(self.q)
        D = self.skeleton.n_dofs
        if q.shape != (frames.size, D):
            raise SpecificationError(f"q must have shape ({frames.size}, {D}), got {q.shape}")
        tangents = self.tangents
        if self.interpolation == "cubic":
            if tangents is None:
                raise SpecificationError("cubic keyframes need tangents")
            lay = channel_layout(self.skeleton)
            want = ((frames.size, lay.n_rot, 4), (frames.size, lay.n_trans))
            for part in (tangents.into, tangents.out):
                if (np.shape(part.rot), np.shape(part.trans)) != want:
                    raise SpecificationError(f"tangents must have shapes {want}, got "
                                             f"{(np.shape(part.rot), np.shape(part.trans))}")
            tangents = _frozen_tangents(tangents)
        else:
            tangents = None
        jf = None
        if self.joint_frames is not None:
            if len(self.joint_frames) != self.skeleton.n_joints:
                raise SpecificationError(f"joint_frames needs {self.skeleton.n_joints} entries, "
                                         f"got {len(self.joint_frames)}")
            jf_list = []
            for j, f in enumerate(self.joint_frames):
                f = _frozen_int(f)
                if (f.size == 0 or f[0] != 0 or f[-1] != n - 1 or np.any(np.diff(f) <= 0)
                        or not np.all(np.isin(f, frames))):
                    raise SpecificationError(f"joint {self.skeleton.joint_names[j]!r}: its key frames must "
                                             "increase from 0 to the last frame, within the key frames")
                jf_list.append(f)
            jf = tuple(jf_list)
        object.__setattr__(self, "rate", float(self.rate))
        object.__setattr__(self, "n_frames", n)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "tangents", tangents)
        object.__setattr__(self, "joint_frames", jf)

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_motion(cls, motion, frames: np.ndarray, *, interpolation: str = "slerp",
                    joint_frames: tuple[np.ndarray, ...] | None = None, meta: dict | None = None) -> Keyframes:
        """Keys of ``motion`` (a :class:`mocap.motion.Motion`) at ``frames``.

        Cubic tangents are fitted span by span to the motion (:func:`fit_span_tangents`), per joint
        for per-joint keys; the first in-tangent and the last out-tangent are the motion's rates.
        """
        check_interpolation(interpolation)
        frames = np.asarray(frames, dtype=np.int64)
        tangents = None
        if interpolation == "cubic":
            lay = channel_layout(motion.skeleton)
            dense = channels_from_q(lay, motion.q)
            rates = channel_rates(lay, motion.q, dof_rates(motion.skeleton, motion.q, motion.times))
            t_in = [rates.rot[frames].copy(), rates.trans[frames].copy()]
            t_out = [rates.rot[frames].copy(), rates.trans[frames].copy()]
            groups = [(np.arange(lay.n_rot), np.arange(lay.n_trans), frames)]
            if joint_frames is not None:
                groups = [(np.array(lay.joint_rot[j], dtype=np.int64), np.flatnonzero(lay.trans_joint == j),
                           np.asarray(joint_frames[j], dtype=np.int64)) for j in range(motion.skeleton.n_joints)]
            for rot_c, trans_c, jf in groups:
                if jf.size < 2 or (rot_c.size == 0 and trans_c.size == 0):
                    continue
                out_a, in_b = fit_span_tangents(dense, rates, jf[:-1], jf[1:], motion.rate)
                ra = np.searchsorted(frames, jf[:-1])
                rb = np.searchsorted(frames, jf[1:])
                t_out[0][ra[:, None], rot_c[None, :]] = out_a.rot[:, rot_c]
                t_out[1][ra[:, None], trans_c[None, :]] = out_a.trans[:, trans_c]
                t_in[0][rb[:, None], rot_c[None, :]] = in_b.rot[:, rot_c]
                t_in[1][rb[:, None], trans_c[None, :]] = in_b.trans[:, trans_c]
            tangents = Tangents(Channels(*t_in), Channels(*t_out))
        return cls(motion.skeleton, motion.rate, motion.n_frames, frames, motion.q[frames], interpolation,
                   tangents, joint_frames, dict(motion.meta if meta is None else meta))

    # --- queries ------------------------------------------------------------------------------
    @property
    def n_keys(self) -> int:
        """Number of key frames (pose keys; with per-joint keys, frames where any joint has one)."""
        return int(self.frames.size)

    @property
    def times(self) -> np.ndarray:
        return self.frames / self.rate

    def joint_key_frames(self, joint: int) -> np.ndarray:
        """The frames at which ``joint`` is keyed."""
        return self.frames if self.joint_frames is None else self.joint_frames[joint]

    def n_joint_keys(self) -> int:
        """Keys summed over the joints that have DOFs (what a per-channel curve editor shows)."""
        return int(sum(self.joint_key_frames(j).size for j in range(self.skeleton.n_joints)
                       if self.skeleton.joint_dofs[j]))

    def _rows_tangents(self, rows: np.ndarray) -> Tangents | None:
        if self.tangents is None:
            return None
        return Tangents(self.tangents.into.take(rows), self.tangents.out.take(rows))

    def reconstruct(self, frames: np.ndarray | None = None) -> np.ndarray:
        """The interpolated motion ``q (N, D)`` at ``frames`` (default: every original frame)."""
        f = np.arange(self.n_frames) if frames is None else np.asarray(frames)
        t = f / self.rate
        if self.joint_frames is None:
            return interpolate_q(self.skeleton, self.times, self.q, t, method=self.interpolation,
                                 tangents=self.tangents)
        out = np.zeros((t.size, self.skeleton.n_dofs))
        groups: dict[bytes, list[int]] = {}
        for j in range(self.skeleton.n_joints):
            groups.setdefault(self.joint_frames[j].tobytes(), []).append(j)
        for js in groups.values():
            rows = np.searchsorted(self.frames, self.joint_frames[js[0]])
            full = interpolate_q(self.skeleton, self.frames[rows] / self.rate, self.q[rows], t,
                                 method=self.interpolation, tangents=self._rows_tangents(rows))
            cols = np.isin(self.skeleton.dof_joint, js)
            out[:, cols] = full[:, cols]
        return out

    def to_motion(self):
        """The reconstruction as a :class:`mocap.motion.Motion` at the original rate."""
        from mocap.motion import Motion

        return Motion(self.skeleton, self.reconstruct(), self.rate, dict(self.meta))

    # --- JSON structure ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-ready description: skeleton included, metres, Z up, radians, seconds."""
        from mocap.rigs import rig_to_dict

        out = {
            "format": "mocap-keyframes",
            "version": 1,
            "units": "m",
            "up": "Z",
            "angles": "radians",
            "quaternions": "x y z w",
            "rate": self.rate,
            "n_frames": self.n_frames,
            "interpolation": self.interpolation,
            "dof_names": list(self.skeleton.dof_names),
            "frames": [int(f) for f in self.frames],
            "q": self.q.tolist(),
        }
        if self.tangents is not None:
            out["tangents"] = {
                "note": "glTF CUBICSPLINE tangents per key and channel, per second: rotation channels as "
                        "quaternion derivatives (free joints first-class, other rotation DOFs one channel "
                        "each, in DOF order), translation DOFs in m/s",
                "in_rot": self.tangents.into.rot.tolist(), "in_trans": self.tangents.into.trans.tolist(),
                "out_rot": self.tangents.out.rot.tolist(), "out_trans": self.tangents.out.trans.tolist(),
            }
        if self.joint_frames is not None:
            out["joint_frames"] = {self.skeleton.joint_names[j]: [int(x) for x in f]
                                   for j, f in enumerate(self.joint_frames)}
        out["skeleton"] = rig_to_dict(self.skeleton)
        meta = {k: v for k, v in self.meta.items() if isinstance(v, (str, int, float, bool))}
        if meta:
            out["meta"] = meta
        return out

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> Keyframes:
        """Inverse of :meth:`to_dict`; a malformed structure raises :class:`mocap.errors.FormatError`."""
        from mocap.errors import FormatError
        from mocap.rigs import rig_from_dict

        if not isinstance(data, dict) or data.get("format") != "mocap-keyframes":
            raise FormatError(source, None, "not a keyframe file (no \"format\": \"mocap-keyframes\")")
        try:
            skeleton = rig_from_dict(data["skeleton"], source=source).skeleton
            if list(data["dof_names"]) != list(skeleton.dof_names):
                raise FormatError(source, "dof_names", "do not match the skeleton's DOFs")
            jf = None
            if "joint_frames" in data:
                jf = tuple(np.asarray(data["joint_frames"][n], dtype=np.int64) for n in skeleton.joint_names)
            tangents = None
            if "tangents" in data:
                tg = data["tangents"]
                lay = channel_layout(skeleton)
                K = len(data["frames"])

                def arr(key, shape):
                    return np.asarray(tg[key], dtype=float).reshape(shape)

                tangents = Tangents(
                    Channels(arr("in_rot", (K, lay.n_rot, 4)), arr("in_trans", (K, lay.n_trans))),
                    Channels(arr("out_rot", (K, lay.n_rot, 4)), arr("out_trans", (K, lay.n_trans))))
            return cls(skeleton, float(data["rate"]), int(data["n_frames"]), np.asarray(data["frames"]),
                       np.asarray(data["q"], dtype=float), str(data["interpolation"]), tangents, jf,
                       dict(data.get("meta", {})))
        except SpecificationError as exc:
            raise FormatError(source, None, str(exc)) from None
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(source, None, f"malformed keyframe file ({type(exc).__name__}: {exc})") from None
