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

__all__ = ["hemisphere_signs", "secant_tangents", "spline_derivatives", "spline_tangents"]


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
    flat ends, Blender's handles for a two-key curve).
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    if t.size < 3:
        return np.zeros_like(values)
    # imported here: scipy.interpolate costs ~0.3 s, and every file read imports this module (mocap.io)
    from scipy.interpolate import CubicSpline

    return CubicSpline(t, values, axis=0, bc_type="clamped")(t, 1)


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
