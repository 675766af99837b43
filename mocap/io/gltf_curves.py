"""Sampler keys that Blender and three.js play alike, within a tolerance of the keys' own curve.

glTF readers do not all interpolate a sampler the same way (Blender: its importer in bpy 5.3.1; three.js):

* ``CUBICSPLINE``: three.js takes the file's tangents (a Hermite per component, quaternions
  normalised); Blender's importer drops them and Blender's automatic handles make the clamped C²
  spline through the values (:mod:`mocap.spline_tangents`). A file whose tangents *are* that spline's
  slopes is played alike by both.
* ``LINEAR``: three.js slerps rotations; Blender interpolates each quaternion component linearly and
  normalises (nlerp). Translations are lines in both.

So a motion's keys (:class:`~mocap.interpolation.Keyframes`, whose reconstruction the keyframe
extractor checked against the dense motion) are written as follows. Each node's sampler starts with
the keys' frames and values taken from the reconstruction; for cubic keys its tangents are the
spline's; then frames of the reconstruction are added where the readers' curve strays from it: in
each span the frame where the channel's deviation is largest, until every channel is within its
budget, and the budget is halved until the forward kinematics of every joint and leaf tip, played
as Blender plays the file, is within ``tolerance`` of the reconstruction's. For slerp keys the added
keys lie on the slerp arc, so three.js still plays the reconstruction exactly.

A rotation channel's deviation is its angle from the reconstruction times the longest chain from its
joint to a measured point below it (its lever); a translation's is its distance. Keys whose tangents
already are the spline's (a keyframe extractor that bounds its error with the spline) gain no keys;
slerp keys whose ``meta[NLERP_CHECKED]`` is true (an extractor that bounded nlerp's error as well as
slerp's) are written as they are.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np

from mocap.channels import Channels, channel_layout, channels_from_q, q_from_channels
from mocap.keyframes import Keyframes
from mocap.kinematics import forward_kinematics
from mocap.spline_tangents import hemisphere_signs, hermite_at, spline_derivatives

__all__ = ["NLERP_CHECKED", "READER_TOLERANCE", "ReaderCurves", "play_channel", "reader_curves", "spline_slopes"]

#: Default distance (metres) the readers' curve may stray from the keys' reconstruction.
READER_TOLERANCE = 1e-5
#: ``Keyframes.meta`` key: the keys' error bound was checked with nlerp too (Blender's LINEAR).
NLERP_CHECKED = "nlerp_checked"
_MAX_HALVINGS = 12


class ReaderCurves(NamedTuple):
    """Per rotation channel and per joint with translations: the frames to key, and the reference.

    rot_frames : tuple of (k,) int per rotation channel; trans_frames : dict joint → (k,) int
    reference : :class:`Channels` ``(F, …)`` of the keys' reconstruction at every frame
    max_error : metres, the largest joint/tip distance between the readers' curve and the reconstruction
    """

    rot_frames: tuple[np.ndarray, ...]
    trans_frames: dict[int, np.ndarray]
    reference: Channels
    max_error: float


def play_channel(frames: np.ndarray, values: np.ndarray, n_frames: int, *, rate: float, cubic: bool,
                 rotation: bool) -> np.ndarray:
    """What Blender plays for a channel keyed at ``frames (k,)`` with ``values (k, C)``: ``(n_frames, C)``.

    Cubic: the clamped C² spline per component; linear: lines per component. Quaternions are taken
    in one hemisphere first and normalised after, as the readers do.
    """
    frames = np.asarray(frames)
    v = np.asarray(values, dtype=float)
    if rotation:
        v = hemisphere_signs(v) * v
    t = np.arange(n_frames) / rate
    tk = frames / rate
    if frames.size == 1:
        out = np.repeat(v, n_frames, axis=0)
    elif cubic and frames.size >= 3:
        # the clamped C² spline as Hermite pieces with its own slopes (scipy's CubicSpline gives the same
        # curve, but scipy.interpolate cost ~0.6 s of the start-up of every command writing a glTF)
        out = hermite_at(tk, v, spline_derivatives(tk, v), np.clip(t, tk[0], tk[-1]))
    elif cubic:  # two keys: one cubic with flat ends
        u = np.clip((t - tk[0]) / (tk[1] - tk[0]), 0.0, 1.0)[:, None]
        out = v[0] + (3 * u ** 2 - 2 * u ** 3) * (v[1] - v[0])
    else:
        out = np.stack([np.interp(t, tk, v[:, c]) for c in range(v.shape[1])], axis=1)
    if rotation:
        out = out / np.linalg.norm(out, axis=1, keepdims=True)
    return out


def _deviation(played: np.ndarray, ref: np.ndarray, rotation: bool) -> np.ndarray:
    """``(F,)``: rotation angle (rad) between unit quaternions, or distance (m)."""
    if not rotation:
        return np.linalg.norm(played - ref, axis=1)
    a = np.linalg.norm(played - ref, axis=1)
    b = np.linalg.norm(played + ref, axis=1)
    return 4.0 * np.arctan2(np.minimum(a, b), np.maximum(a, b))


def _refine(frames: np.ndarray, ref: np.ndarray, *, rate: float, cubic: bool, rotation: bool, lever: float,
            budget: float) -> np.ndarray:
    """Frames to key so that the played channel stays within ``budget`` metres (``lever`` × angle)."""
    F = ref.shape[0]
    frames = np.asarray(frames, dtype=np.int64)
    if lever <= 0.0:
        return frames
    while True:
        dev = _deviation(play_channel(frames, ref[frames], F, rate=rate, cubic=cubic, rotation=rotation),
                         ref, rotation) * lever
        if dev.max() <= budget:
            return frames
        span = np.clip(np.searchsorted(frames, np.arange(F), side="right") - 1, 0, frames.size - 2)
        bad = dev > budget
        add = []
        for s in np.unique(span[bad]):
            inside = np.flatnonzero(span == s)
            add.append(inside[np.argmax(dev[inside])])
        new = np.setdiff1d(np.array(add, dtype=np.int64), frames)
        if new.size == 0:  # the worst frames are keys already: float noise only
            return frames
        frames = np.union1d(frames, new)


def _levers(keys: Keyframes, world: np.ndarray) -> np.ndarray:
    """``(J,)`` metres: the longest chain from each joint to a joint or leaf tip below it."""
    sk = keys.skeleton
    J = sk.n_joints
    pos = world[..., :3, 3]
    reach = np.zeros(J)
    for j in range(J - 1, -1, -1):  # parents come before children
        kids = sk.children(j)
        if not kids and sk.parents[j] >= 0 and any(d.kind == "rotation" for d in sk.joint_dofs[j]):
            reach[j] = float(np.linalg.norm(sk.offsets[j]))  # the leaf tip: its bone continued
        for c in kids:
            bone = float(np.linalg.norm(pos[:, c] - pos[:, j], axis=-1).max())
            reach[j] = max(reach[j], bone + reach[c])
    return reach


def _points(keys: Keyframes, world: np.ndarray) -> np.ndarray:
    """``(F, P, 3)``: joint origins, then leaf tips (each leaf's bone continued, as the extractor measures)."""
    sk = keys.skeleton
    pts = [world[..., :3, 3]]
    for j in range(sk.n_joints):
        if not sk.children(j) and sk.parents[j] >= 0 and any(d.kind == "rotation" for d in sk.joint_dofs[j]):
            tip = np.asarray(sk.rest_rotations)[j].T @ sk.offsets[j]
            pts.append((world[:, j, :3, :3] @ tip + world[:, j, :3, 3])[:, None])
    return np.concatenate(pts, axis=1)


_CACHE: weakref.WeakKeyDictionary[Keyframes, dict[float, ReaderCurves]] = weakref.WeakKeyDictionary()


def reader_curves(keys: Keyframes, *, tolerance: float = READER_TOLERANCE) -> ReaderCurves:
    """The frames each sampler needs so that Blender and three.js play ``keys`` within ``tolerance`` (m).

    Cached per (immutable) keys and tolerance: writing the same keys as ``.gltf`` and ``.glb`` refines once.
    """
    cached = _CACHE.setdefault(keys, {})
    if float(tolerance) not in cached:
        cached[float(tolerance)] = _reader_curves(keys, float(tolerance))
    return cached[float(tolerance)]


def _reader_curves(keys: Keyframes, tolerance: float) -> ReaderCurves:
    sk = keys.skeleton
    lay = channel_layout(sk)
    F = keys.n_frames
    q_ref = keys.reconstruct()
    ref = channels_from_q(lay, q_ref)
    world = forward_kinematics(sk, q_ref)
    target = _points(keys, world)
    lever = _levers(keys, world)
    cubic = keys.interpolation == "cubic"
    trans_joints = sorted({int(j) for j in lay.trans_joint})
    rot_frames = [keys.joint_key_frames(int(lay.rot_joint[c])) for c in range(lay.n_rot)]
    trans_frames = {j: keys.joint_key_frames(j) for j in trans_joints}
    if not cubic and keys.meta.get(NLERP_CHECKED):
        return ReaderCurves(tuple(rot_frames), trans_frames, ref, 0.0)
    budget = tolerance
    err = np.inf
    for _ in range(_MAX_HALVINGS):
        rot_frames = [_refine(rot_frames[c], ref.rot[:, c], rate=keys.rate, cubic=cubic, rotation=True,
                              lever=lever[lay.rot_joint[c]], budget=budget) for c in range(lay.n_rot)]
        for j in trans_joints:
            cols = np.flatnonzero(lay.trans_joint == j)
            trans_frames[j] = _refine(trans_frames[j], ref.trans[:, cols], rate=keys.rate, cubic=cubic,
                                      rotation=False, lever=1.0, budget=budget)
        played = _played_channels(lay, ref, rot_frames, trans_frames, F, keys.rate, cubic)
        pts = _points(keys, forward_kinematics(sk, q_from_channels(lay, played, q_ref)))
        err = float(np.linalg.norm(pts - target, axis=-1).max())
        if err <= tolerance:
            break
        budget *= 0.5
    return ReaderCurves(tuple(rot_frames), trans_frames, ref, err)


def _played_channels(lay, ref: Channels, rot_frames, trans_frames, F: int, rate: float, cubic: bool) -> Channels:
    rot = np.empty_like(ref.rot)
    for c, fr in enumerate(rot_frames):
        rot[:, c] = play_channel(fr, ref.rot[fr, c], F, rate=rate, cubic=cubic, rotation=True)
    trans = np.empty_like(ref.trans)
    for j, fr in trans_frames.items():
        cols = np.flatnonzero(lay.trans_joint == j)
        trans[:, cols] = play_channel(fr, ref.trans[np.ix_(fr, cols)], F, rate=rate, cubic=cubic, rotation=False)
    return Channels(rot, trans)


def spline_slopes(frames: np.ndarray, values: np.ndarray, rate: float) -> np.ndarray:
    """Tangents (per second) to write with ``values (k, C)`` so that three.js plays Blender's spline."""
    return spline_derivatives(np.asarray(frames) / rate, values)
