"""Label swaps: two trajectories that exchange their labels for a while, found and undone.

Every pair of markers that comes within ``max_distance`` of each other is a candidate. For each
pair a two-state hidden Markov model — labels *straight* or *crossed* — is solved exactly (Viterbi)
over the capture with three kinds of cost, all squared robust z-scores capped at ``cap`` so that
one bad sample cannot decide:

* **rigidity** (per frame): under each state, how well each marker's distances to its rigid
  partners (the other markers of its segment, and markers whose distance to it hardly varies)
  match their usual lengths;
* **continuity** (per transition): under each state, how far each marker lands from the
  extrapolation of its own last measured samples (a line through the last two; the error scale
  grows with the frames since, so a swap that starts or ends in a gap is still caught);
* a **switch penalty** per change of state, so only evidence worth more than it flips labels.

Pairs are solved together (vectorised over pairs); the crossed stretches of the pairs with the most
evidence are accepted first, a sample is never claimed twice, and the whole is repeated on the
repaired data until nothing changes.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from mocap.clean.runs import runs
from mocap.nan_statistics import nanmedian

__all__ = ["SwapEvent", "continuity_predictions", "detect_swaps", "rigid_partners"]

_CHI3_MEDIAN = 1.5382


class SwapEvent(NamedTuple):
    """Labels of markers ``a`` and ``b`` exchanged on frames ``[start, stop)``; ``evidence`` in z² units."""

    start: int
    stop: int
    a: int
    b: int
    evidence: float


def continuity_predictions(positions: np.ndarray, *, lookback: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Where each label's own past says it should be.

    Returns
    -------
    pred : ndarray (F, M, 3) metres, a line through the last two measured samples before each frame
        (the last one alone if only one is within ``lookback``); NaN if none
    since : ndarray (F, M) int, frames since the last measured sample (0 where there is no prediction)
    """
    x = np.asarray(positions, dtype=float)
    F, M = x.shape[:2]
    ok = np.isfinite(x[..., 0])
    idx = np.where(ok, np.arange(F)[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)  # last present frame at or before t
    p1 = np.full((F, M), -1)
    p1[1:] = last[:-1]
    p2 = np.full((F, M), -1)
    safe1 = np.clip(p1 - 1, 0, F - 1)
    p2 = np.where(p1 >= 1, last[safe1, np.arange(M)], -1)
    t = np.arange(F)[:, None]
    have1 = (p1 >= 0) & (t - p1 <= lookback)
    have2 = have1 & (p2 >= 0) & (p1 - p2 <= lookback)
    cols = np.arange(M)
    x1 = x[np.clip(p1, 0, F - 1), cols]
    x2 = x[np.clip(p2, 0, F - 1), cols]
    with np.errstate(all="ignore"):
        slope = (x1 - x2) / np.maximum(p1 - p2, 1)[..., None]
    pred = np.where(have2[..., None], x1 + slope * (t - p1)[..., None], x1)
    pred = np.where(have1[..., None], pred, np.nan)
    since = np.where(have1, t - p1, 0)
    return pred, since


def rigid_partners(length: np.ndarray, spread: np.ndarray, segment_mates: list[tuple[int, ...]], *,
                   tolerance: float = 0.01, max_partners: int = 6) -> list[np.ndarray]:
    """For each marker, indices of its rigid partners: its segment mates, then the steadiest distances."""
    M = length.shape[0]
    out = []
    for m in range(M):
        s = np.where(np.isfinite(spread[m]), spread[m], np.inf)
        s[m] = np.inf
        steady = [int(j) for j in np.argsort(s) if s[j] < tolerance]
        chosen = list(dict.fromkeys(list(segment_mates[m]) + steady))[:max(max_partners, len(segment_mates[m]))]
        out.append(np.array(chosen, dtype=np.int64))
    return out


def _rigidity_cost(X: np.ndarray, m: int, partners: np.ndarray, exclude: tuple[int, int], pos: np.ndarray,
                   length: np.ndarray, sigma: np.ndarray, cap: float) -> np.ndarray:
    """``(F,)`` summed capped z² of the distances from points ``X (F, 3)`` to marker ``m``'s partners."""
    c = np.array([j for j in partners if j not in exclude], dtype=np.int64)
    if c.size == 0:
        return np.zeros(X.shape[0])
    d = np.linalg.norm(X[:, None, :] - pos[:, c], axis=-1)  # (F, C)
    z2 = ((d - length[m, c]) / sigma[m, c]) ** 2
    return np.nansum(np.minimum(z2, cap), axis=1)


def _viterbi(E: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best state paths of P two-state chains: ``E (P, F, 2)`` state costs, ``T (P, F, 2, 2)`` transition
    costs into frame t from state s' to s. Returns ``(states (P, F) int, saving (P,))``, the saving being
    the cost of the all-straight path minus the best path's."""
    P, F, _ = E.shape
    D = E[:, 0].copy()
    D[:, 1] += T[:, 0, 0, 1]  # starting crossed costs a switch
    back = np.zeros((P, F, 2), dtype=np.int8)
    for t in range(1, F):
        cand = D[:, :, None] + T[:, t]  # (P, s', s)
        back[:, t] = np.argmin(cand, axis=1)
        D = np.min(cand, axis=1) + E[:, t]
    states = np.zeros((P, F), dtype=np.int8)
    s = np.argmin(D, axis=1)
    best = D[np.arange(P), s]
    for t in range(F - 1, -1, -1):
        states[:, t] = s
        s = back[np.arange(P), t, s]
    straight = E[:, :, 0].sum(axis=1) + T[:, 1:, 0, 0].sum(axis=1)
    return states, straight - best


def _pair_costs(pos, pred, since, pairs, partners, length, sigma, scale1, penalty, cap):
    P, F = len(pairs), pos.shape[0]
    E = np.zeros((P, F, 2))
    T = np.zeros((P, F, 2, 2))
    T[..., 0, 1] = penalty
    T[..., 1, 0] = penalty
    for i, (a, b) in enumerate(pairs):
        xa, xb = pos[:, a], pos[:, b]
        ex = (a, b)
        E[i, :, 0] = (_rigidity_cost(xa, a, partners[a], ex, pos, length, sigma, cap)
                      + _rigidity_cost(xb, b, partners[b], ex, pos, length, sigma, cap))
        E[i, :, 1] = (_rigidity_cost(xb, a, partners[a], ex, pos, length, sigma, cap)
                      + _rigidity_cost(xa, b, partners[b], ex, pos, length, sigma, cap))
        s = max(scale1[a], scale1[b])
        # prediction of true a under the previous state: label a's past if straight, label b's if crossed
        for sp, (pa, pb, ga, gb) in enumerate(((pred[:, a], pred[:, b], since[:, a], since[:, b]),
                                               (pred[:, b], pred[:, a], since[:, b], since[:, a]))):
            for sn, (Xa, Xb) in enumerate(((xa, xb), (xb, xa))):
                za = np.linalg.norm(Xa - pa, axis=-1) / (s * np.maximum(ga, 1) ** 2)
                zb = np.linalg.norm(Xb - pb, axis=-1) / (s * np.maximum(gb, 1) ** 2)
                T[i, :, sp, sn] += np.nan_to_num(np.minimum(za**2, cap)) + np.nan_to_num(np.minimum(zb**2, cap))
    return E, T


def _run_evidence(E: np.ndarray, T: np.ndarray, start: int, stop: int) -> float:
    """Cost saved by crossing one pair's labels on ``[start, stop)`` rather than keeping them straight."""
    F = E.shape[0]
    d = float(np.sum(E[start:stop, 0] - E[start:stop, 1]))
    if start > 0:
        d += T[start, 0, 0] - T[start, 0, 1]
    if stop < F:
        d += T[stop, 0, 0] - T[stop, 1, 0]
    d += float(np.sum(T[start + 1:stop, 0, 0] - T[start + 1:stop, 1, 1]))
    return d


def _near_at(pos: np.ndarray, a: int, b: int, t: int, max_distance: float, reach: int = 0) -> bool:
    """Were markers ``a`` and ``b`` both measured within ``reach`` frames of ``t``, and within ``max_distance``?"""
    F = pos.shape[0]
    lo, hi = max(0, t - reach), min(F, t + reach + 1)
    pa, pb = pos[lo:hi, a], pos[lo:hi, b]
    fa = np.flatnonzero(np.isfinite(pa[:, 0]))
    fb = np.flatnonzero(np.isfinite(pb[:, 0]))
    if fa.size == 0 or fb.size == 0:
        return False
    ia = fa[np.argmin(np.abs(fa + lo - t))]
    ib = fb[np.argmin(np.abs(fb + lo - t))]
    return bool(np.linalg.norm(pa[ia] - pb[ib]) < max_distance)


def _accept(states, saving, E, T, pairs, partners, penalty, F, M, pos, max_distance) -> list[SwapEvent]:
    """The crossed stretches worth more than ``penalty`` beyond their switches, surest pair first.

    A swap starts where a labeller confuses two visible markers, so both must be measured, and near
    each other, where the stretch starts: a "swap" onto a label that is missing there is more likely
    a marker the data do not explain than a mislabel, and moving it would do harm. A stretch is
    deferred to the next round when an event accepted in this round touches its markers
    or their partners at the same time: its evidence was computed against labels that just changed
    (undoing a left-right swap of the front head markers must not make the back ones look swapped).
    """
    touched = np.zeros((F, M), dtype=bool)
    new: list[SwapEvent] = []
    for i in np.argsort(-saving):
        if saving[i] <= 0:
            break
        a, b = pairs[i]
        influence = np.unique(np.concatenate(([a, b], partners[a], partners[b]))).astype(np.int64)
        for start, stop in runs(states[i] == 1):
            evidence = _run_evidence(E[i], T[i], int(start), int(stop))
            if evidence < penalty:
                continue
            if not _near_at(pos, a, b, int(start), max_distance):
                continue
            if touched[max(0, start - 1):stop + 1][:, influence].any():
                continue
            touched[start:stop, [a, b]] = True
            new.append(SwapEvent(int(start), int(stop), a, b, evidence))
    return new


def detect_swaps(positions: np.ndarray, length: np.ndarray, spread: np.ndarray,
                 segment_mates: list[tuple[int, ...]], *, max_distance: float = 0.25, penalty: float = 12.0,
                 cap: float = 25.0, rounds: int = 8, min_sigma: float = 0.002) -> tuple[np.ndarray, list[SwapEvent]]:
    """Find and undo label swaps.

    Parameters
    ----------
    positions : ndarray (F, M, 3) metres, NaN where missing (spikes already removed)
    length, spread : ndarray (M, M) from :func:`mocap.clean.segments.distance_statistics`
    segment_mates : for each marker the other markers of its segment

    Returns
    -------
    repaired : ndarray (F, M, 3)
    events : list of :class:`SwapEvent`, in the order accepted
    """
    pos = np.array(positions, dtype=float, copy=True)
    F, M = pos.shape[:2]
    events: list[SwapEvent] = []
    if F < 3 or M < 2:
        return pos, events
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        dmin = np.nanmin(np.linalg.norm(pos[::max(1, F // 600), :, None] - pos[::max(1, F // 600), None], axis=-1),
                         axis=0)
    iu = np.triu_indices(M, 1)
    near = np.isfinite(dmin[iu]) & (dmin[iu] < max_distance)
    pairs = [(int(a), int(b)) for a, b in zip(iu[0][near], iu[1][near])]
    if not pairs:
        return pos, events
    partners = rigid_partners(length, spread, segment_mates)
    sigma = np.maximum(np.nan_to_num(spread, nan=1.0), min_sigma)
    for _ in range(rounds):
        pred, since = continuity_predictions(pos)
        err1 = np.where(since == 1, np.linalg.norm(pos - pred, axis=-1), np.nan)
        scale1 = np.nan_to_num(nanmedian(err1) / _CHI3_MEDIAN * 3.0, nan=0.01)
        scale1 = np.maximum(scale1, min_sigma)
        E, T = _pair_costs(pos, pred, since, pairs, partners, length, sigma, scale1, penalty, cap)
        states, saving = _viterbi(E, T)
        new = _accept(states, saving, E, T, pairs, partners, penalty, F, M, pos, max_distance)
        if not new:
            break
        for ev in new:
            pos[ev.start:ev.stop, [ev.a, ev.b]] = pos[ev.start:ev.stop, [ev.b, ev.a]]
        events.extend(new)
    return pos, events
