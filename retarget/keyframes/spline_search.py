"""Key frames for the curve Blender and three.js both play: the clamped C² spline through the key values.

The ``spline`` interpolation (:mod:`mocap.spline_tangents`) has no free tangents: every key's slope
comes from all the keys, so a span's error depends on its neighbours and the span searches of
:mod:`retarget.keyframes.search` (which take spans as independent) do not apply. The influence of a
key on the spline decays by a factor ``2 − √3 ≈ 0.27`` per key away from it, which makes a local
search sound enough to be cheap, and a final measurement of the whole clip makes it exact:

1. **refine** — from the forced keys (segment ends, contacts, ``max_span`` splits), play the spline
   over every frame and add, in every span with a frame over the bound, its worst frame; repeat until
   no frame is over (each round one evaluation of all frames);
2. **prune** — in rounds: for every key that is not forced, play the spline without it over the
   frames of the ``window`` keys on each side (one batched evaluation for all candidates); drop the
   candidates that stay within the bound, lowest error first, at most one per ``2·window + 1``
   consecutive keys so that two removals do not interact; repeat while a round drops a key;
3. **measure** every frame; if a frame is over (a removal's effect beyond its window), refine again
   from there and prune once more; after the last round only refinement, which ends valid.

Each evaluation is linear in the frames it covers; the rounds do not grow with the clip, so the cost
is near-linear in frames at a fixed tolerance.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from mocap.channels import Channels, channel_layout, channels_from_q
from mocap.motion import Motion
from mocap.spline_tangents import hemisphere_signs
from retarget.keyframes.channel_kinematics import ChannelKinematics

__all__ = ["SplinePlayer", "spline_key_frames"]

#: Keys on each side of a removed key whose frames are re-measured when it is tried.
WINDOW = 3
#: Refine–prune rounds before the search only refines.
_ROUNDS = 3


class SplinePlayer:
    """Plays key subsets of a dense motion as the clamped C² spline and measures the error.

    ``motion`` (F frames), ``points`` as :func:`~retarget.keyframes.span_errors.measurement_points`,
    ``tolerance`` metres. Errors are normalised (error / tolerance; ≤ 1 is within the bound).
    """

    def __init__(self, motion: Motion, points: tuple[np.ndarray, np.ndarray], tolerance: float):
        lay = channel_layout(motion.skeleton)
        ch = channels_from_q(lay, motion.q)
        self.n_rot = lay.n_rot
        self.rot = ch.rot  # (F, R, 4)
        self.trans = ch.trans  # (F, T)
        self.times = np.arange(motion.n_frames) / motion.rate
        self.kin = ChannelKinematics(motion.skeleton, points)
        self.ref = self.kin.positions(ch)  # (F, P, 3)
        self.tolerance = float(tolerance)

    def _values(self, keys: np.ndarray) -> np.ndarray:
        """``(K, 4R + T)``: key values, quaternions in the readers' hemisphere order."""
        q = self.rot[keys]
        q = hemisphere_signs(q) * q
        return np.concatenate([q.reshape(keys.size, -1), self.trans[keys]], axis=1)

    def _play(self, keys: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """``(N, 4R + T)``: the spline through ``keys`` at ``frames`` (two keys: one cubic with flat ends)."""
        v = self._values(keys)
        tk = self.times[keys]
        t = self.times[frames]
        if keys.size >= 3:
            return CubicSpline(tk, v, axis=0, bc_type="clamped")(t)
        u = ((t - tk[0]) / (tk[1] - tk[0]))[:, None]
        return v[0] + (3 * u ** 2 - 2 * u ** 3) * (v[1] - v[0])

    def _errors(self, played: np.ndarray, frames: np.ndarray) -> np.ndarray:
        R = self.n_rot
        rot = played[:, :4 * R].reshape(-1, R, 4)
        rot = rot / np.linalg.norm(rot, axis=-1, keepdims=True)
        pos = self.kin.positions(Channels(rot, played[:, 4 * R:]))
        return np.sqrt(np.sum((pos - self.ref[frames]) ** 2, axis=-1)).max(axis=-1) / self.tolerance

    def frame_errors(self, keys: np.ndarray) -> np.ndarray:
        """``(F,)`` normalised error of every frame with the spline through ``keys``."""
        frames = np.arange(self.times.size)
        return self._errors(self._play(keys, frames), frames)

    def removal_errors(self, keys: np.ndarray, cand: np.ndarray, window: int = WINDOW) -> np.ndarray:
        """``(n,)``: the worst normalised error near key ``keys[cand[n]]`` once it is removed.

        Measured on the frames from the key ``window`` keys before to the one ``window`` after, with
        the spline through all the other keys (exact there; farther frames change little).
        """
        K = keys.size
        played, frames, owner = [], [], []
        for n, c in enumerate(cand):
            lo, hi = keys[max(c - window, 0)], keys[min(c + window, K - 1)]
            fr = np.arange(lo, hi + 1)
            played.append(self._play(np.delete(keys, c), fr))
            frames.append(fr)
            owner.append(np.full(fr.size, n))
        fr_all = np.concatenate(frames)
        err = self._errors(np.concatenate(played), fr_all)
        out = np.zeros(len(cand))
        np.maximum.at(out, np.concatenate(owner), err)
        return out


def _refine(player: SplinePlayer, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add the worst frame of every span over the bound until none is: ``(keys, frame errors)``."""
    while True:
        err = player.frame_errors(keys)
        bad = err > 1.0
        if not bad.any():
            return keys, err
        span = np.clip(np.searchsorted(keys, np.arange(err.size), side="right") - 1, 0, keys.size - 2)
        spans = np.unique(span[bad])
        worst = np.full(keys.size, -1, dtype=np.int64)
        order = np.lexsort((err, span))  # by span, worst last
        worst[span[order]] = order
        add = np.setdiff1d(worst[spans], keys)
        if add.size == 0:  # the worst frames are keys already: float noise only
            return keys, err
        keys = np.union1d(keys, add)


def _prune(player: SplinePlayer, keys: np.ndarray, forced: np.ndarray, max_span: int,
           window: int = WINDOW) -> np.ndarray:
    """Drop keys while the spline stays within the bound near them (rounds of independent removals)."""
    while True:
        free = np.flatnonzero(~np.isin(keys, forced))
        if free.size == 0:
            return keys
        gap = keys[np.minimum(free + 1, keys.size - 1)] - keys[np.maximum(free - 1, 0)]
        free = free[gap <= max_span]
        if free.size == 0:
            return keys
        err = player.removal_errors(keys, free, window)
        taken = np.zeros(keys.size, dtype=bool)
        drop = []
        for n in np.argsort(err, kind="stable"):
            if err[n] > 1.0:
                break
            c = free[n]
            if taken[max(c - 2 * window, 0):c + 2 * window + 1].any():
                continue
            taken[c] = True
            drop.append(c)
        if not drop:
            return keys
        keys = np.delete(keys, drop)


def spline_key_frames(motion: Motion, tolerance: float, forced: np.ndarray, max_span: int,
                      points: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Key frames ``(K,)`` whose clamped C² spline keeps every measured point within ``tolerance`` metres.

    ``forced (n,)`` frames that must be keys (the first and the last among them); ``max_span`` frames
    the longest span allowed.
    """
    F = motion.n_frames
    forced = np.unique(np.asarray(forced, dtype=np.int64))
    splits = [np.arange(a, b, max_span) for a, b in zip(forced[:-1], forced[1:])]
    keys = np.unique(np.concatenate([forced, *splits])) if splits else forced
    if F <= 2:
        return np.arange(F)
    player = SplinePlayer(motion, points, tolerance)
    for _ in range(_ROUNDS):
        keys, err = _refine(player, keys)
        keys = _prune(player, keys, forced, max_span)
        err = player.frame_errors(keys)
        if err.max() <= 1.0:
            return keys
    return _refine(player, keys)[0]
