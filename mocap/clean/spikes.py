"""Spikes: single samples that the marker's own trajectory does not allow.

Each present sample is predicted from its neighbours, leaving it out: a quadratic fitted to the
measured samples within ±``window`` frames on both sides (a symmetric fit also cancels the cubic
term, so only the fourth derivative of the motion biases it), and a straight line through each
side alone. A sample is a spike when

* its two-sided prediction error exceeds ``threshold`` times the marker's robust error scale (the
  median error over the capture, so a fast marker gets a wider margin than a slow one) and
  ``floor``; and
* both one-sided predictions disagree with it too (by at least half that error): at a jump that
  persists — a label swap starting — one side agrees, so a swap boundary is not a spike; and
* it is the largest such error within ±``window`` (its neighbours' fits include the spike and
  inherit part of its error).

Where only one side has enough samples (a spike at the edge of a gap) the one-sided error is judged
against that marker's one-sided scale. Spikes are removed and the test repeated, since a removed
spike no longer pulls its neighbours' fits.
"""

from __future__ import annotations

import numpy as np

from mocap.nan_statistics import nanmedian

__all__ = ["detect_spikes", "leave_one_out", "noise_sigma"]

_CHI3_MEDIAN = 1.5382  # median of the norm of a standard 3-D Gaussian
_KINDS = ("two", "left", "right", "left2", "right2")


