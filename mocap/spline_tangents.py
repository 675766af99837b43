"""Cubic keys whose tangents are those of the C² spline through them: the curve Blender plays.

Blender's glTF importer (``io_scene_gltf2``, read in bpy 5.3.1; 5.0.1 plays the same in the tests)
keeps only the values of a ``CUBICSPLINE`` sampler (``values[1::3]``: the file's tangents are
dropped), makes Bézier keys with
``AUTO`` handles and lets Blender compute the handles. New F-curves smooth automatic handles with
"continuous acceleration" (``auto_smoothing = 'CONT_ACCEL'``, the factory default): handles one third
of the key interval long, so the time axis is linear and each span is a cubic of time, chosen so that
the second derivative is continuous at every key; the first and last keys get flat handles (the
"ease in and out" of a curve with constant extrapolation). That is, per component, the cubic spline
through the keys with zero slope at both ends (``scipy.interpolate.CubicSpline(bc_type="clamped")``).

The importer turns each value by constant rotations (axis conversion, bone rest) before keying it,
and left or right multiplication by a constant unit quaternion is a linear isometry of R⁴: the spline
of the turned values is the turned spline, so the spline can be computed on the file's own values.
Blender normalises a pose bone's quaternion before use, as three.js does after its Hermite step, so a
file whose ``CUBICSPLINE`` tangents are this spline's derivatives plays the same curve in both.

:func:`spline_tangents` gives those tangents for a :class:`~mocap.interpolation.Keyframes`; with them
``Keyframes.reconstruct`` is what both readers show.

``LINEAR`` samplers are not played alike: three.js slerps rotations, Blender keys ``LINEAR`` F-curves
and interpolates each quaternion component linearly, then normalises (nlerp: the same path, not at
constant speed; 0.006° apart for keys 0.3 rad apart, 0.23° for 1 rad). :func:`secant_tangents` gives
cubic keys that reconstruct Blender's nlerp exactly (a Hermite whose tangents are the span's secant is
the straight line), so an error bound can be checked against both readers.
"""

from __future__ import annotations

import numpy as np

from mocap.channels import Channels, Tangents, channel_layout, channels_from_q
from mocap.keyframes import Keyframes

__all__ = ["clamped_slopes", "hemisphere_signs", "hermite_at", "hermite_rows", "secant_tangents", "spline_derivatives",
           "spline_tangents"]


def hemisphere_signs(quats: np.ndarray) -> np.ndarray:
    """Signs ``(K, …, 1)`` putting consecutive quaternions ``(K, …, 4)`` in one hemisphere (as readers do)."""
    quats = np.asarray(quats, dtype=float)
    s = np.ones(quats.shape[:-1] + (1,))
    if quats.shape[0] < 2:
        return s
    d = np.sum(quats[1:] * quats[:-1], axis=-1, keepdims=True)
    if np.all(d != 0.0):  # then each sign is the previous one times sign(d): a running product
        s[1:] = np.cumprod(np.where(d < 0.0, -1.0, 1.0), axis=0)
        return s
    for k in range(1, quats.shape[0]):  # an exact zero resets the sign to +1
        flip = np.sum(quats[k - 1] * s[k - 1] * quats[k], axis=-1, keepdims=True) < 0.0
        s[k] = np.where(flip, -1.0, 1.0)
    return s


