"""Spline fill: a short gap bridged by a cubic fitted to the measured samples on both sides.

A least-squares cubic through up to ``context`` samples on each side rather than an interpolating
spline through the two edge samples: with 2 mm of noise the edge samples alone would tilt the whole
fill by their own error. Only gaps with measured samples on both sides are bridged (no
extrapolation), and only up to ``max_frames`` long: a cubic cannot know what a marker did in a
second it did not see.

The error estimate of each filled sample combines the fit's statistical uncertainty (its residual
scatter times the leverage of that instant) and a model term, the distance between the cubic and
a quadratic fitted to the same samples (their disagreement grows where the shape is not known).
"""

from __future__ import annotations

import numpy as np

from mocap.clean.runs import gap_runs

__all__ = ["spline_fill", "spline_fill_gap"]


def _polyfit(t: np.ndarray, y: np.ndarray, degree: int, t_out: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Fit ``y (N, 3)`` at times ``t (N,)``; returns values ``(G, 3)``, leverages ``(G,)``, residual σ per coordinate."""
    c, s = t.mean(), max(float(np.ptp(t)), 1.0)
    V = np.vander((t - c) / s, degree + 1, increasing=True)
    Vo = np.vander((t_out - c) / s, degree + 1, increasing=True)
    coef, *_ = np.linalg.lstsq(V, y, rcond=None)
    G = np.linalg.pinv(V.T @ V)
    lev = np.einsum("gi,ij,gj->g", Vo, G, Vo)
    dof = 3 * (len(t) - degree - 1)
    res = y - V @ coef
    sigma = float(np.sqrt(np.sum(res**2) / dof)) if dof > 0 else np.nan
    return Vo @ coef, lev, sigma


def spline_fill_gap(x: np.ndarray, present: np.ndarray, start: int, stop: int, *, context: int = 4,
                    noise: float = 0.0) -> tuple[np.ndarray, np.ndarray] | None:
    """Values ``(stop - start, 3)`` and error estimates ``(stop - start,)`` (metres) for one gap of one marker.

    ``x (F, 3)`` metres, ``present (F,)`` the samples that may be used; ``noise`` a floor for the
    per-coordinate σ (the fit's own residual can be small by chance). ``None`` without at least two
    measured samples on each side.
    """
    F = x.shape[0]
    reach = max(3 * context, 2 * (stop - start))
    left = np.flatnonzero(present[max(0, start - reach):start]) + max(0, start - reach)
    right = np.flatnonzero(present[stop:min(F, stop + reach)]) + stop
    left, right = left[-context:], right[:context]
    if left.size < 2 or right.size < 2:
        return None
    t = np.concatenate([left, right]).astype(float)
    y = x[t.astype(int)]
    t_out = np.arange(start, stop, dtype=float)
    degree = 3 if min(left.size, right.size) >= 3 else 1
    v3, lev, sigma = _polyfit(t, y, degree, t_out)
    if degree == 3:
        v2, _, _ = _polyfit(t, y, 2, t_out)
        model = np.linalg.norm(v3 - v2, axis=-1)
    else:
        model = np.zeros(len(t_out))
    s = max(np.nan_to_num(sigma, nan=noise), noise)
    return v3, np.sqrt(3.0 * s**2 * lev + model**2)


def spline_fill(positions: np.ndarray, present: np.ndarray, fillable: np.ndarray, *, max_frames: int,
                context: int = 4, noise: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spline-fill every gap of at most ``max_frames`` frames.

    Parameters
    ----------
    positions : ndarray (F, M, 3) metres
    present : ndarray (F, M) bool, measured samples the fit may use
    fillable : ndarray (F, M) bool, samples that may be filled (missing ones)
    noise : ndarray (M,) per-coordinate noise σ floor per marker (metres)

    Returns
    -------
    values : ndarray (F, M, 3), NaN where not filled
    uncertainty : ndarray (F, M) metres, NaN where not filled
    filled : ndarray (F, M) bool
    """
    x = np.asarray(positions, dtype=float)
    F, M = x.shape[:2]
    values = np.full((F, M, 3), np.nan)
    unc = np.full((F, M), np.nan)
    filled = np.zeros((F, M), dtype=bool)
    for m in range(M):
        for a, b in gap_runs(~present[:, m]):
            if b - a > max_frames or not fillable[a:b, m].all():
                continue
            got = spline_fill_gap(x[:, m], present[:, m], int(a), int(b), context=context,
                                  noise=0.0 if noise is None else float(np.nan_to_num(noise[m])))
            if got is None:
                continue
            values[a:b, m], unc[a:b, m] = got
            filled[a:b, m] = True
    return values, unc, filled