def _inverse(S: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and determinant of the Hankel normal matrices ``A[i, j] = S[i + j]`` (k ≤ 3), in closed form.

    ``numpy.linalg.inv`` on tens of thousands of 3×3 matrices spends its time in per-matrix LAPACK
    calls; the adjugate is a few array operations. Singular matrices get determinant 0 and a finite
    (meaningless) inverse, which the caller masks.
    """
    shape = S.shape[:-1]
    inv = np.zeros(shape + (k, k))
    if k == 1:
        det = S[..., 0]
        inv[..., 0, 0] = 1.0 / np.where(det == 0, 1.0, det)
        return inv, det
    if k == 2:
        a, b, d = S[..., 0], S[..., 1], S[..., 2]
        det = a * d - b * b
        r = 1.0 / np.where(det == 0, 1.0, det)
        inv[..., 0, 0], inv[..., 0, 1], inv[..., 1, 0], inv[..., 1, 1] = d * r, -b * r, -b * r, a * r
        return inv, det
    s0, s1, s2, s3, s4 = (S[..., i] for i in range(5))
    c00 = s2 * s4 - s3 * s3
    c01 = -(s1 * s4 - s3 * s2)
    c02 = s1 * s3 - s2 * s2
    c11 = s0 * s4 - s2 * s2
    c12 = -(s0 * s3 - s1 * s2)
    c22 = s0 * s2 - s1 * s1
    det = s0 * c00 + s1 * c01 + s2 * c02
    r = 1.0 / np.where(det == 0, 1.0, det)
    for (i, j), c in {(0, 0): c00, (0, 1): c01, (0, 2): c02, (1, 1): c11, (1, 2): c12, (2, 2): c22}.items():
        inv[..., i, j] = c * r
        inv[..., j, i] = c * r
    return inv, det


def _count(present: np.ndarray, offsets) -> np.ndarray:
    """``(F, M)`` number of present samples at ``t + offsets``."""
    F = present.shape[0]
    n = np.zeros(present.shape)
    for tau in offsets:
        lo, hi = max(0, -tau), min(F, F - tau)
        if lo < hi:
            n[lo:hi] += present[lo + tau:hi + tau]
    return n


def _fit(x: np.ndarray, present: np.ndarray, offsets, degree: int) -> tuple[np.ndarray, ...]:
    """Least-squares polynomial in the frame offset through the present samples at ``t + offsets``.

    Returns the value at offset 0 ``(F, M, 3)``, its leverage ``(F, M)`` (prediction variance per unit
    noise variance), the number of samples used ``(F, M)`` and the fit's own RMS residual per
    coordinate ``(F, M)`` (NaN without spare samples); NaN where the fit is not determined.
    """
    F, M = present.shape
    k = degree + 1
    S = np.zeros((F, M, 2 * k - 1))
    B = np.zeros((F, M, k, 3))
    xx = np.zeros((F, M))
    n = np.zeros((F, M))
    xz = np.where(present[..., None], x, 0.0)
    sq = np.sum(xz**2, axis=-1)
    for tau in offsets:
        lo, hi = max(0, -tau), min(F, F - tau)
        if lo >= hi:
            continue
        p = present[lo + tau:hi + tau].astype(float)
        v = xz[lo + tau:hi + tau]
        n[lo:hi] += p
        xx[lo:hi] += sq[lo + tau:hi + tau]
        for e in range(2 * k - 1):
            S[lo:hi, :, e] += p * float(tau) ** e
        for e in range(k):
            B[lo:hi, :, e] += v * float(tau) ** e
    ok = n >= k
    Ainv, det = _inverse(S, k)
    ok &= np.abs(det) > 1e-9
    coef = Ainv @ B
    pred = np.where(ok[..., None], coef[..., 0, :], np.nan)
    lev = np.where(ok, Ainv[..., 0, 0], np.nan)
    # RSS = Σx² − Σ coefᵀB (normal equations); relative to the data's size, so guard the round-off
    rss = np.maximum(xx - np.sum(coef * B, axis=(-1, -2)), 0.0)
    dof = 3.0 * (n - k)
    with np.errstate(all="ignore"):
        rms = np.where(ok & (dof > 0), np.sqrt(rss / np.maximum(dof, 1.0)), np.nan)
    return pred, lev, n, rms


def leave_one_out(positions: np.ndarray, present: np.ndarray, window: int = 4) -> dict[str, np.ndarray]:
    """Leave-one-out prediction errors of every sample (see the module docstring).

    Parameters
    ----------
    positions : ndarray (F, M, 3), metres
    present : ndarray (F, M) bool, samples to use (and to judge)
    window : frames on each side

    Returns
    -------
    dict of ``(F, M)`` arrays: ``two`` (two-sided error norm, metres; NaN unless ≥ 2 samples on each
    side), ``two_lev`` (its leverage), ``left``, ``right`` (one-sided line errors, NaN unless ≥ 3
    samples on that side), ``left_lev``, ``right_lev``.
    """
    x = np.asarray(positions, dtype=float)
    out: dict[str, np.ndarray] = {}
    p2, lev2, _, rms2 = _fit(x, present, [t for t in range(-window, window + 1) if t != 0], 2)
    nl = _count(present, range(-window, 0))
    nr = _count(present, range(1, window + 1))
    two_ok = (nl >= 2) & (nr >= 2) & present
    out["two"] = np.where(two_ok, np.linalg.norm(x - p2, axis=-1), np.nan)
    out["two_lev"] = lev2
    out["two_rms"] = rms2
    for side, rng in (("left", range(-window, 0)), ("right", range(1, window + 1))):
        p1, lev1, n1, rms1 = _fit(x, present, rng, 1)
        ok = (n1 >= 2) & present
        out[side] = np.where(ok, np.linalg.norm(x - p1, axis=-1), np.nan)
        out[side + "_lev"] = lev1
        out[side + "_n"] = n1
        out[side + "_rms"] = rms1
        # a parabola through one side: what a gap's edge is judged by (a line would be biased by the
        # acceleration of a swinging hand)
        pq, levq, nq, rmsq = _fit(x, present, rng, 2)
        okq = (nq >= 4) & present
        out[side + "2"] = np.where(okq, np.linalg.norm(x - pq, axis=-1), np.nan)
        out[side + "2_lev"] = levq
        out[side + "2_rms"] = rmsq
    return out


def _scale(err: np.ndarray, lev: np.ndarray) -> np.ndarray:
    """Per-marker robust per-coordinate σ of prediction errors ``(M,)`` from ``err (F, M)`` and leverage."""
    z = err / np.sqrt(1.0 + np.where(np.isfinite(lev), lev, 0.0))
    return nanmedian(z) / _CHI3_MEDIAN


def _local_max(score: np.ndarray, cand: np.ndarray, window: int) -> np.ndarray:
    """Candidates whose score is the largest among candidates of the same marker within ±window."""
    s = np.where(cand, score, -np.inf)
    best = s.copy()
    for tau in range(1, window + 1):
        best[tau:] = np.maximum(best[tau:], s[:-tau])
        best[:-tau] = np.maximum(best[:-tau], s[tau:])
    return cand & (s >= best)


def _candidates(r: dict, scales: dict, phase: str, threshold: float, floor: float, consistency: float,
                use: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spike candidates ``(F, M)``, their scores (metres) and where this window's two-sided fit is trusted."""
    # a prediction counts only if its own samples agree with it: a fit across a jump (a swap's
    # boundary, another spike) says nothing about the sample between
    err = {k: np.where(~(r[k + "_rms"] > consistency * scales[k]), r[k], np.nan) for k in _KINDS}
    lim = {k: np.maximum(threshold * scales[k] * np.sqrt(1.0 + np.nan_to_num(r[k + "_lev"])), floor) for k in _KINDS}
    trusted = np.isfinite(err["two"])
    if phase == "two":
        two = err["two"]
        # NaN compares False: both one-sided lines must exist, be consistent and disagree
        cand = (two > lim["two"]) & (np.minimum(err["left"], err["right"]) > 0.5 * two)
        return cand, np.where(cand, two, 0.0), trusted
    judged = np.zeros(use.shape, dtype=int)
    agree = np.zeros(use.shape, dtype=bool)
    long_side = np.zeros(use.shape, dtype=bool)
    score = np.zeros(use.shape)
    for side in ("left", "right"):
        # the parabola where that side has 4 samples, else the line (judging, not convicting)
        e = np.where(np.isfinite(err[side + "2"]), err[side + "2"], err[side])
        el = np.where(np.isfinite(err[side + "2"]), lim[side + "2"], lim[side])
        have = np.isfinite(e)
        judged += have
        agree |= have & ~(e > el)
        long_side |= np.isfinite(err[side + "2"])
        score = np.where(have, np.fmax(score, e), score)
    cand = np.isnan(r["two"]) & (judged > 0) & ~agree & long_side & use
    return cand, np.where(cand, score, 0.0), np.isfinite(r["two"])


def detect_spikes(positions: np.ndarray, present: np.ndarray, *, threshold: float = 6.0, floor: float = 0.012,
                  window: int = 4, iterations: int = 4,
                  consistency: float = 3.0, phases: tuple[str, ...] = ("two", "one")) -> tuple[np.ndarray, np.ndarray]:
    """Find spikes among the ``present (F, M)`` samples of ``positions (F, M, 3)`` metres.

    ``phases``: ``"two"`` (two-sided tests) and ``"one"`` (gap edges); leave out ``"one"`` while label
    swaps are still in the data (a sample between a gap and a swap's start looks like an edge spike).

    Returns
    -------
    spikes : ndarray (F, M) bool
    error : ndarray (F, M) metres, the prediction error that convicted each spike (NaN elsewhere)
    """
    x = np.asarray(positions, dtype=float)
    use = np.asarray(present, dtype=bool) & np.isfinite(x[..., 0])
    spikes = np.zeros(use.shape, dtype=bool)
    error = np.full(use.shape, np.nan)
    scales: dict[int, dict[str, np.ndarray]] = {}
    windows = (window, 2) if window > 2 else (window,)
    # two-sided tests first, to convergence: a one-sided fit at a gap's edge that reaches over a
    # spike inherits its error, so one-sided tests wait until the spikes they could see are gone
    for phase in phases:
        for _ in range(iterations):
            cand = np.zeros(use.shape, dtype=bool)
            score = np.zeros(use.shape)
            untrusted = np.ones(use.shape, dtype=bool)
            # the narrow window only where the wide one's own samples disagree (two spikes close together)
            for w in windows:
                r = leave_one_out(x, use & ~spikes, w)
                if w not in scales:  # from the data as given: removing a few spikes barely moves a median
                    scales[w] = {k: _scale(r[k], r[k + "_lev"]) for k in _KINDS}
                c, sc, trusted = _candidates(r, scales[w], phase, threshold, floor, consistency, use & ~spikes)
                c &= untrusted
                cand |= c
                score = np.where(c, sc, score)
                untrusted &= ~trusted
            cand = _local_max(score, cand, window)
            if not cand.any():
                break
            spikes |= cand
            error[cand] = score[cand]
            if phase == "one":
                break  # removing a gap's edge sample makes its neighbour the edge: never repeat
    return spikes, error


def noise_sigma(positions: np.ndarray, present: np.ndarray | None = None, window: int = 4) -> np.ndarray:
    """``(M,)`` metres: robust per-coordinate σ of each marker's leave-one-out prediction error.

    The marker's noise, plus what its motion adds at this frame rate; NaN for a marker never
    measured with two samples on each side.
    """
    x = np.asarray(positions, dtype=float)
    use = np.isfinite(x[..., 0]) if present is None else np.asarray(present, dtype=bool)
    r = leave_one_out(x, use, window)
    return _scale(r["two"], r["two_lev"])
