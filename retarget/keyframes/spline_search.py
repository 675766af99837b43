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

from mocap.channels import Channels, channel_layout, channels_from_q
from mocap.motion import Motion
from mocap.spline_tangents import clamped_slopes, hemisphere_signs, hermite_at, hermite_rows
from retarget.keyframes.channel_kinematics import ChannelKinematics

__all__ = ["SplinePlayer", "spline_key_frames"]

#: Keys on each side of a removed key whose frames are re-measured when it is tried.
WINDOW = 3
#: Keys beyond the window on each side whose slopes are solved again when a key is tried (the ones
#: farther out keep the current spline's slopes: off by (2 − √3)^EXTRA ≈ 0.5 % of the change).
EXTRA = 4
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
        # removal trials only decide which keys to try to drop, and every frame is measured again in
        # double precision before the search ends: single precision is enough for them (~1e-6 m)
        self.kin32 = self.kin.single_precision()
        self.ref32 = self.ref.astype(np.float32)
        self.tolerance = float(tolerance)

    def _values(self, keys: np.ndarray) -> np.ndarray:
        """``(K, 4R + T)``: key values, quaternions in the readers' hemisphere order."""
        q = self.rot[keys]
        q = hemisphere_signs(q) * q
        return np.concatenate([q.reshape(keys.size, -1), self.trans[keys]], axis=1)

    def _values_batch(self, keys: np.ndarray) -> np.ndarray:
        """``(N, K, 4R + T)``: :meth:`_values` of each row of ``keys (N, K)``."""
        q = self.rot[keys]  # (N, K, R, 4)
        d = np.sum(q[:, 1:] * q[:, :-1], axis=-1, keepdims=True)
        if np.any(d == 0.0):  # rare: the exact rule of hemisphere_signs
            return np.stack([self._values(k) for k in keys])
        s = np.ones(q.shape[:-1] + (1,))
        s[:, 1:] = np.cumprod(np.where(d < 0.0, -1.0, 1.0), axis=1)
        return np.concatenate([(s * q).reshape(keys.shape + (-1,)), self.trans[keys]], axis=-1)

    def _play(self, keys: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """``(N, 4R + T)``: the spline through ``keys`` at ``frames`` (two keys: one cubic with flat ends)."""
        v = self._values(keys)
        tk = self.times[keys]
        t = self.times[frames]
        if keys.size >= 3:
            # the clamped spline, by its slopes (our own solve: scipy.interpolate would add ~0.5 s of
            # import to the first search of a process)
            return hermite_at(tk, v, clamped_slopes(tk[None], v[None])[0], t)
        u = ((t - tk[0]) / (tk[1] - tk[0]))[:, None]
        return v[0] + (3 * u ** 2 - 2 * u ** 3) * (v[1] - v[0])

    def _errors(self, played: np.ndarray, frames: np.ndarray, single: bool = False) -> np.ndarray:
        """``(N,)`` normalised errors of the ``played (N, 4R + T)`` channel values at ``frames (N,)``."""
        R = self.n_rot
        if single:
            played = played.astype(np.float32)
        rot = played[:, :4 * R].reshape(-1, R, 4)
        rot = rot / np.linalg.norm(rot, axis=-1, keepdims=True)
        kin, ref = (self.kin32, self.ref32) if single else (self.kin, self.ref)
        pos = kin.positions(Channels(rot, played[:, 4 * R:]))
        return np.sqrt(np.sum((pos - ref[frames]) ** 2, axis=-1)).max(axis=-1) / self.tolerance

    def frame_errors(self, keys: np.ndarray, single: bool = False) -> np.ndarray:
        """``(F,)`` normalised error of every frame with the spline through ``keys`` (``single``: in
        float32, ~1e-4 of the tolerance off, for rounds that are checked again)."""
        frames = np.arange(self.times.size)
        return self._errors(self._play(keys, frames), frames, single)

    def removal_errors_exact(self, keys: np.ndarray, cand: np.ndarray, window: int = WINDOW) -> np.ndarray:
        """``(n,)``: the worst normalised error near key ``keys[cand[n]]`` once it is removed.

        Measured on the frames from the key ``window`` keys before to the one ``window`` after, with
        the spline through all the other keys (every slope solved again: exact there; farther frames
        change little). Costs O(n · K); :meth:`removal_errors` is the local, O(n) version.
        """
        K = keys.size
        cand = np.asarray(cand, dtype=np.int64)
        keep = np.ones((cand.size, K), dtype=bool)
        keep[np.arange(cand.size), cand] = False
        sub_keys = np.broadcast_to(keys, (cand.size, K))[keep].reshape(cand.size, K - 1)
        values = self._values_batch(sub_keys)  # (n, K-1, C)
        slopes = clamped_slopes(self.times[sub_keys], values) if K - 1 >= 3 else np.zeros_like(values)
        played, frames, owner = [], [], []
        for n, c in enumerate(cand):
            lo, hi = keys[max(c - window, 0)], keys[min(c + window, K - 1)]
            fr = np.arange(lo, hi + 1)
            played.append(hermite_at(self.times[sub_keys[n]], values[n], slopes[n], self.times[fr]))
            frames.append(fr)
            owner.append(np.full(fr.size, n))
        fr_all = np.concatenate(frames)
        err = self._errors(np.concatenate(played), fr_all)
        out = np.zeros(len(cand))
        np.maximum.at(out, np.concatenate(owner), err)
        return out

    def removal_errors(self, keys: np.ndarray, cand: np.ndarray, window: int = WINDOW) -> np.ndarray:
        """:meth:`removal_errors_exact`, with the slopes solved again only near each removed key.

        A removal changes the slopes by a factor ``2 − √3`` less per key away from it, so only the
        slopes of the ``window + EXTRA`` keys on each side are solved again, the two beyond them held
        at the current spline's: off by ``(2 − √3)^EXTRA`` of the change at the measured frames, which
        the search's final measurement of every frame makes exact. Interior keys only (``0 < cand <
        K − 1``: the first and last keys are forced); short key lists and exact quaternion
        orthogonality (where the readers' hemisphere rule resets) take the exact path.
        """
        K = keys.size
        cand = np.asarray(cand, dtype=np.int64)
        half = window + EXTRA
        width = 2 * half + 1  # keys in a candidate's neighbourhood, itself included
        q = self.rot[keys]  # (K, R, 4)
        near = np.sum(q[1:] * q[:-1], axis=-1)  # (K-1, R)
        skip = np.sum(q[2:] * q[:-2], axis=-1)  # (K-2, R)
        if K < width + 1 or cand.size == 0 or not (np.all(near != 0.0) and np.all(skip != 0.0)):
            return self.removal_errors_exact(keys, cand, window)
        tk = self.times[keys]
        values = self._values(keys)  # (K, C), the readers' signs with every key
        slopes = clamped_slopes(tk[None], values[None])[0]
        # without key c, the keys after it flip (per rotation) by how the sign chain over c changes
        flip = np.sign(skip[cand - 1] * near[cand - 1] * near[cand])  # (n, R)
        flip = np.concatenate([np.repeat(flip, 4, axis=1), np.ones((cand.size, values.shape[1] - 4 * self.n_rot))],
                              axis=1)  # (n, C)
        lo = np.clip(cand - half, 0, K - width)
        idx = lo[:, None] + np.arange(width)
        idx = idx[idx != cand[:, None]].reshape(cand.size, width - 1)  # (n, 2·half)
        sign = np.where((idx > cand[:, None])[..., None], flip[:, None, :], 1.0)  # (n, 2·half, C)
        v = values[idx] * sign
        t = tk[idx]
        m = clamped_slopes(t, v, slopes[idx[:, 0]] * sign[:, 0], slopes[idx[:, -1]] * sign[:, -1])
        first, last = keys[np.maximum(cand - window, 0)], keys[np.minimum(cand + window, K - 1)]
        counts = last - first + 1
        owner = np.repeat(np.arange(cand.size), counts)
        frames = first[owner] + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        span = np.clip(np.searchsorted(keys, frames, side="right") - 1, 0, K - 2)
        i = np.clip(span - lo[owner] - (span >= cand[owner]), 0, width - 3)
        played = hermite_rows(t[owner, i], t[owner, i + 1], v[owner, i], v[owner, i + 1], m[owner, i],
                               m[owner, i + 1], self.times[frames])
        out = np.zeros(cand.size)
        np.maximum.at(out, owner, self._errors(played, frames, single=True))
        return out


def _refine(player: SplinePlayer, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add the worst frame of every span over the bound until none is: ``(keys, frame errors)``.

    Rounds are measured in single precision until none is over, then once more in double precision
    (the result's measure), and go on from there if a frame is over after all."""
    single = True
    while True:
        err = player.frame_errors(keys, single)
        bad = err > 1.0
        if not bad.any():
            if single:
                single = False
                continue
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
           window: int = WINDOW, known: dict | None = None) -> np.ndarray:
    """Drop keys while the spline stays within the bound near them (rounds of independent removals).

    ``known`` holds the removal errors already measured, by candidate and neighbourhood (the keys whose
    slopes its trial solves): a round measures only the candidates whose neighbourhood a removal or
    a refinement changed. (Slopes beyond it move by less than ``(2 − √3)^EXTRA`` of such a change.)
    """
    known = {} if known is None else known
    width = 2 * (window + EXTRA) + 1
    while True:
        free = np.flatnonzero(~np.isin(keys, forced))
        if free.size == 0:
            return keys
        gap = keys[np.minimum(free + 1, keys.size - 1)] - keys[np.maximum(free - 1, 0)]
        free = free[gap <= max_span]
        if free.size == 0:
            return keys
        lo = np.clip(free - (window + EXTRA), 0, max(keys.size - width, 0))
        hoods = [(int(keys[c]), keys[a:a + width].tobytes()) for c, a in zip(free, lo)]
        new = np.array([h not in known for h in hoods], dtype=bool)
        if new.any():
            known.update(zip((h for h, n in zip(hoods, new) if n), player.removal_errors(keys, free[new], window)))
        err = np.array([known[h] for h in hoods])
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
    known: dict = {}
    for _ in range(_ROUNDS):
        keys, err = _refine(player, keys)
        keys = _prune(player, keys, forced, max_span, known=known)
        err = player.frame_errors(keys)
        if err.max() <= 1.0:
            return keys
    return _refine(player, keys)[0]