def spline_derivatives(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Slopes at the keys of the C² cubic spline with zero end slopes through ``values (K, …)`` at ``t (K,)`` s.

    Per second, same shape as ``values``; zeros for fewer than three keys (two keys: one cubic with
    flat ends, Blender's handles for a two-key curve). :func:`clamped_slopes` solves it (the slopes
    of ``scipy.interpolate.CubicSpline(bc_type="clamped")``, whose import would cost ~0.5 s).
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    if t.size < 3:
        return np.zeros_like(values)
    flat = values.reshape(t.size, -1)
    return clamped_slopes(t[None], flat[None])[0].reshape(values.shape)


def clamped_slopes(t: np.ndarray, y: np.ndarray, start: np.ndarray | None = None,
                   end: np.ndarray | None = None) -> np.ndarray:
    """Slopes ``(N, K, C)`` at the knots of the C² cubic splines with given end slopes, batched.

    ``t (N, K)`` increasing knot times (s), ``y (N, K, C)`` values; ``K ≥ 3``; ``start``, ``end``
    ``(N, C)`` the slopes at the first and last knots (default zero: the clamped spline). Continuity of
    the second derivative at each interior knot gives
    ``hᵢ mᵢ₋₁ + 2(hᵢ₋₁ + hᵢ) mᵢ + hᵢ₋₁ mᵢ₊₁ = 3(hᵢ δᵢ₋₁ + hᵢ₋₁ δᵢ)`` (``h`` the intervals to the left,
    ``δ`` the secants), a tridiagonal system solved for all N splines at once by elimination
    (diagonally dominant: no pivoting). With zero ends, the same slopes as
    ``scipy.interpolate.CubicSpline(bc_type="clamped")``.
    """
    h = np.diff(t, axis=1)  # (N, K-1)
    delta = np.diff(y, axis=1) / h[..., None]  # (N, K-1, C)
    sub = h[:, 1:]  # coefficient of m_{i-1}, i = 1 … K-2
    sup = h[:, :-1]  # of m_{i+1}
    diag = 2.0 * (h[:, :-1] + h[:, 1:])
    rhs = 3.0 * (h[:, 1:, None] * delta[:, :-1] + h[:, :-1, None] * delta[:, 1:])
    m = np.zeros_like(y)
    if start is not None:  # known end slopes move to the right-hand side of the first and last rows
        m[:, 0] = start
        rhs[:, 0] -= sub[:, 0, None] * start
    if end is not None:
        m[:, -1] = end
        rhs[:, -1] -= sup[:, -1, None] * end
    n = diag.shape[1]
    c = np.empty_like(diag)
    d = np.empty_like(rhs)
    c[:, 0] = sup[:, 0] / diag[:, 0]
    d[:, 0] = rhs[:, 0] / diag[:, 0, None]
    for k in range(1, n):
        den = diag[:, k] - sub[:, k] * c[:, k - 1]
        c[:, k] = sup[:, k] / den
        d[:, k] = (rhs[:, k] - sub[:, k, None] * d[:, k - 1]) / den[:, None]
    m[:, n] = d[:, n - 1]
    for k in range(n - 2, -1, -1):
        m[:, k + 1] = d[:, k] - c[:, k, None] * m[:, k + 2]
    return m


def hermite_at(t: np.ndarray, y: np.ndarray, m: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """The cubic Hermite through knots ``t (K,)``, values ``y (K, C)``, slopes ``m (K, C)`` at ``tq (N,)``."""
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    return hermite_rows(t[i], t[i + 1], y[i], y[i + 1], m[i], m[i + 1], tq)


def hermite_rows(t0: np.ndarray, t1: np.ndarray, y0: np.ndarray, y1: np.ndarray, m0: np.ndarray,
                  m1: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Each row's cubic Hermite piece, from ``(t0, y0, m0)`` to ``(t1, y1, m1)``, at its ``tq``: ``(N, C)``."""
    h = (t1 - t0)[:, None]
    u = (tq[:, None] - t0[:, None]) / h
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * m0 + (3 * u2 - 2 * u3) * y1 + (u3 - u2) * h * m1)


def _groups(keys: Keyframes, lay) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(rows, rotation channels, translation channels)`` per set of joints sharing key frames."""
    groups: dict[bytes, list[int]] = {}
    for j in range(keys.skeleton.n_joints):
        groups.setdefault(keys.joint_key_frames(j).tobytes(), []).append(j)
    out = []
    for js in groups.values():
        rows = np.searchsorted(keys.frames, keys.joint_key_frames(js[0]))
        out.append((rows, np.flatnonzero(np.isin(lay.rot_joint, js)), np.flatnonzero(np.isin(lay.trans_joint, js))))
    return out


def secant_tangents(keys: Keyframes) -> Keyframes:
    """``keys`` as cubic keys that play Blender's ``LINEAR``: per-component lines, quaternions normalised.

    Broken tangents: a key's in-tangent is the secant of the span before it, its out-tangent that of
    the span after it (zero at the ends), the second quaternion taken in the first one's hemisphere.
    """
    sk = keys.skeleton
    lay = channel_layout(sk)
    ch = channels_from_q(lay, keys.q)
    in_r, out_r = np.zeros_like(ch.rot), np.zeros_like(ch.rot)
    in_t, out_t = np.zeros_like(ch.trans), np.zeros_like(ch.trans)
    for rows, rc, tc in _groups(keys, lay):
        if rows.size < 2:
            continue
        dt = np.diff(keys.frames[rows] / keys.rate)[:, None]
        if rc.size:
            quats = ch.rot[np.ix_(rows, rc)]  # (k, r, 4)
            s = hemisphere_signs(quats)  # the readers' order; a tangent is given for its key's own sign
            sec = np.diff(s * quats, axis=0) / dt[..., None]
            in_r[np.ix_(rows[1:], rc)] = s[1:] * sec
            out_r[np.ix_(rows[:-1], rc)] = s[:-1] * sec
        if tc.size:
            sec = np.diff(ch.trans[np.ix_(rows, tc)], axis=0) / dt
            in_t[np.ix_(rows[1:], tc)] = sec
            out_t[np.ix_(rows[:-1], tc)] = sec
    tangents = Tangents(Channels(in_r, in_t), Channels(out_r, out_t))
    meta = dict(keys.meta, tangents="secant")
    return Keyframes(sk, keys.rate, keys.n_frames, keys.frames, keys.q, "cubic", tangents, keys.joint_frames, meta)


def spline_tangents(keys: Keyframes) -> Keyframes:
    """``keys`` as cubic keys with the tangents of :mod:`this module <mocap.spline_tangents>`'s spline.

    Every rotation channel's quaternions (in the readers' hemisphere order) and every translation
    DOF get the spline's slopes as in- and out-tangents, over the key times of their own joint
    (per-joint keys: each joint's own frames). Slerp keys become cubic keys with the same values.
    """
    sk = keys.skeleton
    lay = channel_layout(sk)
    ch = channels_from_q(lay, keys.q)
    rot = np.zeros_like(ch.rot)
    trans = np.zeros_like(ch.trans)
    for rows, rc, tc in _groups(keys, lay):
        t = keys.frames[rows] / keys.rate
        if rc.size:
            quats = ch.rot[np.ix_(rows, rc)]  # (k, r, 4)
            s = hemisphere_signs(quats)
            rot[np.ix_(rows, rc)] = s * spline_derivatives(t, s * quats)
        if tc.size:
            trans[np.ix_(rows, tc)] = spline_derivatives(t, ch.trans[np.ix_(rows, tc)])
    d = Channels(rot, trans)
    meta = dict(keys.meta, tangents="spline")
    return Keyframes(sk, keys.rate, keys.n_frames, keys.frames, keys.q, "cubic", Tangents(d, d),
                     keys.joint_frames, meta)
