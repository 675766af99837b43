"""Interpolation of poses between keys: slerp of joint rotations and lerp of translations, or cubic Hermite.

A pose ``q`` holds Euler-like DOF angles, but angles are a poor thing to interpolate: the curve between
two keys depends on the axis order and goes the long way round near gimbal lock. So the DOFs are
grouped into **channels** (:mod:`mocap.channels`) that are interpolated as rotations and then converted
back to DOF values:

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

Converting back (:func:`mocap.channels.q_from_channels`), each angle is taken on the 2π branch nearest
to the short-way linear interpolation of the key values, so the reconstructed curves are continuous and
equal the keys at the keys. Joint limits are not enforced: the interpolated rotation between two poses
inside the limits may decompose slightly outside them.

Quaternions are scalar-last ``(x, y, z, w)`` as everywhere in the project.
"""

from __future__ import annotations

import numpy as np

from mocap.channels import (
    Channels,
    Tangents,
    channel_layout,
    channels_from_q,
    dof_rates,
    q_from_channels,
    rate_tangents,
)
from mocap.errors import SpecificationError
from mocap.quaternions import slerp
from mocap.rotations import wrap_angle
from mocap.skeleton import Skeleton

__all__ = [
    "FIT_SAMPLES",
    "INTERPOLATIONS",
    "check_interpolation",
    "fit_span_tangents",
    "hermite",
    "hermite_basis",
    "hermite_quaternion",
    "interpolate_channels",
    "interpolate_q",
    "resample_q",
]

INTERPOLATIONS = ("slerp", "cubic")

#: Interior frames (at most) a span's tangents are fitted to, evenly spread (see :func:`fit_span_tangents`).
FIT_SAMPLES = 10



def check_interpolation(name: str) -> str:
    """``name`` if it is one of :data:`INTERPOLATIONS`, else a :class:`SpecificationError` listing them."""
    if name not in INTERPOLATIONS:
        raise SpecificationError(f"unknown interpolation {name!r}; use one of {', '.join(INTERPOLATIONS)}")
    return name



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

